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

std::set<StandingQuery::Key> StandingQuery::keysInvolving(ObjectId id) const {
  std::set<Key> out;
  const auto found = objects_.find(id);
  if (found == objects_.end()) return out;
  const MapObject& x = *found->second;
  if (relation_.kind == Relation::Kind::kMatches) {
    if (relation_.subject.matches(x, labels_)) out.insert({id, ObjectId{0}});
    return out;
  }
  for (const auto& [other_id, other] : objects_) {
    if (pairHolds(x, *other)) out.insert({id, other_id});
    if (pairHolds(*other, x)) out.insert({other_id, id});
  }
  return out;
}

namespace {

Transition transition(Transition::Kind kind, ObjectId a, ObjectId b) {
  return Transition{kind, a, b.value == 0 ? std::nullopt : std::optional<ObjectId>(b)};
}

}  // namespace

std::vector<Transition> StandingQuery::start(const ObjectMap& map) {
  objects_.clear();
  satisfied_.clear();
  for (const auto& [id, object] : map.objects()) objects_.emplace(id, map.shared(id));
  for (const auto& [id, object] : objects_) {
    for (const Key& k : keysInvolving(id)) satisfied_.insert(k);
  }
  std::vector<Transition> out;
  for (const Key& k : satisfied_) out.push_back(transition(Transition::Kind::kEnter, k.first, k.second));
  return out;
}

std::vector<Transition> StandingQuery::apply(ObjectId id, std::shared_ptr<const MapObject> after) {
  std::set<Key> before;
  for (const Key& k : satisfied_) {
    if (k.first == id || k.second == id) before.insert(k);
  }
  if (after) {
    objects_[id] = std::move(after);
  } else {
    objects_.erase(id);
  }
  const std::set<Key> now = keysInvolving(id);
  std::vector<Transition> out;
  for (const Key& k : before) {
    if (now.count(k)) continue;
    satisfied_.erase(k);
    out.push_back(transition(Transition::Kind::kExit, k.first, k.second));
  }
  for (const Key& k : now) {
    if (!satisfied_.insert(k).second) continue;
    out.push_back(transition(Transition::Kind::kEnter, k.first, k.second));
  }
  return out;
}

}  // namespace semmap
