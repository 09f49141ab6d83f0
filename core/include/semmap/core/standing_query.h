// Standing queries: a predicate over one object (an ObjectFilter: labels,
// region and its test, likelihood, robot) or over a pair ("A on B", "A near
// B within r"), and the ENTER / EXIT transitions of the objects (pairs) that
// satisfy it as the map changes. Fed every change of the map in map-version
// order, it reports each transition exactly once; what satisfies it is
// always what findObjects / onPairs / nearPairs would answer on the map as
// the changes left it. Pure; one per subscription, used by one thread.
#pragma once

#include <cstdint>
#include <optional>
#include <set>
#include <unordered_map>
#include <utility>
#include <vector>

#include "semmap/core/label_policy.h"
#include "semmap/core/object_map.h"
#include "semmap/core/queries.h"
#include "semmap/core/status.h"

namespace semmap {

struct Relation {
  enum class Kind {
    kMatches,  // `subject` alone
    kOn,       // a subject on a `reference` (onPairs with `on`)
    kNear,     // a subject within `within_m` of a `reference` (nearPairs)
  };
  Kind kind = Kind::kMatches;
  ObjectFilter subject;
  ObjectFilter reference;  // kOn: the support; kNear: what the subject is near
  double within_m = 0.0;   // kNear
  OnConfig on;             // kOn
};

// An object (b unset) or a pair starting (kEnter) or ceasing (kExit) to
// satisfy a standing query.
struct Transition {
  enum class Kind { kEnter, kExit };
  Kind kind = Kind::kEnter;
  ObjectId a;
  std::optional<ObjectId> b;
  friend bool operator==(const Transition&, const Transition&) = default;
};

// The footprint geometry of object pairs that standing queries test,
// computed once for every query that asks about the same pair: a map's
// queries share one for each change of the map (clear() it after the map
// changes). Same answers as nearDistance and onGap.
class PairGeometry {
 public:
  std::optional<double> near(const MapObject& a, const MapObject& b, double radius_m);
  std::optional<double> on(const MapObject& a, const MapObject& b, const OnConfig& config);
  void clear();

 private:
  struct PairHash {
    std::size_t operator()(const std::pair<std::uint64_t, std::uint64_t>& p) const {
      return std::hash<std::uint64_t>()(p.first * 0x9E3779B97F4A7C15ull ^ p.second);
    }
  };
  using Pair = std::pair<std::uint64_t, std::uint64_t>;
  std::unordered_map<Pair, double, PairHash> distance_;  // (lower id, higher id): footprint distance
  std::unordered_map<Pair, double, PairHash> inside_;    // (a, b): the fraction of a's footprint inside b's
};

class StandingQuery {
 public:
  // INVALID_ARGUMENT for a bad filter, radius or OnConfig. The filters'
  // limits are ignored: a standing query follows every match.
  static StatusOr<StandingQuery> create(Relation relation, const LabelPolicy& labels);

  // Starts from `map`: what satisfies the query now, as kEnter transitions
  // ascending by (a, b) (a subscription's initial INSIDE set).
  std::vector<Transition> start(const ObjectMap& map, PairGeometry* geometry = nullptr);
  // The objects `changed` (created, updated or removed) changed `map` into
  // what it is now (a frame's change set). The transitions this causes:
  // exits, then enters, each ascending by (a, b). Pairs are looked up in
  // the map's R-tree: the cost grows with the changes, not the map.
  // `geometry` (optional) is shared with the other queries of the same map
  // state.
  std::vector<Transition> apply(const std::vector<ObjectId>& changed, const ObjectMap& map,
                                PairGeometry* geometry = nullptr);

  // What satisfies the query now, as kEnter transitions ascending by (a, b).
  std::vector<Transition> matches() const;
  std::size_t matchCount() const { return satisfied_.size(); }
  const Relation& relation() const { return relation_; }

 private:
  using Key = std::pair<ObjectId, ObjectId>;  // (a, b); b = 0 for a single object
  StandingQuery(Relation relation, const LabelPolicy& labels)
      : relation_(std::move(relation)), subject_(relation_.subject, labels), reference_(relation_.reference, labels) {}
  // The keys involving object `id` that hold in `map`.
  void keysInvolving(ObjectId id, const ObjectMap& map, PairGeometry& geometry, std::set<Key>& out) const;
  bool pairHolds(const MapObject& a, const MapObject& b, PairGeometry& geometry) const;

  Relation relation_;
  PreparedFilter subject_, reference_;
  std::set<Key> satisfied_;
};

}  // namespace semmap
