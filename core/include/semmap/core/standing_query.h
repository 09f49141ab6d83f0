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

class StandingQuery {
 public:
  // INVALID_ARGUMENT for a bad filter, radius or OnConfig. The filters'
  // limits are ignored: a standing query follows every match.
  static StatusOr<StandingQuery> create(Relation relation, LabelPolicy labels);

  // Starts from `map`: what satisfies the query now, as kEnter transitions
  // ascending by (a, b) (a subscription's initial INSIDE set).
  std::vector<Transition> start(const ObjectMap& map);
  // The objects `changed` (created, updated or removed) changed `map` into
  // what it is now (a frame's change set). The transitions this causes:
  // exits, then enters, each ascending by (a, b). Pairs are looked up in
  // the map's R-tree: the cost grows with the changes, not the map.
  std::vector<Transition> apply(const std::vector<ObjectId>& changed, const ObjectMap& map);

  // What satisfies the query now, as kEnter transitions ascending by (a, b).
  std::vector<Transition> matches() const;
  std::size_t matchCount() const { return satisfied_.size(); }
  const Relation& relation() const { return relation_; }

 private:
  using Key = std::pair<ObjectId, ObjectId>;  // (a, b); b = 0 for a single object
  StandingQuery(Relation relation, LabelPolicy labels) : relation_(std::move(relation)), labels_(std::move(labels)) {}
  // The keys involving object `id` that hold in `map`.
  void keysInvolving(ObjectId id, const ObjectMap& map, std::set<Key>& out) const;
  bool pairHolds(const MapObject& a, const MapObject& b) const;

  Relation relation_;
  LabelPolicy labels_;
  std::set<Key> satisfied_;
};

}  // namespace semmap
