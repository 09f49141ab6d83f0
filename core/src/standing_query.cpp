#include "semmap/core/standing_query.h"

#include <algorithm>
#include <cmath>

namespace semmap {

StatusOr<StandingQuery> StandingQuery::create(Relation relation, const LabelPolicy& labels) {
  SEMMAP_RETURN_IF_ERROR(relation.subject.validate());
  if (relation.kind != Relation::Kind::kMatches) SEMMAP_RETURN_IF_ERROR(relation.reference.validate());
  if (relation.kind == Relation::Kind::kNear && !(std::isfinite(relation.within_m) && relation.within_m >= 0.0)) {
    return Status::InvalidArgument("near: within_m must be a finite number >= 0");
  }
  if (relation.kind == Relation::Kind::kOn) SEMMAP_RETURN_IF_ERROR(relation.on.validate());
  relation.subject.limit = 0;
  relation.reference.limit = 0;
  return StandingQuery(std::move(relation), labels);
}

std::optional<double> PairGeometry::near(const MapObject& a, const MapObject& b, double radius_m) {
  if (a.shapes.footprint.empty() || b.shapes.footprint.empty()) return std::nullopt;
  const Pair key = std::minmax(a.id.value, b.id.value);
  auto [it, fresh] = distance_.try_emplace(key, 0.0);
  if (fresh) it->second = polygonDistance(a.shapes.footprint, b.shapes.footprint);
  return it->second <= radius_m ? std::optional<double>(it->second) : std::nullopt;
}

std::optional<double> PairGeometry::on(const MapObject& a, const MapObject& b, const OnConfig& config) {
  // onGap's tests in its order: the cheap height test first.
  const double gap = std::abs(a.shapes.z_min_m - b.shapes.z_max_m);
  if (gap > config.max_gap_m) return std::nullopt;
  auto [it, fresh] = inside_.try_emplace(Pair{a.id.value, b.id.value}, 0.0);
  if (fresh) {
    const double a_area = polygonArea(a.shapes.footprint);
    it->second = a_area > 0.0 ? intersectionArea(a.shapes.footprint, b.shapes.footprint) / a_area : -1.0;
  }
  if (it->second < 0.0 || it->second < config.min_footprint_inside) return std::nullopt;
  return gap;
}

void PairGeometry::clear() {
  distance_.clear();
  inside_.clear();
}

bool StandingQuery::pairHolds(const MapObject& a, const MapObject& b, PairGeometry& geometry) const {
  if (a.id == b.id || !subject_.matches(a) || !reference_.matches(b)) return false;
  return relation_.kind == Relation::Kind::kOn ? geometry.on(a, b, relation_.on).has_value()
                                               : geometry.near(a, b, relation_.within_m).has_value();
}

namespace {

Transition transition(Transition::Kind kind, ObjectId a, ObjectId b) {
  return Transition{kind, a, b.value == 0 ? std::nullopt : std::optional<ObjectId>(b)};
}

}  // namespace

void StandingQuery::keysInvolving(ObjectId id, const ObjectMap& map, PairGeometry& geometry, std::set<Key>& out) const {
  const MapObject* x = map.find(id);
  if (!x) return;
  if (relation_.kind == Relation::Kind::kMatches) {
    if (subject_.matches(*x)) out.insert({id, ObjectId{0}});
    return;
  }
  // Both relations need footprints that meet (within within_m): partners
  // are among the objects the R-tree finds there. Most changed objects are
  // neither a subject nor a reference: no search for them.
  const bool as_subject = subject_.matches(*x), as_reference = reference_.matches(*x);
  if ((!as_subject && !as_reference) || x->shapes.footprint.empty()) return;
  const double margin = relation_.kind == Relation::Kind::kNear ? relation_.within_m : 0.0;
  for (ObjectId other_id : map.envelopeIntersects(grownBounds(x->shapes.footprint, margin))) {
    const MapObject& other = *map.find(other_id);
    if (as_subject && pairHolds(*x, other, geometry)) out.insert({id, other_id});
    if (as_reference && pairHolds(other, *x, geometry)) out.insert({other_id, id});
  }
}

std::vector<Transition> StandingQuery::start(const ObjectMap& map, PairGeometry* shared) {
  PairGeometry own;
  PairGeometry& geometry = shared ? *shared : own;
  satisfied_.clear();
  for (const auto& [id, object] : map.objects()) keysInvolving(id, map, geometry, satisfied_);
  return matches();
}

std::vector<Transition> StandingQuery::matches() const {
  std::vector<Transition> out;
  out.reserve(satisfied_.size());
  for (const Key& k : satisfied_) out.push_back(transition(Transition::Kind::kEnter, k.first, k.second));
  return out;
}

std::vector<Transition> StandingQuery::apply(const std::vector<ObjectId>& changed, const ObjectMap& map,
                                             PairGeometry* shared) {
  PairGeometry own;
  PairGeometry& geometry = shared ? *shared : own;
  const std::set<ObjectId> ids(changed.begin(), changed.end());
  std::set<Key> before, now;
  for (const Key& k : satisfied_) {
    if (ids.count(k.first) || ids.count(k.second)) before.insert(k);
  }
  for (ObjectId id : ids) keysInvolving(id, map, geometry, now);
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
