// The queries answer through the R-tree (incremental nearest, region and id
// candidates, pair partners); these tests hold them to brute-force
// references that scan every object, on random maps with every kind of
// footprint (empty, a point, a segment, polygons of any size), and check
// that copies of an ObjectMap are independent snapshots.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <random>
#include <set>
#include <tuple>

#include "semmap/core/geometry2d.h"
#include "semmap/core/queries.h"
#include "semmap/core/shapes.h"

namespace semmap {
namespace {

const std::vector<std::string> kLabels = {"Mug", "Coffee cup", "Chair", "Couch", "Table", "Desk", "Book", "Lamp"};
const std::vector<std::string> kTerms = {"cup", "mug", "seat", "table", "Lamp", " BOOK ", "chair", "Sofa"};
const std::vector<std::string> kRobots = {"a", "b"};
constexpr double kSideM = 30.0;

// An object of random size (up to a few metres) and shape. Some have no
// cloud (empty footprint), one point or two (a point or a segment).
MapObject randomObject(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  MapObject o;
  o.label = kLabels[rng() % kLabels.size()];
  o.likelihood = unit(rng);
  if (rng() % 3 == 0) o.seen_by[kRobots[rng() % kRobots.size()]] = Sighting{0.0, 1.0, 1};
  const int kind = static_cast<int>(rng() % 20);
  const std::size_t points = kind == 0 ? 0 : kind == 1 ? 1 : kind == 2 ? 2 : 3 + rng() % 12;
  const double cx = kSideM * unit(rng), cy = kSideM * unit(rng);
  const double size = rng() % 10 == 0 ? 3.0 * unit(rng) : 0.5 * unit(rng);
  Cloud cloud;
  for (std::size_t i = 0; i < points; ++i) {
    cloud.emplace_back(static_cast<float>(cx + size * (unit(rng) - 0.5)), static_cast<float>(cy + size * (unit(rng) - 0.5)),
                       static_cast<float>(unit(rng)));
  }
  o.shapes = computeShapes(cloud);
  o.cloud = singleObservation(std::move(cloud));
  return o;
}

// A map built with inserts, then thinned and reshaped with erase, replace
// and restore, so the index has seen every kind of update.
ObjectMap randomMap(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  ObjectMap map;
  for (std::size_t i = 0; i < n; ++i) map.insert(randomObject(rng));
  std::vector<ObjectId> erased;
  for (std::uint64_t id = 1; id <= n; ++id) {
    if (rng() % 10 == 0) {
      EXPECT_TRUE(map.erase(ObjectId{id}));
      erased.push_back(ObjectId{id});
    } else if (rng() % 5 == 0) {
      MapObject moved = randomObject(rng);
      moved.id = ObjectId{id};
      EXPECT_TRUE(map.replace(std::move(moved)));
    } else if (rng() % 5 == 0) {
      MapObject same = *map.find(ObjectId{id});
      same.likelihood = std::uniform_real_distribution<double>(0.0, 1.0)(rng);
      EXPECT_TRUE(map.replace(std::move(same)));
    }
  }
  // Half of the erased ids come back as restored objects (out of id order).
  std::shuffle(erased.begin(), erased.end(), rng);
  for (std::size_t i = 0; i < erased.size() / 2; ++i) {
    MapObject back = randomObject(rng);
    back.id = erased[i];
    EXPECT_TRUE(map.restore(std::move(back)));
  }
  return map;
}

// --- brute-force references, written from the documented semantics ---

bool refInRegion(const Point2& p, const Region& region) {
  if (const auto* box = std::get_if<Box2>(&region)) {
    return p.x >= box->min.x && p.x <= box->max.x && p.y >= box->min.y && p.y <= box->max.y;
  }
  if (const auto* polygon = std::get_if<Polygon2>(&region)) return polygonContains(*polygon, p);
  const auto& c = std::get<CircleRegion>(region);
  return std::hypot(p.x - c.center.x, p.y - c.center.y) <= c.radius_m;
}

bool refMatches(const ObjectFilter& f, const MapObject& o, const LabelPolicy& policy) {
  if (o.likelihood < f.min_likelihood) return false;
  if (!f.ids.empty() && std::find(f.ids.begin(), f.ids.end(), o.id) == f.ids.end()) return false;
  if (!f.seen_by.empty() && !o.seen_by.count(f.seen_by)) return false;
  if (!f.labels.empty() &&
      std::none_of(f.labels.begin(), f.labels.end(), [&](const std::string& q) { return policy.matchesQuery(q, o.label); })) {
    return false;
  }
  return !f.region || refInRegion(o.shapes.centroid_2d, *f.region);
}

std::vector<ObjectId> refFind(const ObjectMap& map, const LabelPolicy& policy, const ObjectFilter& f) {
  std::vector<ObjectId> out;
  for (const auto& [id, o] : map.objects()) {
    if (refMatches(f, o, policy)) out.push_back(id);
  }
  if (f.limit && out.size() > f.limit) out.resize(f.limit);
  return out;
}

std::vector<Neighbour> refNearest(const ObjectMap& map, const LabelPolicy& policy, const Point2& p, std::size_t k,
                                  const ObjectFilter& f) {
  std::vector<Neighbour> all;
  for (const auto& [id, o] : map.objects()) {
    if (!o.shapes.footprint.empty() && refMatches(f, o, policy)) {
      all.push_back({id, pointPolygonDistance(p, o.shapes.footprint)});
    }
  }
  std::sort(all.begin(), all.end(), [](const Neighbour& a, const Neighbour& b) {
    return a.distance_m != b.distance_m ? a.distance_m < b.distance_m : a.id < b.id;
  });
  if (all.size() > k) all.resize(k);
  return all;
}

// The objects passing `f`, with their footprints' bounding boxes: a pair
// whose boxes are farther apart than r cannot be within r, which keeps the
// all-pairs references fast enough without relying on the index.
struct Candidate {
  const MapObject* object;
  Box2 bounds;
};

std::vector<Candidate> refCandidates(const ObjectMap& map, const LabelPolicy& policy, const ObjectFilter& f) {
  std::vector<Candidate> out;
  for (const auto& [id, o] : map.objects()) {
    if (o.shapes.footprint.empty() || !refMatches(f, o, policy)) continue;
    Box2 b{o.shapes.footprint.front(), o.shapes.footprint.front()};
    for (const Point2& p : o.shapes.footprint) {
      b.min = {std::min(b.min.x, p.x), std::min(b.min.y, p.y)};
      b.max = {std::max(b.max.x, p.x), std::max(b.max.y, p.y)};
    }
    out.push_back({&o, b});
  }
  return out;
}

double boxGap(const Box2& a, const Box2& b) {
  const double dx = std::max({0.0, a.min.x - b.max.x, b.min.x - a.max.x});
  const double dy = std::max({0.0, a.min.y - b.max.y, b.min.y - a.max.y});
  return std::hypot(dx, dy);
}

std::vector<ObjectPair> refNear(const ObjectMap& map, const LabelPolicy& policy, const ObjectFilter& fa,
                                const ObjectFilter& fb, double r) {
  std::vector<ObjectPair> out;
  const std::vector<Candidate> as = refCandidates(map, policy, fa), bs = refCandidates(map, policy, fb);
  for (const Candidate& a : as) {
    for (const Candidate& b : bs) {
      if (a.object->id == b.object->id || boxGap(a.bounds, b.bounds) > r) continue;
      const double d = polygonDistance(a.object->shapes.footprint, b.object->shapes.footprint);
      if (d <= r) out.push_back({a.object->id, b.object->id, d});
    }
  }
  std::sort(out.begin(), out.end(), [](const ObjectPair& x, const ObjectPair& y) {
    if (x.distance_m != y.distance_m) return x.distance_m < y.distance_m;
    return x.a != y.a ? x.a < y.a : x.b < y.b;
  });
  if (fa.limit && out.size() > fa.limit) out.resize(fa.limit);
  return out;
}

std::vector<ObjectPair> refOn(const ObjectMap& map, const LabelPolicy& policy, const ObjectFilter& fa,
                              const ObjectFilter& fb, const OnConfig& config) {
  std::vector<ObjectPair> out;
  const std::vector<Candidate> as = refCandidates(map, policy, fa), bs = refCandidates(map, policy, fb);
  for (const Candidate& a : as) {
    const double area = polygonArea(a.object->shapes.footprint);
    if (area <= 0.0) continue;
    for (const Candidate& b : bs) {
      // Footprints that share area have overlapping boxes.
      if (a.object->id == b.object->id || boxGap(a.bounds, b.bounds) > 0.0) continue;
      const double gap = std::abs(a.object->shapes.z_min_m - b.object->shapes.z_max_m);
      if (gap > config.max_gap_m) continue;
      if (intersectionArea(a.object->shapes.footprint, b.object->shapes.footprint) / area <
          config.min_footprint_inside) {
        continue;
      }
      out.push_back({a.object->id, b.object->id, gap});
      if (fa.limit && out.size() >= fa.limit) return out;
    }
  }
  return out;
}

// --- random query inputs ---

Point2 randomPoint(std::mt19937_64& rng) {
  // Sometimes outside the occupied square, where every object is far.
  std::uniform_real_distribution<double> coordinate(-0.2 * kSideM, 1.2 * kSideM);
  return {coordinate(rng), coordinate(rng)};
}

ObjectFilter randomFilter(std::mt19937_64& rng, const ObjectMap& map) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  ObjectFilter f;
  if (rng() % 2) f.labels.push_back(kTerms[rng() % kTerms.size()]);
  if (rng() % 4 == 0) f.labels.push_back(kTerms[rng() % kTerms.size()]);
  if (rng() % 3 == 0) f.min_likelihood = unit(rng);
  if (rng() % 6 == 0) f.seen_by = kRobots[rng() % kRobots.size()];
  if (rng() % 4 == 0) {
    const std::size_t count = 1 + rng() % 8;
    for (std::size_t i = 0; i < count; ++i) f.ids.push_back(ObjectId{1 + rng() % (map.nextId() + 3)});  // some unknown
  }
  switch (rng() % 6) {
    case 0: {
      const Point2 a = randomPoint(rng), b = randomPoint(rng);
      f.region = Box2{{std::min(a.x, b.x), std::min(a.y, b.y)}, {std::max(a.x, b.x), std::max(a.y, b.y)}};
      break;
    }
    case 1:
      f.region = CircleRegion{randomPoint(rng), 8.0 * unit(rng)};
      break;
    case 2: {
      const Point2 c = randomPoint(rng);
      const double s = 1.0 + 6.0 * unit(rng);
      f.region = Polygon2{{c.x - s, c.y - s}, {c.x + s, c.y - 0.5 * s}, {c.x, c.y + s}};
      break;
    }
    default:
      break;
  }
  if (rng() % 3 == 0) f.limit = 1 + rng() % 10;
  return f;
}

void expectSameNeighbours(const std::vector<Neighbour>& got, const std::vector<Neighbour>& want, int trial) {
  ASSERT_EQ(got.size(), want.size()) << "trial " << trial;
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].id, want[i].id) << "trial " << trial << " rank " << i;
    EXPECT_EQ(got[i].distance_m, want[i].distance_m) << "trial " << trial << " rank " << i;
  }
}

void expectSamePairs(const std::vector<ObjectPair>& got, const std::vector<ObjectPair>& want, int trial) {
  ASSERT_EQ(got.size(), want.size()) << "trial " << trial;
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].a, want[i].a) << "trial " << trial << " pair " << i;
    EXPECT_EQ(got[i].b, want[i].b) << "trial " << trial << " pair " << i;
    EXPECT_EQ(got[i].distance_m, want[i].distance_m) << "trial " << trial << " pair " << i;
  }
}

// The same objects reloaded at once (ObjectMap::restored: a packed index),
// then changed a little, so that R* insertions and removals run on a
// bulk-loaded tree too.
ObjectMap bulkRestored(const ObjectMap& map, std::uint64_t seed) {
  std::vector<std::shared_ptr<const MapObject>> pieces;
  for (const auto& [id, o] : map.objects()) pieces.push_back(std::make_shared<const MapObject>(o));
  std::optional<ObjectMap> out = ObjectMap::restored(map.nextId(), std::move(pieces));
  EXPECT_TRUE(out.has_value());
  if (!out) return {};
  EXPECT_EQ(out->size(), map.size());
  EXPECT_EQ(out->unindexed(), map.unindexed());
  std::mt19937_64 rng(seed);
  for (int i = 0; i < 100; ++i) {
    const ObjectId id = std::next(out->objects().begin(), static_cast<std::ptrdiff_t>(rng() % out->size()))->first;
    if (i % 3 == 0) {
      EXPECT_TRUE(out->erase(id));
    } else if (i % 3 == 1) {
      MapObject moved = randomObject(rng);
      moved.id = id;
      EXPECT_TRUE(out->replace(std::move(moved)));
    } else {
      out->insert(randomObject(rng));
    }
  }
  return std::move(*out);
}

// Every query test runs on a map built object by object and on one
// reloaded in bulk (the second parameter).
class RandomMap : public ::testing::TestWithParam<std::tuple<std::uint64_t, bool>> {
 protected:
  void SetUp() override {
    map_ = randomMap(1500, seed());
    if (std::get<1>(GetParam())) map_ = bulkRestored(map_, seed() + 100);
  }
  std::uint64_t seed() const { return std::get<0>(GetParam()); }
  ObjectMap map_;
  LabelPolicy policy_ = LabelPolicy::defaults();
};

TEST_P(RandomMap, FindObjectsMatchesALinearScan) {
  std::mt19937_64 rng(seed() + 1);
  int answered = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const ObjectFilter f = randomFilter(rng, map_);
    const StatusOr<std::vector<ObjectId>> got = findObjects(map_, policy_, f);
    ASSERT_TRUE(got.ok()) << got.status();
    EXPECT_EQ(*got, refFind(map_, policy_, f)) << "trial " << trial;
    answered += got->empty() ? 0 : 1;
  }
  EXPECT_GT(answered, 100) << "most random filters find something";
}

TEST_P(RandomMap, NearestMatchesSortingEveryObject) {
  std::mt19937_64 rng(seed() + 2);
  int answered = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const Point2 p = randomPoint(rng);
    const std::size_t k = rng() % 4 == 0 ? 1 + rng() % 200 : 1 + rng() % 5;
    const ObjectFilter f = rng() % 3 == 0 ? ObjectFilter{} : randomFilter(rng, map_);
    const StatusOr<std::vector<Neighbour>> got = nearestObjects(map_, policy_, p, k, f);
    ASSERT_TRUE(got.ok()) << got.status();
    expectSameNeighbours(*got, refNearest(map_, policy_, p, k, f), trial);
    answered += got->empty() ? 0 : 1;
  }
  EXPECT_GT(answered, 100);
}

TEST_P(RandomMap, NearMatchesTestingEveryPair) {
  std::mt19937_64 rng(seed() + 3);
  int answered = 0;
  for (int trial = 0; trial < 60; ++trial) {
    const ObjectFilter fa = randomFilter(rng, map_), fb = randomFilter(rng, map_);
    const double r = rng() % 5 == 0 ? 0.0 : 2.0 * std::uniform_real_distribution<double>(0.0, 1.0)(rng);
    const StatusOr<std::vector<ObjectPair>> got = nearPairs(map_, policy_, fa, fb, r);
    ASSERT_TRUE(got.ok()) << got.status();
    expectSamePairs(*got, refNear(map_, policy_, fa, fb, r), trial);
    answered += got->empty() ? 0 : 1;
  }
  EXPECT_GT(answered, 10);
}

TEST_P(RandomMap, OnMatchesTestingEveryPair) {
  std::mt19937_64 rng(seed() + 4);
  OnConfig loose;
  loose.max_gap_m = 1.0;  // the random objects' heights are spread over a metre
  loose.min_footprint_inside = 0.2;
  int answered = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const ObjectFilter fa = randomFilter(rng, map_), fb = randomFilter(rng, map_);
    const StatusOr<std::vector<ObjectPair>> got = onPairs(map_, policy_, fa, fb, loose);
    ASSERT_TRUE(got.ok()) << got.status();
    expectSamePairs(*got, refOn(map_, policy_, fa, fb, loose), trial);
    answered += got->empty() ? 0 : 1;
  }
  EXPECT_GT(answered, 5);
}

TEST_P(RandomMap, EnvelopeDistanceVisitsEveryIndexedObjectOnceInOrder) {
  std::mt19937_64 rng(seed() + 5);
  std::size_t indexed = 0;
  for (const auto& [id, o] : map_.objects()) indexed += o.shapes.footprint.empty() ? 0 : 1;
  for (int trial = 0; trial < 20; ++trial) {
    const Point2 p = randomPoint(rng);
    std::set<ObjectId> seen;
    double last = -1.0;
    map_.visitByEnvelopeDistance(p, [&](const ObjectMap::Indexed& entry) {
      const ObjectId id = entry.id;
      const double d = entry.envelope_distance_m;
      EXPECT_TRUE(seen.insert(id).second) << "visited twice: " << id.value;
      EXPECT_GE(d, last) << "out of order at " << id.value;
      EXPECT_LE(d, pointPolygonDistance(p, map_.find(id)->shapes.footprint) + 1e-12)
          << "an envelope distance bounds the footprint distance from below";
      EXPECT_EQ(entry.label_fingerprint, labelFingerprint(map_.find(id)->label)) << id.value;
      last = d;
      return true;
    });
    EXPECT_EQ(seen.size(), indexed) << "trial " << trial;
  }
}

TEST_P(RandomMap, EnvelopeDistanceWithALabelFilterVisitsTheUnfilteredOrderLessTheOtherLabels) {
  std::mt19937_64 rng(seed() + 6);
  std::vector<std::uint32_t> fingerprints;
  for (const auto& [id, o] : map_.objects()) fingerprints.push_back(labelFingerprint(o.label));
  ASSERT_FALSE(fingerprints.empty());
  for (int trial = 0; trial < 20; ++trial) {
    const Point2 p = randomPoint(rng);
    const std::uint32_t wanted = fingerprints[rng() % fingerprints.size()];
    std::vector<ObjectId> expected;
    map_.visitByEnvelopeDistance(p, [&](const ObjectMap::Indexed& entry) {
      if (entry.label_fingerprint == wanted) expected.push_back(entry.id);
      return true;
    });
    ASSERT_FALSE(expected.empty()) << "trial " << trial;
    // Every first search size, and visitors that stop early: the same
    // sequence (or its start), and no other label ever visited.
    for (const std::size_t expected_visits : {std::size_t{1}, std::size_t{3}, std::size_t{16}, std::size_t{100000}}) {
      for (const std::size_t stop_after : {std::size_t{1}, expected.size() / 2 + 1, expected.size()}) {
        std::vector<ObjectId> got;
        map_.visitByEnvelopeDistance(
            p,
            [&](const ObjectMap::Indexed& entry) {
              EXPECT_EQ(entry.label_fingerprint, wanted);
              got.push_back(entry.id);
              return got.size() < stop_after;
            },
            [&](std::uint32_t fingerprint) { return fingerprint == wanted; }, expected_visits);
        EXPECT_EQ(got, std::vector<ObjectId>(expected.begin(), expected.begin() + static_cast<std::ptrdiff_t>(stop_after)))
            << "trial " << trial << ", first search " << expected_visits << ", stop after " << stop_after;
      }
    }
  }
}

TEST_P(RandomMap, EnvelopeIntersectsWithALabelFilterFindsTheUnfilteredLessTheOtherLabels) {
  std::mt19937_64 rng(seed() + 7);
  std::vector<std::uint32_t> fingerprints;
  for (const auto& [id, o] : map_.objects()) fingerprints.push_back(labelFingerprint(o.label));
  ASSERT_FALSE(fingerprints.empty());
  int found = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const Point2 a = randomPoint(rng), b = randomPoint(rng);
    const Box2 box{{std::min(a.x, b.x), std::min(a.y, b.y)}, {std::max(a.x, b.x), std::max(a.y, b.y)}};
    const std::uint32_t wanted = fingerprints[rng() % fingerprints.size()];
    std::vector<ObjectId> expected;
    for (ObjectId id : map_.envelopeIntersects(box)) {
      if (labelFingerprint(map_.find(id)->label) == wanted) expected.push_back(id);
    }
    EXPECT_EQ(map_.envelopeIntersects(box, [&](std::uint32_t fingerprint) { return fingerprint == wanted; }), expected)
        << "trial " << trial;
    found += expected.empty() ? 0 : 1;
  }
  EXPECT_GT(found, 5);
}

INSTANTIATE_TEST_SUITE_P(Seeds, RandomMap,
                         ::testing::Combine(::testing::Values(1u, 2u, 3u), ::testing::Bool()));

TEST(ObjectMapRestore, ABulkReloadRefusesIdsThatBreakTheRules) {
  auto piece = [](std::uint64_t id) {
    MapObject o;
    o.id = ObjectId{id};
    o.label = "Mug";
    o.shapes = computeShapes({{0.0f, 0.0f, 0.0f}, {1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}});
    return std::make_shared<const MapObject>(std::move(o));
  };
  EXPECT_TRUE(ObjectMap::restored(10, {piece(1), piece(4), piece(9)}).has_value());
  EXPECT_TRUE(ObjectMap::restored(1, {}).has_value());
  EXPECT_FALSE(ObjectMap::restored(0, {}).has_value()) << "next id 0";
  EXPECT_FALSE(ObjectMap::restored(10, {piece(0)}).has_value()) << "id 0";
  EXPECT_FALSE(ObjectMap::restored(10, {piece(4), piece(4)}).has_value()) << "repeated";
  EXPECT_FALSE(ObjectMap::restored(10, {piece(4), piece(2)}).has_value()) << "descending";
  EXPECT_FALSE(ObjectMap::restored(10, {piece(10)}).has_value()) << "not below next id";
  EXPECT_FALSE(ObjectMap::restored(10, {nullptr}).has_value());
  const std::optional<ObjectMap> map = ObjectMap::restored(10, {piece(1), piece(4), piece(9)});
  ASSERT_TRUE(map.has_value());
  EXPECT_EQ(map->nextId(), 10u);
  EXPECT_EQ(map->envelopeIntersects({{0.2, 0.2}, {0.3, 0.3}}), (std::vector<ObjectId>{ObjectId{1}, ObjectId{4}, ObjectId{9}}));
}

TEST(ObjectMapCopy, ACopyKeepsItsStateWhileTheOriginalChanges) {
  ObjectMap map = randomMap(200, 9);
  const ObjectMap snapshot = map;
  std::vector<std::pair<ObjectId, std::uint64_t>> before;
  for (const auto& [id, o] : snapshot.objects()) before.emplace_back(id, o.cloud.size());
  const std::vector<ObjectId> everything_before = *findObjects(snapshot, LabelPolicy::defaults(), {});

  std::mt19937_64 rng(10);
  const ObjectId first = map.objects().begin()->first;
  MapObject moved = randomObject(rng);
  moved.id = first;
  moved.shapes = computeShapes({{100.0f, 100.0f, 0.0f}, {101.0f, 100.0f, 0.0f}, {100.0f, 101.0f, 0.0f}});
  ASSERT_TRUE(map.replace(std::move(moved)));
  const ObjectId second = std::next(map.objects().begin())->first;
  ASSERT_TRUE(map.erase(second));
  const ObjectId added = map.insert(randomObject(rng));

  EXPECT_EQ(*findObjects(snapshot, LabelPolicy::defaults(), {}), everything_before);
  std::size_t i = 0;
  for (const auto& [id, o] : snapshot.objects()) {
    ASSERT_LT(i, before.size());
    EXPECT_EQ(id, before[i].first);
    EXPECT_EQ(o.cloud.size(), before[i].second);
    ++i;
  }
  // Untouched objects are shared, not copied: a copy costs pointers, not clouds.
  const ObjectId untouched = std::next(map.objects().begin(), 2)->first;
  EXPECT_EQ(snapshot.find(untouched), map.find(untouched));
  EXPECT_NE(snapshot.find(first), map.find(first));
  EXPECT_EQ(snapshot.find(added), nullptr);
  EXPECT_NE(snapshot.find(second), nullptr);
  // The snapshot's index still has the object where it was.
  ObjectFilter far;
  far.region = Box2{{99.0, 99.0}, {102.0, 102.0}};
  EXPECT_TRUE(findObjects(snapshot, LabelPolicy::defaults(), far)->empty());
  EXPECT_EQ(*findObjects(map, LabelPolicy::defaults(), far), std::vector<ObjectId>{first});
}

// A Mug over the unit right triangle at the origin.
MapObject triangularMug() {
  MapObject o;
  o.label = "Mug";
  o.shapes = computeShapes({{0.0f, 0.0f, 0.0f}, {1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}});
  return o;
}

TEST(ObjectMapCopy, ReplacingWithTheSameShapesKeepsTheIndexRight) {
  ObjectMap map;
  const ObjectId id = map.insert(triangularMug());
  MapObject bumped = *map.find(id);
  bumped.likelihood = 0.7;
  ASSERT_TRUE(map.replace(bumped));
  EXPECT_EQ(map.find(id)->likelihood, 0.7);
  EXPECT_EQ(map.envelopeIntersects({{0.2, 0.2}, {0.3, 0.3}}), std::vector<ObjectId>{id});
  MapObject emptied = *map.find(id);
  emptied.shapes = {};
  ASSERT_TRUE(map.replace(emptied));
  EXPECT_TRUE(map.envelopeIntersects({{0.2, 0.2}, {0.3, 0.3}}).empty());
  EXPECT_EQ(map.unindexed(), std::vector<ObjectId>{id});
  ASSERT_TRUE(map.replace(bumped));
  EXPECT_TRUE(map.unindexed().empty());
  EXPECT_EQ(map.envelopeIntersects({{0.2, 0.2}, {0.3, 0.3}}), std::vector<ObjectId>{id});
  ASSERT_TRUE(map.erase(id));
  EXPECT_TRUE(map.envelopeIntersects({{-10.0, -10.0}, {10.0, 10.0}}).empty());
}

TEST(ObjectMapCopy, RelabellingWithTheSameShapesUpdatesTheIndex) {
  // The index holds each label's fingerprint, which nearest queries for a
  // class read instead of the object: a new label must reach the index
  // even when the shapes (the box) stay.
  ObjectMap map;
  const ObjectId id = map.insert(triangularMug());
  const LabelPolicy policy = LabelPolicy::defaults();
  auto nearestOf = [&](const std::string& term) {
    ObjectFilter f;
    f.labels = {term};
    const StatusOr<std::vector<Neighbour>> found = nearestObjects(map, policy, {5.0, 5.0}, 1, f);
    EXPECT_TRUE(found.ok()) << found.status();
    return found.ok() && found->size() == 1 ? found->front().id : ObjectId{};
  };
  // The map's array holds the fingerprint too, for scans of a class.
  auto allOf = [&](const std::string& term) {
    ObjectFilter f;
    f.labels = {term};
    const StatusOr<std::vector<ObjectId>> found = findObjects(map, policy, f);
    EXPECT_TRUE(found.ok()) << found.status();
    return found.ok() ? *found : std::vector<ObjectId>{};
  };
  EXPECT_EQ(nearestOf("cup"), id);
  EXPECT_EQ(allOf("cup"), std::vector<ObjectId>{id});
  MapObject relabelled = *map.find(id);
  relabelled.label = "Chair";
  ASSERT_TRUE(map.replace(relabelled));
  EXPECT_EQ(nearestOf("chair"), id);
  EXPECT_EQ(nearestOf("cup"), ObjectId{});
  EXPECT_EQ(allOf("chair"), std::vector<ObjectId>{id});
  EXPECT_TRUE(allOf("cup").empty());
}

}  // namespace
}  // namespace semmap
