// Per-voxel evidence (evidence.h) and the refinement's part split
// (refinement.h) on hand-made clouds with known answers.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <map>
#include <random>
#include <tuple>

#include "semmap/core/evidence.h"
#include "semmap/core/refinement.h"

namespace semmap {
namespace {

constexpr double kLeaf = 0.02;

// A square patch of points on a 2 cm grid, voxel centres, at height z.
Cloud patch(double x0, double y0, double side, double z) {
  Cloud out;
  for (double x = x0 + 0.01; x < x0 + side; x += kLeaf) {
    for (double y = y0 + 0.01; y < y0 + side; y += kLeaf) out.emplace_back(x, y, z);
  }
  return out;
}

TEST(Evidence, FusingAddsCountsPerVoxelAndAveragesByObservations) {
  EvidenceCloud a{{Eigen::Vector3f(0.005f, 0.005f, 0.005f)}, {3}, {1}};
  EvidenceCloud b{{Eigen::Vector3f(0.015f, 0.005f, 0.005f), Eigen::Vector3f(0.5f, 0.5f, 0.5f)}, {1, 1}, {0, 2}};
  const EvidenceCloud f = fuseEvidence(a, b, kLeaf);
  ASSERT_EQ(f.size(), 2u);  // the first two points share a voxel
  EXPECT_EQ(f.observations[0], 4u);
  EXPECT_EQ(f.contradictions[0], 1u);
  EXPECT_NEAR(f.points[0].x(), (3 * 0.005 + 0.015) / 4, 1e-6);  // weighted by observations
  EXPECT_EQ(f.observations[1], 1u);
  EXPECT_EQ(f.contradictions[1], 2u);
  // Same input, same output order.
  const EvidenceCloud again = fuseEvidence(a, b, kLeaf);
  EXPECT_EQ(again.points, f.points);
}

// Fusing merges the two clouds voxel by voxel: each voxel's centroid is its
// points' average weighted by observations, its counts their sums, the
// voxels in key order (x, then y, then z), as one table filled with a and
// then b gives them (the reference below), whether or not either cloud
// comes in voxel order or holds several points of one voxel.
TEST(Evidence, FusingSumsEachVoxelsPointsInOrderAFirst) {
  std::mt19937 rng(21);
  std::uniform_real_distribution<float> coordinate(-0.1f, 0.1f);
  std::uniform_int_distribution<std::uint32_t> count(1, 5);
  auto randomCloud = [&](std::size_t n) {
    EvidenceCloud c;
    for (std::size_t i = 0; i < n; ++i) {
      c.points.emplace_back(coordinate(rng), coordinate(rng), coordinate(rng));
      c.observations.push_back(count(rng));
      c.contradictions.push_back(count(rng) - 1);
    }
    return c;
  };
  for (int trial = 0; trial < 20; ++trial) {
    EvidenceCloud a = randomCloud(400), b = randomCloud(300);  // many voxels hold several points
    if (trial % 2 == 1) a = fuseEvidence(a, EvidenceCloud{}, kLeaf);  // in voxel order, one point each
    struct Sum {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      std::uint64_t observations = 0, contradictions = 0;
    };
    std::map<std::tuple<std::int64_t, std::int64_t, std::int64_t>, Sum> reference;  // x, then y, then z
    for (const EvidenceCloud* c : {&a, &b}) {
      for (std::size_t i = 0; i < c->points.size(); ++i) {
        const Eigen::Vector3f& p = c->points[i];
        auto voxel = [](float v) { return static_cast<std::int64_t>(std::floor(v * (1.0 / kLeaf))); };
        Sum& s = reference[{voxel(p.x()), voxel(p.y()), voxel(p.z())}];
        s.sum += p.cast<double>() * c->observations[i];
        s.observations += c->observations[i];
        s.contradictions += c->contradictions[i];
      }
    }
    const EvidenceCloud fused = fuseEvidence(a, b, kLeaf);
    ASSERT_EQ(fused.size(), reference.size()) << "trial " << trial;
    std::size_t k = 0;
    for (const auto& [voxel, s] : reference) {
      EXPECT_EQ(fused.points[k], Eigen::Vector3f((s.sum / static_cast<double>(s.observations)).cast<float>()))
          << "trial " << trial << " voxel " << k;
      EXPECT_EQ(fused.observations[k], s.observations);
      EXPECT_EQ(fused.contradictions[k], s.contradictions);
      ++k;
    }
  }
}

// Fused voxels come out in the order of their keys, x first, then y, then
// z, whatever order the points came in; coordinates too large for a voxel
// key share the outermost voxel instead of overflowing.
TEST(Evidence, FusedVoxelsAreInKeyOrderAndAbsurdCoordinatesStayDefined) {
  const Cloud scattered = {{0.5f, 0.0f, 0.0f}, {0.0f, 0.5f, 0.0f}, {0.0f, 0.0f, 0.5f}, {0.0f, 0.0f, -0.5f},
                           {-0.5f, 0.5f, 0.5f}, {0.0f, -0.5f, 0.5f}};
  const EvidenceCloud f = fuseEvidence(singleObservation(scattered), EvidenceCloud{}, kLeaf);
  const Cloud expected = {{-0.5f, 0.5f, 0.5f}, {0.0f, -0.5f, 0.5f}, {0.0f, 0.0f, -0.5f},
                          {0.0f, 0.0f, 0.5f},  {0.0f, 0.5f, 0.0f},  {0.5f, 0.0f, 0.0f}};
  EXPECT_EQ(f.points, expected);

  const Cloud absurd = {{1e30f, 0.0f, 0.0f}, {3e30f, 0.0f, 0.0f}, {-1e30f, 0.0f, 0.0f}};
  const EvidenceCloud g = fuseEvidence(singleObservation(absurd), EvidenceCloud{}, kLeaf);
  ASSERT_EQ(g.size(), 2u);  // the two beyond +2^31 voxels share one
  EXPECT_EQ(g.observations[1], 2u);
  EXPECT_FLOAT_EQ(g.points[1].x(), 2e30f);

  // Opposite corners on two axes: a box of 2^32 x 2^32 voxels (its size
  // overflows 64 bits), still in key order.
  const Cloud corners = {{1e30f, 1e30f, 0.0f}, {-1e30f, 1e30f, 0.0f}, {1e30f, -1e30f, 0.0f}, {-1e30f, -1e30f, 0.0f}};
  const EvidenceCloud h = fuseEvidence(singleObservation(corners), EvidenceCloud{}, kLeaf);
  const Cloud in_order = {{-1e30f, -1e30f, 0.0f}, {-1e30f, 1e30f, 0.0f}, {1e30f, -1e30f, 0.0f}, {1e30f, 1e30f, 0.0f}};
  EXPECT_EQ(h.points, in_order);

  // A NaN coordinate (a damaged stored cloud) keys a voxel too, without
  // undefined behaviour (the sanitized suite checks).
  const Cloud nan_point = {{std::nanf(""), 0.0f, 0.0f}};
  EXPECT_EQ(fuseEvidence(singleObservation(nan_point), EvidenceCloud{}, kLeaf).size(), 1u);
}

TEST(Evidence, ShapeIgnoresRarelySeenAndMostlyContradictedVoxels) {
  EvidenceCloud c = singleObservation(patch(0, 0, 0.2, 0.5));  // 100 voxels
  for (auto& n : c.observations) n = 100;
  c.points.emplace_back(1.0f, 1.0f, 0.5f);  // a stray voxel seen once: below 5 % of 100
  c.observations.push_back(1);
  c.contradictions.push_back(0);
  c.points.emplace_back(-1.0f, -1.0f, 0.5f);  // seen 60 times, contradicted 80 times
  c.observations.push_back(60);
  c.contradictions.push_back(80);
  const EvidenceConfig config;
  const Cloud shape = shapePoints(c, config);
  EXPECT_EQ(shape.size(), 100u);
  for (const auto& p : shape) EXPECT_LT(p.norm(), 1.0f);

  EvidenceConfig everything;
  everything.min_observation_fraction = 0.0;
  everything.min_support_ratio = 0.0;
  EXPECT_EQ(shapePoints(c, everything).size(), 102u);
}

TEST(Evidence, FallsBackToAllPointsWhenTooFewPass) {
  EvidenceCloud c{{Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(1, 0, 0), Eigen::Vector3f(0, 1, 0)}, {1, 1, 1}, {5, 5, 5}};
  EXPECT_EQ(shapePoints(c, EvidenceConfig{}).size(), 3u);
}

TEST(Evidence, ContradictionsOnlyWhereTheFrameSeesTheSurfaceInsideTheBox) {
  // Camera at the origin looking along +z; a wall of voxels 2 m away; the
  // depth image says 2 m everywhere, except a hole (no measurement).
  Frame frame;
  frame.intrinsics = {100, 100, 100.0, 100.0, 49.5, 49.5};
  std::vector<float> depth(100 * 100, 2.0f);
  for (int v = 0; v < 100; ++v) depth[static_cast<std::size_t>(v) * 100 + 90] = 0.0f;  // column u = 90
  frame.geometry = DepthImage{depth};
  Detection d;
  d.label = "Box";
  d.score = 1.0f;
  d.box = {40, 40, 95, 60};
  frame.detections = {d};
  auto pixel = [](double u, double v, double z) {  // the map point seen at pixel (u, v), depth z
    return Eigen::Vector3f(static_cast<float>((u - 49.5) * z / 100.0), static_cast<float>((v - 49.5) * z / 100.0),
                           static_cast<float>(z));
  };
  EvidenceCloud object = singleObservation({pixel(45, 50, 2.0),    // in the box, surface there, observed
                                            pixel(70, 50, 2.0),    // in the box, surface there, not observed
                                            pixel(10, 50, 2.0),    // outside the box
                                            pixel(75, 50, 1.5),    // in the box, but the surface is 0.5 m behind it
                                            pixel(90, 50, 2.0)});  // in the box, no measurement
  const Cloud observation = {pixel(45, 50, 2.0)};
  recordContradictions(object, observation, kLeaf, frame, d, DepthView(frame), EvidenceConfig{});
  EXPECT_EQ(object.contradictions, (std::vector<std::uint32_t>{0, 1, 0, 0, 0}));
}

TEST(EvidenceCloud, SubsetKeepsCountsAndMostObservationsFindsTheBest) {
  const EvidenceCloud c{
      {Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(1, 0, 0), Eigen::Vector3f(2, 0, 0)}, {4, 9, 2}, {0, 1, 3}};
  const EvidenceCloud s = c.subset({0, 2});
  EXPECT_EQ(s.observations, (std::vector<std::uint32_t>{4, 2}));
  EXPECT_EQ(s.contradictions, (std::vector<std::uint32_t>{0, 3}));
  EXPECT_EQ(c.mostObservations(), 9u);
  EXPECT_EQ(EvidenceCloud{}.mostObservations(), 1u);
}

TEST(Refinement, SideBySideObjectsAreTwoPartsStackedPiecesAreOne) {
  ClusterConfig clustering;
  // Two patches 10 cm apart in x: two parts, the bigger first.
  Cloud two = patch(0, 0, 0.3, 0.5);
  const Cloud right = patch(0.4, 0, 0.2, 0.5);
  two.insert(two.end(), right.begin(), right.end());
  const auto parts = separateParts(two, clustering);
  ASSERT_EQ(parts.size(), 2u);
  EXPECT_EQ(parts[0].size(), 225u);
  EXPECT_EQ(parts[1].size(), 100u);

  // A seat and, 30 cm above it, the top of a backrest over the seat's back
  // edge: two clusters, overlapping footprints, one part.
  Cloud chair = patch(0, 0, 0.4, 0.45);
  const Cloud backrest_top = patch(0.3, 0, 0.2, 0.75);
  chair.insert(chair.end(), backrest_top.begin(), backrest_top.end());
  const auto one = separateParts(chair, clustering);
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0].size(), chair.size());

  // Clusters below the minimum size take no part.
  EXPECT_TRUE(separateParts(patch(0, 0, 0.06, 0.5), clustering).empty());
}

}  // namespace
}  // namespace semmap
