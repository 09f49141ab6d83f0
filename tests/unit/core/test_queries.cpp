// Queries over a hand-built map of known objects: label filters with
// synonyms, likelihood and region filters, nearest neighbours, "near" and
// "on" pairs, and the rejection of invalid filters.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "semmap/core/queries.h"
#include "synthetic_scene.h"

namespace semmap {
namespace {

namespace ts = test_support;

constexpr double kTableTopZ = 0.75;

MapObject makeObject(const std::string& label, const ts::SceneBox& box, double likelihood) {
  MapObject o;
  o.label = label;
  o.cloud.points = ts::sampleBoxSurface(box, 0.02);
  o.shapes = computeShapes(o.cloud.points);
  o.likelihood = likelihood;
  return o;
}

// A box of footprint sx x sy centred at (x, y), from z0 to z1.
ts::SceneBox boxAt(double x, double y, double sx, double sy, double z0, double z1) {
  return ts::SceneBox{{x, y, 0.5 * (z0 + z1)}, {sx, sy, z1 - z0}, 0.0};
}

std::vector<std::uint64_t> values(const std::vector<ObjectId>& ids) {
  std::vector<std::uint64_t> out;
  for (ObjectId id : ids) out.push_back(id.value);
  return out;
}

// A kitchen: a table with a mug and a coffeemaker on it, a mug hovering
// above it (held in a hand), mugs and a coffee cup on the floor, a chair.
class KitchenMap : public ::testing::Test {
 protected:
  void SetUp() override {
    add(1, makeObject("Mug", boxAt(0.6, 0.8, 0.1, 0.1, kTableTopZ, 0.85), 0.9));
    add(2, makeObject("Coffee cup", boxAt(3.0, 0.0, 0.1, 0.1, 0.0, 0.1), 0.3));
    add(3, makeObject("Table", boxAt(1.0, 1.0, 1.2, 0.8, 0.0, kTableTopZ), 0.95));
    add(4, makeObject("Coffeemaker", boxAt(1.4, 1.2, 0.2, 0.2, kTableTopZ, 1.05), 0.8));
    add(5, makeObject("Chair", boxAt(-2.0, -2.0, 0.4, 0.4, 0.0, 0.8), 0.6));
    add(6, makeObject("Mug", boxAt(1.0, 3.0, 0.1, 0.1, 0.0, 0.1), 0.7));
    add(7, makeObject("Mug", boxAt(2.0, 1.2, 0.1, 0.1, 0.0, 0.1), 0.5));
    add(8, makeObject("Mug", boxAt(1.2, 0.8, 0.1, 0.1, 1.0, 1.1), 0.4));
  }
  void add(std::uint64_t expected_id, MapObject o) { ASSERT_EQ(map_.insert(std::move(o)).value, expected_id); }

  std::vector<std::uint64_t> find(const ObjectFilter& f) const {
    const StatusOr<std::vector<ObjectId>> r = findObjects(map_, labels_, f);
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? values(*r) : std::vector<std::uint64_t>{};
  }

  ObjectMap map_;
  LabelPolicy labels_ = LabelPolicy::defaults();
};

ObjectFilter withLabels(std::vector<std::string> labels) {
  ObjectFilter f;
  f.labels = std::move(labels);
  return f;
}

TEST_F(KitchenMap, EmptyFilterFindsEverythingInIdOrder) {
  EXPECT_EQ(find({}), (std::vector<std::uint64_t>{1, 2, 3, 4, 5, 6, 7, 8}));
}

TEST_F(KitchenMap, LabelQueryUsesSynonyms) {
  EXPECT_EQ(find(withLabels({"cup"})), (std::vector<std::uint64_t>{1, 2, 6, 7, 8})) << "cup finds Mug and Coffee cup";
  EXPECT_EQ(find(withLabels({"Coffee cup"})), (std::vector<std::uint64_t>{2}));
  EXPECT_EQ(find(withLabels({"TABLE"})), (std::vector<std::uint64_t>{3}));
  EXPECT_EQ(find(withLabels({"chair", "coffee machine"})), (std::vector<std::uint64_t>{4, 5})) << "any of the terms";
  EXPECT_TRUE(find(withLabels({"Sofa"})).empty());
}

TEST_F(KitchenMap, MinLikelihood) {
  ObjectFilter f;
  f.min_likelihood = 0.75;
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{1, 3, 4}));
  f.min_likelihood = 0.9;
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{1, 3})) << "the bound is inclusive";
}

TEST_F(KitchenMap, RegionBoxPolygonAndCircleTestTheFootprintCentroid) {
  ObjectFilter f;
  f.region = Box2{{0.0, 0.0}, {1.7, 1.5}};
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{1, 3, 4, 8}));
  f.region = Polygon2{{3.5, 0.0}, {3.0, 0.5}, {2.5, 0.0}, {3.0, -0.5}};  // a diamond around (3, 0)
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{2}));
  f.region = CircleRegion{{1.0, 1.0}, 0.3};
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{3, 8}));
  // The table's footprint overlaps this box, but its centroid (1, 1) is outside.
  f.region = Box2{{1.5, 0.0}, {2.5, 2.0}};
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{7}));
}

TEST_F(KitchenMap, ARegionTestsTheCentroidOrTheWholeFootprintAsAsked) {
  ObjectFilter f;
  // The table's x ends at 1.6, the coffeemaker's at 1.5: only the mug at x 2 is inside.
  f.region = Box2{{1.55, 0.0}, {2.5, 2.0}};
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{7})) << "the table's centroid (1, 1) is outside";
  f.region_test = RegionTest::kIntersects;
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{3, 7})) << "the table's footprint reaches in";
  f.region_test = RegionTest::kWithin;
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{7}));

  // The hovering mug's centroid is 0.28 m from (1, 1), its far corner 0.35 m.
  f.region = CircleRegion{{1.0, 1.0}, 0.3};
  f.region_test = RegionTest::kCentroid;
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{3, 8}));
  f.region_test = RegionTest::kIntersects;
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{3, 8}));
  f.region_test = RegionTest::kWithin;
  EXPECT_TRUE(find(f).empty());

  // "Objects inside the table's footprint": what stands on it (or hovers
  // above it), and the table itself; not the mug on the floor beside it.
  f.region = map_.find(ObjectId{3})->shapes.footprint;
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{1, 3, 4, 8}));
  f.region = Box2{{0.3, 0.5}, {2.0, 1.5}};  // the table and, half in, the mug at (2, 1.2)
  f.region_test = RegionTest::kIntersects;
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{1, 3, 4, 7, 8}));
  f.region_test = RegionTest::kWithin;
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{1, 3, 4, 8}));
}

TEST_F(KitchenMap, FiltersCombineAndLimitCapsInIdOrder) {
  ObjectFilter f = withLabels({"cup"});
  f.min_likelihood = 0.6;
  f.region = CircleRegion{{1.0, 1.0}, 3.0};
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{1, 6}));
  ObjectFilter limited = withLabels({"cup"});
  limited.limit = 2;
  EXPECT_EQ(find(limited), (std::vector<std::uint64_t>{1, 2}));
}

TEST_F(KitchenMap, IdsSelectObjectsAndCombineWithTheOtherCriteria) {
  ObjectFilter f;
  f.ids = {ObjectId{4}, ObjectId{1}, ObjectId{99}};
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{1, 4})) << "unknown ids select nothing; results stay in id order";
  f.labels = {"cup"};
  EXPECT_EQ(find(f), (std::vector<std::uint64_t>{1}));
}

TEST_F(KitchenMap, NearestObjectsAscendingByFootprintDistance) {
  const StatusOr<std::vector<Neighbour>> r = nearestObjects(map_, labels_, {3.0, 0.0}, 3, {});
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->size(), 3u);
  // The coffee cup contains the point; then the floor mug at (0.95, 1.15)
  // away and the table at (1.4, 0.6).
  EXPECT_EQ((*r)[0].id.value, 2u);
  EXPECT_NEAR((*r)[0].distance_m, 0.0, 1e-6);
  EXPECT_EQ((*r)[1].id.value, 7u);
  EXPECT_NEAR((*r)[1].distance_m, std::hypot(0.95, 1.15), 1e-5);
  EXPECT_EQ((*r)[2].id.value, 3u);
  EXPECT_NEAR((*r)[2].distance_m, std::hypot(1.4, 0.6), 1e-5);
}

TEST_F(KitchenMap, NearestObjectsWithAFilterIgnoresLimit) {
  ObjectFilter f = withLabels({"Mug"});
  f.limit = 1;
  const StatusOr<std::vector<Neighbour>> r = nearestObjects(map_, labels_, {1.0, 1.0}, 2, f);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->size(), 2u);
  // Mug 8's footprint reaches to (1.15, 0.85): (0.15, 0.15) away; mug 1's to (0.65, 0.85): (0.35, 0.15).
  EXPECT_EQ((*r)[0].id.value, 8u);
  EXPECT_NEAR((*r)[0].distance_m, std::hypot(0.15, 0.15), 1e-5);
  EXPECT_EQ((*r)[1].id.value, 1u);
  EXPECT_NEAR((*r)[1].distance_m, std::hypot(0.35, 0.15), 1e-5);
}

TEST(NearestObjects, TiesAreBrokenById) {
  ObjectMap map;
  map.insert(makeObject("Box", boxAt(5.0, 5.0, 0.2, 0.2, 0.0, 0.2), 1.0));   // id 1, far
  map.insert(makeObject("Box", boxAt(0.0, 2.0, 0.2, 0.2, 0.0, 0.2), 1.0));   // id 2, 1.9 away
  map.insert(makeObject("Box", boxAt(-2.0, 0.0, 0.2, 0.2, 0.0, 0.2), 1.0));  // id 3, 1.9 away
  map.insert(makeObject("Box", boxAt(2.0, 0.0, 0.2, 0.2, 0.0, 0.2), 1.0));   // id 4, 1.9 away
  const StatusOr<std::vector<Neighbour>> two = nearestObjects(map, LabelPolicy::defaults(), {0, 0}, 2, {});
  ASSERT_TRUE(two.ok()) << two.status();
  ASSERT_EQ(two->size(), 2u);
  EXPECT_EQ((*two)[0].id.value, 2u);
  EXPECT_EQ((*two)[1].id.value, 3u);
  EXPECT_NEAR((*two)[0].distance_m, 1.9, 1e-5);
  const StatusOr<std::vector<Neighbour>> all = nearestObjects(map, LabelPolicy::defaults(), {0, 0}, 10, {});
  ASSERT_TRUE(all.ok());
  ASSERT_EQ(all->size(), 4u) << "k larger than the map gives the whole map";
  EXPECT_EQ((*all)[2].id.value, 4u);
  EXPECT_EQ((*all)[3].id.value, 1u);
}

TEST_F(KitchenMap, MugNearCoffeemakerWithinOneAndAHalfMetresSortedByDistance) {
  const StatusOr<std::vector<ObjectPair>> r =
      nearPairs(map_, labels_, withLabels({"Mug"}), withLabels({"Coffeemaker"}), 1.5);
  ASSERT_TRUE(r.ok()) << r.status();
  // Coffeemaker footprint [1.3, 1.5] x [1.1, 1.3]. Mug 8: (0.05, 0.25) away;
  // mug 7: (0.45, 0); mug 1: (0.65, 0.25); mug 6: (0.25, 1.65) = 1.67 and the
  // coffee cup (1.45, 1.05) = 1.79 are too far.
  ASSERT_EQ(r->size(), 3u);
  const std::uint64_t expected_a[] = {8, 7, 1};
  const double expected_d[] = {std::hypot(0.05, 0.25), 0.45, std::hypot(0.65, 0.25)};
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ((*r)[i].a.value, expected_a[i]) << "pair " << i;
    EXPECT_EQ((*r)[i].b.value, 4u);
    EXPECT_NEAR((*r)[i].distance_m, expected_d[i], 1e-5);
  }
  ObjectFilter first = withLabels({"Mug"});
  first.limit = 1;
  const StatusOr<std::vector<ObjectPair>> capped = nearPairs(map_, labels_, first, withLabels({"Coffeemaker"}), 1.5);
  ASSERT_TRUE(capped.ok());
  ASSERT_EQ(capped->size(), 1u);
  EXPECT_EQ((*capped)[0].a.value, 8u) << "the limit keeps the nearest pairs";
}

TEST_F(KitchenMap, NearPairsNeverPairAnObjectWithItself) {
  const StatusOr<std::vector<ObjectPair>> r = nearPairs(map_, labels_, withLabels({"Mug"}), withLabels({"Mug"}), 10.0);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_FALSE(r->empty());
  for (const ObjectPair& p : *r) EXPECT_NE(p.a, p.b);
}

TEST_F(KitchenMap, MugOnTable) {
  const StatusOr<std::vector<ObjectPair>> r = onPairs(map_, labels_, withLabels({"Mug"}), withLabels({"Table"}));
  ASSERT_TRUE(r.ok()) << r.status();
  // Mug 1 stands on the table; mug 8 hovers 0.25 m above it; mugs 6 and 7
  // stand on the floor (one next to the table).
  ASSERT_EQ(r->size(), 1u);
  EXPECT_EQ((*r)[0].a.value, 1u);
  EXPECT_EQ((*r)[0].b.value, 3u);
  EXPECT_NEAR((*r)[0].distance_m, 0.0, 1e-6);

  OnConfig loose;
  loose.max_gap_m = 0.3;
  const StatusOr<std::vector<ObjectPair>> r2 =
      onPairs(map_, labels_, withLabels({"Mug"}), withLabels({"Table"}), loose);
  ASSERT_TRUE(r2.ok());
  ASSERT_EQ(r2->size(), 2u);
  EXPECT_EQ((*r2)[1].a.value, 8u);
  EXPECT_NEAR((*r2)[1].distance_m, 0.25, 1e-5);
}

TEST(OnPairs, AnObjectMostlyOverTheEdgeIsNotOn) {
  ObjectMap map;
  map.insert(makeObject("Table", boxAt(0.0, 0.0, 1.0, 1.0, 0.0, kTableTopZ), 1.0));
  // 0.2 wide, its centre 0.05 beyond the table's edge at x = 0.5: 25 % inside.
  map.insert(makeObject("Mug", boxAt(0.55, 0.0, 0.2, 0.1, kTableTopZ, 0.85), 1.0));
  // 75 % inside.
  map.insert(makeObject("Mug", boxAt(0.45, 0.3, 0.2, 0.1, kTableTopZ, 0.85), 1.0));
  const StatusOr<std::vector<ObjectPair>> r =
      onPairs(map, LabelPolicy::defaults(), withLabels({"Mug"}), withLabels({"Table"}));
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->size(), 1u);
  EXPECT_EQ((*r)[0].a.value, 3u);
}

TEST_F(KitchenMap, InvalidFiltersReturnInvalidArgument) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<ObjectFilter> bad(10);
  bad[0].labels = {""};
  bad[1].labels = {"Mug", "   "};
  bad[2].min_likelihood = 1.5;
  bad[3].min_likelihood = nan;
  bad[4].region = Box2{{1.0, 0.0}, {0.0, 1.0}};
  bad[5].region = Polygon2{{0, 0}, {1, 1}};
  bad[6].region = Polygon2{{0, 0}, {1, 1}, {2, 2}};  // no area
  bad[7].region = CircleRegion{{0, 0}, -1.0};
  // A pentagram, and a bow tie: their edges cross (the proto asks for a simple polygon).
  Polygon2 pentagram;
  for (int k = 0; k < 5; ++k) pentagram.push_back({std::cos(k * 4 * M_PI / 5), std::sin(k * 4 * M_PI / 5)});
  bad[8].region = pentagram;
  bad[9].region = Polygon2{{0, 0}, {2, 2}, {2, 0}, {0, 2}};
  for (std::size_t i = 0; i < bad.size(); ++i) {
    const StatusOr<std::vector<ObjectId>> r = findObjects(map_, labels_, bad[i]);
    ASSERT_FALSE(r.ok()) << "filter " << i;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << "filter " << i;
    EXPECT_FALSE(nearestObjects(map_, labels_, {0, 0}, 1, bad[i]).ok()) << "filter " << i;
    EXPECT_FALSE(nearPairs(map_, labels_, bad[i], {}, 1.0).ok()) << "filter " << i;
    EXPECT_FALSE(nearPairs(map_, labels_, {}, bad[i], 1.0).ok()) << "filter " << i;
    EXPECT_FALSE(onPairs(map_, labels_, bad[i], {}).ok()) << "filter " << i;
  }
}

TEST_F(KitchenMap, SimplePolygonsOfEitherOrientationAreRegions) {
  ObjectFilter ccw, cw;
  ccw.region = Polygon2{{-10, -10}, {10, -10}, {10, 10}, {0, 12}, {-10, 10}};
  cw.region = Polygon2{{-10, 10}, {0, 12}, {10, 10}, {10, -10}, {-10, -10}};
  const StatusOr<std::vector<ObjectId>> a = findObjects(map_, labels_, ccw), b = findObjects(map_, labels_, cw);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(*a, *b);
  EXPECT_FALSE(a->empty());
}

TEST_F(KitchenMap, InvalidQueryArgumentsReturnInvalidArgument) {
  EXPECT_EQ(nearestObjects(map_, labels_, {0, 0}, 0, {}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(nearestObjects(map_, labels_, {std::numeric_limits<double>::quiet_NaN(), 0}, 1, {}).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(nearPairs(map_, labels_, {}, {}, -1.0).status().code(), StatusCode::kInvalidArgument);
  OnConfig bad_on;
  bad_on.min_footprint_inside = 0.0;
  EXPECT_EQ(onPairs(map_, labels_, {}, {}, bad_on).status().code(), StatusCode::kInvalidArgument);
}

TEST(Queries, EmptyMapGivesEmptyResults) {
  const ObjectMap map;
  const LabelPolicy labels = LabelPolicy::defaults();
  const StatusOr<std::vector<ObjectId>> found = findObjects(map, labels, {});
  ASSERT_TRUE(found.ok());
  EXPECT_TRUE(found->empty());
  const StatusOr<std::vector<Neighbour>> nearest = nearestObjects(map, labels, {0, 0}, 3, {});
  ASSERT_TRUE(nearest.ok());
  EXPECT_TRUE(nearest->empty());
}

}  // namespace
}  // namespace semmap
