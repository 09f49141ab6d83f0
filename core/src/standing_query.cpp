#include "semmap/core/standing_query.h"

#include <algorithm>
#include <cmath>

namespace semmap {

StatusOr<StandingQuery> StandingQuery::create(Relation relation, LabelPolicy labels) {
  SEMMAP_RETURN_IF_ERROR(relation.subject.validate());
  if (relation.kind != Relation::Kind::kMatches) SEMMAP_RETURN_IF_ERROR(relation.reference.validate());
  if (relation.kind == Relation::Kind::kNear && !(std::isfinite(relation.within_m) && relation.within_m >= 0.0)) {
    return Status::InvalidArgument("near: within_m must be a finite number >= 0");
  }
  if (relation.kind == Relation::Kind::kOn) SEMMAP_RETURN_IF_ERROR(relation.on.validate());
  relation.subject.limit = 0;
  relation.reference.limit = 0;
  return StandingQuery(std::move(relation), std::move(labels));
}

bool StandingQuery::pairHolds(const MapObject& a, const MapObject& b) const {
  if (a.id == b.id || !relation_.subject.matches(a, labels_) || !relation_.reference.matches(b, labels_)) return false;
  return relation_.kind == Relation::Kind::kOn ? onGap(a, b, relation_.on).has_value()
                                               : nearDistance(a, b, relation_.within_m).has_value();
}

namespace {

Transition transition(Transition::Kind kind, ObjectId a, ObjectId b) {
  return Transition{kind, a, b.value == 0 ? std::nullopt : std::optional<ObjectId>(b)};
}

}  // namespace

void StandingQuery::keysInvolving(ObjectId id, const ObjectMap& map, std::set<Key>& out) const {
  const MapObject* x = map.find(id);
  if (!x) return;
  if (relation_.kind == Relation::Kind::kMatches) {
    if (relation_.subject.matches(*x, labels_)) out.insert({id, ObjectId{0}});
    return;
  }
  // Both relations need footprints that meet (within within_m): partners
  // are among the objects the R-tree finds there.
  if (x->shapes.footprint.empty()) return;
  const double margin = relation_.kind == Relation::Kind::kNear ? relation_.within_m : 0.0;
  for (ObjectId other_id : map.envelopeIntersects(grownBounds(x->shapes.footprint, margin))) {
    const MapObject& other = *map.find(other_id);
    if (pairHolds(*x, other)) out.insert({id, other_id});
    if (pairHolds(other, *x)) out.insert({other_id, id});
  }
}

std::vector<Transition> StandingQuery::start(const ObjectMap& map) {
  satisfied_.clear();
  for (const auto& [id, object] : map.objects()) keysInvolving(id, map, satisfied_);
  return matches();
}

std::vector<Transition> StandingQuery::matches() const {
  std::vector<Transition> out;
  out.reserve(satisfied_.size());
  for (const Key& k : satisfied_) out.push_back(transition(Transition::Kind::kEnter, k.first, k.second));
  return out;
}

std::vector<Transition> StandingQuery::apply(const std::vector<ObjectId>& changed, const ObjectMap& map) {
  const std::set<ObjectId> ids(changed.begin(), changed.end());
  std::set<Key> before, now;
  for (const Key& k : satisfied_) {
    if (ids.count(k.first) || ids.count(k.second)) before.insert(k);
  }
  for (ObjectId id : ids) keysInvolving(id, map, now);
  std::vector<Transition> out;
  for (const Key& k : before) {
    if (now.count(k)) continue;
    satisfied_.erase(k);
    out.push_back(transition(Transition::Kind::kExit, k.first, k.second));
  }
  for (const Key& k : now) {
    if (satisfied_.insert(k).second) out.push_back(transition(Transition::Kind::kEnter, k.first, k.second));
  }
  return out;
}

}  // namespace semmap
