// Standing queries: the ENTER / EXIT transitions of objects and pairs as the
// map changes, and that what they report satisfied is always what the
// one-off queries answer on the map as it stands.
#include <gtest/gtest.h>

#include <memory>
#include <random>
#include <set>
#include <vector>

#include "semmap/core/shapes.h"
#include "semmap/core/standing_query.h"
#include "synthetic_scene.h"

namespace semmap {
namespace {

namespace ts = test_support;

constexpr double kTableTopZ = 0.75;

// A confirmed object of `label`: a box of footprint sx x sy centred at (x, y), from z0 to z1.
MapObject boxObject(const std::string& label, double x, double y, double sx, double sy, double z0, double z1) {
  MapObject o;
  o.label = label;
  o.cloud.points = ts::sampleBoxSurface(ts::SceneBox{{x, y, 0.5 * (z0 + z1)}, {sx, sy, z1 - z0}, 0.0}, 0.02);
  o.shapes = computeShapes(o.cloud.points);
  o.likelihood = 0.9;
  return o;
}

MapObject moved(const MapObject& o, double x, double y, double z0) {
  const double sx = o.shapes.obb.length_m, sy = o.shapes.obb.width_m;
  MapObject m = boxObject(o.label, x, y, sx, sy, z0, z0 + (o.shapes.z_max_m - o.shapes.z_min_m));
  m.id = o.id;
  m.version = o.version + 1;
  return m;
}

Transition enter(std::uint64_t a, std::optional<std::uint64_t> b = std::nullopt) {
  return {Transition::Kind::kEnter, ObjectId{a}, b ? std::optional<ObjectId>(ObjectId{*b}) : std::nullopt};
}
Transition exit(std::uint64_t a, std::optional<std::uint64_t> b = std::nullopt) {
  return {Transition::Kind::kExit, ObjectId{a}, b ? std::optional<ObjectId>(ObjectId{*b}) : std::nullopt};
}

// The map and a standing query that follows its changes.
class Followed {
 public:
  explicit Followed(Relation relation)
      : query_(StandingQuery::create(std::move(relation), LabelPolicy::defaults()).value()) {}
  ObjectId add(MapObject o) { return map_.insert(std::move(o)); }
  std::vector<Transition> start() { return query_.start(map_); }
  std::vector<Transition> change(MapObject o) {
    const ObjectId id = o.id;
    EXPECT_TRUE(map_.replace(std::move(o)));
    return query_.apply({id}, map_);
  }
  std::vector<Transition> remove(ObjectId id) {
    EXPECT_TRUE(map_.erase(id));
    return query_.apply({id}, map_);
  }
  // One frame's changes together.
  std::vector<Transition> changeAll(std::vector<MapObject> objects) {
    std::vector<ObjectId> ids;
    for (MapObject& o : objects) {
      ids.push_back(o.id);
      EXPECT_TRUE(map_.replace(std::move(o)));
    }
    return query_.apply(ids, map_);
  }
  std::vector<Transition> insert(MapObject o) {
    const ObjectId id = map_.insert(std::move(o));
    return query_.apply({id}, map_);
  }
  const ObjectMap& map() const { return map_; }
  const MapObject& object(std::uint64_t id) const { return *map_.find(ObjectId{id}); }

 private:
  ObjectMap map_;
  StandingQuery query_;
};

Relation inRegion(Region region, RegionTest test = RegionTest::kCentroid) {
  Relation r;
  r.subject.region = std::move(region);
  r.subject.region_test = test;
  r.subject.include_tentative = true;
  return r;
}

// "A Mug on a Table", tentative objects included.
Relation mugsOnTables() {
  Relation r;
  r.kind = Relation::Kind::kOn;
  r.subject.labels = {"Mug"};
  r.reference.labels = {"Table"};
  r.subject.include_tentative = r.reference.include_tentative = true;
  return r;
}

TEST(StandingQuery, AnObjectLeavingAWatchedCircleExitsAndOneComingInEnters) {
  Followed f(inRegion(CircleRegion{{0.0, 0.0}, 1.0}));
  f.add(boxObject("Television", 0.5, 0.0, 0.6, 0.1, 0.9, 1.5));  // 1
  f.add(boxObject("Chair", 3.0, 0.0, 0.4, 0.4, 0.0, 0.8));       // 2
  EXPECT_EQ(f.start(), (std::vector<Transition>{enter(1)})) << "inside when the subscription starts";
  EXPECT_EQ(f.change(moved(f.object(1), 1.5, 0.0, 0.9)), (std::vector<Transition>{exit(1)}));
  EXPECT_TRUE(f.change(moved(f.object(1), 1.6, 0.0, 0.9)).empty()) << "still outside: nothing to say";
  EXPECT_EQ(f.change(moved(f.object(2), 0.2, 0.2, 0.0)), (std::vector<Transition>{enter(2)}));
  EXPECT_EQ(f.remove(ObjectId{2}), (std::vector<Transition>{exit(2)})) << "a removed object exits";
  EXPECT_EQ(f.insert(boxObject("Mug", 0.1, 0.1, 0.1, 0.1, 0.7, 0.8)), (std::vector<Transition>{enter(3)}));
}

TEST(StandingQuery, ARelabelledObjectExitsAQueryForItsOldLabel) {
  Relation r;
  r.subject.labels = {"cup"};
  Followed f(r);
  MapObject mug = boxObject("Mug", 0.0, 0.0, 0.1, 0.1, 0.7, 0.8);
  mug.belief = ExistenceBelief(3.0, true);
  f.add(mug);
  EXPECT_EQ(f.start(), (std::vector<Transition>{enter(1)}));
  MapObject relabelled = f.object(1);
  relabelled.label = "Remote control";
  EXPECT_EQ(f.change(relabelled), (std::vector<Transition>{exit(1)}));
}

TEST(StandingQuery, AMugLeavingTheTableExitsItsPairAndATableThatGoesTakesItsPairsAlong) {
  Followed f(mugsOnTables());
  f.add(boxObject("Table", 1.0, 1.0, 1.2, 0.8, 0.0, kTableTopZ));  // 1
  f.add(boxObject("Mug", 0.6, 0.8, 0.1, 0.1, kTableTopZ, 0.85));   // 2
  f.add(boxObject("Mug", 1.2, 1.2, 0.1, 0.1, kTableTopZ, 0.85));   // 3
  f.add(boxObject("Mug", 3.0, 3.0, 0.1, 0.1, 0.0, 0.1));           // 4: on the floor
  EXPECT_EQ(f.start(), (std::vector<Transition>{enter(2, 1), enter(3, 1)}));
  EXPECT_EQ(f.change(moved(f.object(2), 3.2, 3.0, 0.0)), (std::vector<Transition>{exit(2, 1)}));
  EXPECT_EQ(f.change(moved(f.object(4), 1.0, 0.8, kTableTopZ)), (std::vector<Transition>{enter(4, 1)}));
  // One frame moves the table and the mug on it together: the pair holds before and after.
  EXPECT_TRUE(f.changeAll({moved(f.object(1), 1.2, 1.0, 0.0), moved(f.object(3), 1.4, 1.2, kTableTopZ)}).empty());
  EXPECT_EQ(f.remove(ObjectId{1}), (std::vector<Transition>{exit(3, 1), exit(4, 1)}));
}

TEST(StandingQuery, BadRelationsAreInvalidArgument) {
  Relation near;
  near.kind = Relation::Kind::kNear;
  near.within_m = -1.0;
  EXPECT_EQ(StandingQuery::create(near, LabelPolicy::defaults()).status().code(), StatusCode::kInvalidArgument);
  Relation bad_filter;
  bad_filter.subject.min_likelihood = 2.0;
  EXPECT_EQ(StandingQuery::create(bad_filter, LabelPolicy::defaults()).status().code(), StatusCode::kInvalidArgument);
}

// What the one-off query answers on the map now, as keys (a, b or 0).
std::set<std::pair<std::uint64_t, std::uint64_t>> answered(const Relation& r, const ObjectMap& map) {
  std::set<std::pair<std::uint64_t, std::uint64_t>> out;
  const LabelPolicy labels = LabelPolicy::defaults();
  if (r.kind == Relation::Kind::kMatches) {
    const std::vector<ObjectId> ids = findObjects(map, labels, r.subject).value();
    for (ObjectId id : ids) out.insert({id.value, 0});
    return out;
  }
  const std::vector<ObjectPair> pairs = r.kind == Relation::Kind::kOn
                                            ? onPairs(map, labels, r.subject, r.reference, r.on).value()
                                            : nearPairs(map, labels, r.subject, r.reference, r.within_m).value();
  for (const ObjectPair& p : pairs) out.insert({p.a.value, p.b.value});
  return out;
}

// Random moves, removals and insertions of mugs and tables: after every
// change, the satisfied set the transitions build equals the one-off answer.
void followRandomChanges(const Relation& relation) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> xy(0.0, 2.0);  // tables cover a good part of it
  std::uniform_int_distribution<int> what(0, 9);
  Followed f(relation);
  const auto randomObject = [&](bool table) {
    return table ? boxObject("Table", xy(rng), xy(rng), 1.0, 0.6, 0.0, kTableTopZ)
                 : boxObject("Mug", xy(rng), xy(rng), 0.1, 0.1, what(rng) < 5 ? kTableTopZ : 0.0,
                             (what(rng) < 5 ? kTableTopZ : 0.0) + 0.1);
  };
  for (int i = 0; i < 6; ++i) f.add(randomObject(i < 2));
  std::set<std::pair<std::uint64_t, std::uint64_t>> satisfied;
  std::size_t transitions = 0;
  const auto take = [&](const std::vector<Transition>& ts) {
    transitions += ts.size();
    for (const Transition& t : ts) {
      const std::pair<std::uint64_t, std::uint64_t> key{t.a.value, t.b ? t.b->value : 0};
      if (t.kind == Transition::Kind::kEnter) {
        EXPECT_TRUE(satisfied.insert(key).second) << "entered twice";
      } else {
        EXPECT_EQ(satisfied.erase(key), 1u) << "exited without entering";
      }
    }
  };
  take(f.start());
  ASSERT_EQ(satisfied, answered(relation, f.map()));
  for (int step = 0; step < 200; ++step) {
    std::vector<ObjectId> ids;
    for (const auto& [id, o] : f.map().objects()) ids.push_back(id);
    const int choice = what(rng);
    if (choice == 0 && ids.size() > 2) {
      take(f.remove(ids[static_cast<std::size_t>(rng() % ids.size())]));
    } else if (choice == 1 || ids.empty()) {
      take(f.insert(randomObject(what(rng) < 3)));
    } else {
      const MapObject& o = f.object(ids[static_cast<std::size_t>(rng() % ids.size())].value);
      take(f.change(moved(o, xy(rng), xy(rng), o.shapes.z_min_m)));
    }
    ASSERT_EQ(satisfied, answered(relation, f.map())) << "step " << step;
  }
  EXPECT_GT(transitions, 20u) << "the changes must make and break matches for the test to mean anything";
}

TEST(StandingQuery, WhatItReportsSatisfiedIsAlwaysWhatTheQueriesAnswer) {
  const Relation on = mugsOnTables();
  followRandomChanges(on);

  Relation near = on;
  near.kind = Relation::Kind::kNear;
  near.within_m = 0.3;
  followRandomChanges(near);

  followRandomChanges(inRegion(Box2{{0.5, 0.5}, {2.0, 2.0}}, RegionTest::kWithin));
  followRandomChanges(inRegion(CircleRegion{{1.5, 1.5}, 1.0}, RegionTest::kIntersects));
}

}  // namespace
}  // namespace semmap
