#include "semmap/core/label_policy.h"

#include <algorithm>

namespace semmap {
namespace {

// ASCII rules, as std::isspace / std::tolower in the "C" locale (semmap
// never sets another), written out: label matching runs for every
// candidate object of a query and the library calls were most of its cost.
bool isSpace(char c) { return c == ' ' || (c >= '\t' && c <= '\r'); }
char lower(char c) { return c >= 'A' && c <= 'Z' ? static_cast<char>(c - 'A' + 'a') : c; }

std::string_view trimmed(std::string_view label) {
  while (!label.empty() && isSpace(label.front())) label.remove_prefix(1);
  while (!label.empty() && isSpace(label.back())) label.remove_suffix(1);
  return label;
}

// `label` trimmed and lower-cased equals `normalized`, without building the
// normalized copy.
bool normalizesTo(std::string_view label, const std::string& normalized) {
  label = trimmed(label);
  if (label.size() != normalized.size()) return false;
  for (std::size_t i = 0; i < label.size(); ++i) {
    if (lower(label[i]) != normalized[i]) return false;
  }
  return true;
}

}  // namespace

std::uint32_t labelFingerprint(std::string_view label) {
  // 32-bit FNV-1a of the normalized bytes, without building them.
  std::uint32_t h = 2166136261u;
  for (char c : trimmed(label)) {
    h ^= static_cast<unsigned char>(lower(c));
    h *= 16777619u;
  }
  return h;
}

bool LabelQuery::matches(std::string_view label) const {
  return std::any_of(labels_.begin(), labels_.end(), [&](const std::string& l) { return normalizesTo(label, l); });
}

bool LabelQuery::mayMatch(std::uint32_t label_fingerprint) const {
  return std::find(fingerprints_.begin(), fingerprints_.end(), label_fingerprint) != fingerprints_.end();
}

void LabelQuery::add(std::string normalized) {
  fingerprints_.push_back(labelFingerprint(normalized));
  labels_.push_back(std::move(normalized));
}

std::string LabelPolicy::normalize(const std::string& label) {
  std::string out(trimmed(label));
  std::transform(out.begin(), out.end(), out.begin(), lower);
  return out;
}

LabelPolicy LabelPolicy::defaults() {
  LabelPolicy p;
  // Classes a detector confuses with each other for the same physical object.
  p.addAssociationGroup({"Chair", "Couch", "Sofa", "Stool"});
  p.addAssociationGroup({"Mug", "Coffee cup", "Cup"});
  p.addAssociationGroup({"Table", "Desk", "Dining table", "Coffee table"});
  p.addAssociationGroup({"Television", "TV", "Monitor", "Computer monitor"});
  p.addAssociationGroup({"Book", "Magazine"});
  p.setSupportClass("Table", true);
  p.setSupportClass("Desk", true);
  p.setSupportClass("Dining table", true);
  p.setSupportClass("Coffee table", true);
  // Generous bounds (about twice a large one of the class), world knowledge
  // rather than fitted to a data set; classes not listed may be any size.
  for (const char* cup : {"Mug", "Coffee cup", "Cup"}) p.setSizeLimit(cup, {0.3, 0.4});
  p.setSizeLimit("Remote control", {0.4, 0.3});
  p.setSizeLimit("Computer keyboard", {0.8, 0.3});
  p.setSizeLimit("Computer mouse", {0.25, 0.2});
  p.setSizeLimit("Book", {0.7, 0.5});
  p.setSizeLimit("Magazine", {0.7, 0.5});
  for (const char* tv : {"Television", "TV", "Monitor", "Computer monitor"}) p.setSizeLimit(tv, {2.5, 1.6});
  for (const char* seat : {"Chair", "Stool"}) p.setSizeLimit(seat, {1.4, 1.6});
  p.addSynonyms("cup", {"Mug", "Coffee cup", "Cup"});
  p.addSynonyms("mug", {"Mug", "Coffee cup"});
  p.addSynonyms("table", {"Table", "Desk", "Dining table", "Coffee table"});
  p.addSynonyms("seat", {"Chair", "Couch", "Sofa", "Stool", "Bench"});
  p.addSynonyms("chair", {"Chair"});
  p.addSynonyms("tv", {"Television", "TV"});
  p.addSynonyms("screen", {"Television", "TV", "Monitor", "Computer monitor"});
  p.addSynonyms("keyboard", {"Computer keyboard"});
  p.addSynonyms("remote", {"Remote control"});
  p.addSynonyms("coffee machine", {"Coffeemaker", "Coffee machine"});
  p.addSynonyms("coffeemaker", {"Coffeemaker", "Coffee machine"});
  return p;
}

std::string LabelPolicy::groupOf(const std::string& normalized) const {
  std::string g = normalized;
  for (auto it = group_of_.find(g); it != group_of_.end() && it->second != g; it = group_of_.find(g)) g = it->second;
  return g;
}

void LabelPolicy::addAssociationGroup(const std::vector<std::string>& labels) {
  if (labels.empty()) return;
  const std::string root = groupOf(normalize(labels.front()));
  group_of_[root] = root;
  for (const std::string& l : labels) {
    const std::string other = groupOf(normalize(l));
    group_of_[other] = root;  // union of the two groups
  }
}

void LabelPolicy::addSynonyms(const std::string& term, const std::vector<std::string>& labels) {
  auto& set = synonyms_[normalize(term)];
  for (const std::string& l : labels) set.insert(normalize(l));
}

void LabelPolicy::setSupportClass(const std::string& label, bool is_support) {
  if (is_support) {
    support_classes_.insert(normalize(label));
  } else {
    support_classes_.erase(normalize(label));
  }
}

bool LabelPolicy::canAssociate(const std::string& a, const std::string& b) const {
  const std::string na = normalize(a), nb = normalize(b);
  return na == nb || groupOf(na) == groupOf(nb);
}

bool LabelPolicy::matchesQuery(const std::string& query, const std::string& label) const {
  return resolveQuery(query).matches(label);
}

LabelQuery LabelPolicy::resolveQuery(const std::string& query) const {
  LabelQuery q;
  q.add(normalize(query));
  if (const auto it = synonyms_.find(q.labels_.front()); it != synonyms_.end()) {
    for (const std::string& l : it->second) {
      if (l != q.labels_.front()) q.add(l);
    }
  }
  return q;
}

void LabelPolicy::setSizeLimit(const std::string& label, const SizeLimit& limit) {
  size_limits_[normalize(label)] = limit;
}

const SizeLimit* LabelPolicy::sizeLimit(const std::string& label) const {
  const auto it = size_limits_.find(normalize(label));
  return it == size_limits_.end() ? nullptr : &it->second;
}

bool LabelPolicy::isSupportClass(const std::string& label) const {
  return support_classes_.count(normalize(label)) > 0;
}

Status LabelPolicy::validate() const {
  for (const auto& [term, labels] : synonyms_) {
    if (term.empty()) return Status::InvalidArgument("labels: a synonym term is empty");
    for (const auto& l : labels) {
      if (l.empty()) return Status::InvalidArgument("labels: synonym '" + term + "' lists an empty label");
    }
  }
  for (const auto& [label, group] : group_of_) {
    if (label.empty()) return Status::InvalidArgument("labels: an association group contains an empty label");
  }
  return Status::Ok();
}

}  // namespace semmap
