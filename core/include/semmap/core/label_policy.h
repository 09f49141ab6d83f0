// The one table of class-dependent behaviour: which labels may associate
// (merge) with each other, which query terms find which labels (synonyms and
// hierarchy, "cup" -> Mug, Coffee cup), and which classes are support
// surfaces whose points come from horizontal planes (Table), and how large an
// object of a class can be. Nothing else in the engine compares label
// strings. Labels compare case-insensitively.
//
// Immutable after construction in practice; const methods are thread-safe.
#pragma once

#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "semmap/core/status.h"

namespace semmap {

// A label's fingerprint: a 32-bit hash of its normalized form
// (LabelPolicy::normalize). Labels that normalize alike have the same
// fingerprint; different fingerprints mean different labels, so an index
// holding them can pass over objects a query cannot match without reading
// the objects.
std::uint32_t labelFingerprint(std::string_view label);

// A query term resolved against a policy once: the labels it finds.
// matches() allocates nothing, so a filter can test many objects cheaply.
class LabelQuery {
 public:
  bool matches(std::string_view label) const;
  // False when no label with this fingerprint can match; true says only
  // "maybe" (matches() decides).
  bool mayMatch(std::uint32_t label_fingerprint) const;

 private:
  friend class LabelPolicy;
  void add(std::string normalized);
  std::vector<std::string> labels_;  // normalized: the term itself and its synonyms
  std::vector<std::uint32_t> fingerprints_;  // of labels_
};

// How large an object of a class can physically be: an observation larger
// than this is another object's points under a wrong label or box (a
// hallucinated "remote control" box over a television and the cabinet below
// it), not this class.
struct SizeLimit {
  double max_extent_m = 0.0;  // longest side of the footprint's oriented box
  double max_height_m = 0.0;  // z range of the points
  friend bool operator==(const SizeLimit&, const SizeLimit&) = default;
};

class LabelPolicy {
 public:
  // The defaults documented in the README: Couch~Chair, Mug~Coffee cup,
  // Table and Desk as support classes, synonyms for common household terms.
  static LabelPolicy defaults();

  // Labels in one group may associate with each other (each label always
  // associates with itself). Groups are transitive.
  void addAssociationGroup(const std::vector<std::string>& labels);
  // A query for `term` finds every label in `labels` (and `term` itself).
  void addSynonyms(const std::string& term, const std::vector<std::string>& labels);
  void setSupportClass(const std::string& label, bool is_support);
  void setSizeLimit(const std::string& label, const SizeLimit& limit);

  bool canAssociate(const std::string& a, const std::string& b) const;
  bool matchesQuery(const std::string& query, const std::string& label) const;
  // The same answers as matchesQuery(query, label) for every label.
  LabelQuery resolveQuery(const std::string& query) const;
  bool isSupportClass(const std::string& label) const;
  // The class's limit; nullptr when it has none (any size).
  const SizeLimit* sizeLimit(const std::string& label) const;

  // Trimmed and lower-cased form (ASCII letters and white space; other
  // bytes, UTF-8 included, compare as they are) that every comparison uses.
  static std::string normalize(const std::string& label);

  Status validate() const;

 private:
  std::string groupOf(const std::string& normalized) const;

  std::map<std::string, std::string> group_of_;            // normalized label -> group representative
  std::map<std::string, std::set<std::string>> synonyms_;  // normalized term -> normalized labels
  std::set<std::string> support_classes_;                  // normalized
  std::map<std::string, SizeLimit> size_limits_;           // normalized label -> limit
};

}  // namespace semmap
