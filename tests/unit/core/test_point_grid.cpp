// The hash-grid replacements of PCL components (core/src/point_grid.h) give
// what the PCL components give: voxel centroids as pcl::VoxelGrid, clusters
// as pcl::EuclideanClusterExtraction, mean k-nearest-neighbour distances as
// pcl::StatisticalOutlierRemoval uses them; the plane models' inlier count
// (core/src/plane_model.h) is PCL's and its sample is uniform. Random clouds of several
// densities (uniform noise, clumps, a noisy plane), fixed seeds.
#include <gtest/gtest.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/ransac.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/extract_clusters.h>

#include <algorithm>
#include <limits>
#include <map>
#include <numeric>
#include <random>
#include <tuple>

#include "plane_model.h"
#include "point_grid.h"
#include "semmap/core/cloud_filters.h"
#include "semmap/core/preprocess.h"
#include "semmap/core/segmentation.h"

namespace semmap {
namespace {

using PclCloud = pcl::PointCloud<pcl::PointXYZ>;

// Clumps of points around random centres, uniform background noise and a
// noisy horizontal plane: the kinds of structure a depth frame has.
Cloud randomScene(unsigned seed, int clumps, int points_per_clump, double clump_sigma_m, int noise_points) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> box(-1.0f, 1.0f);
  std::normal_distribution<float> spread(0.0f, static_cast<float>(clump_sigma_m));
  Cloud out;
  for (int c = 0; c < clumps; ++c) {
    const Eigen::Vector3f centre(box(rng), box(rng), box(rng));
    for (int i = 0; i < points_per_clump; ++i) out.push_back(centre + Eigen::Vector3f(spread(rng), spread(rng), spread(rng)));
  }
  for (int i = 0; i < noise_points; ++i) out.emplace_back(box(rng), box(rng), box(rng));
  std::normal_distribution<float> plane_noise(0.0f, 0.005f);
  for (int i = 0; i < 3000; ++i) out.emplace_back(box(rng), box(rng), -0.5f + plane_noise(rng));
  return out;
}

PclCloud::Ptr toPcl(const Cloud& in) {
  auto out = std::make_shared<PclCloud>();
  for (const auto& p : in) out->push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
  return out;
}

std::vector<std::vector<int>> pclClusters(const Cloud& points, double tolerance, int min_points, int max_points) {
  const auto cloud = toPcl(points);
  auto tree = std::make_shared<pcl::search::KdTree<pcl::PointXYZ>>();
  tree->setInputCloud(cloud);
  pcl::EuclideanClusterExtraction<pcl::PointXYZ> ec;
  ec.setClusterTolerance(tolerance);
  ec.setMinClusterSize(min_points);
  ec.setMaxClusterSize(max_points);
  ec.setSearchMethod(tree);
  ec.setInputCloud(cloud);
  std::vector<pcl::PointIndices> found;
  ec.extract(found);
  std::vector<std::vector<int>> out;
  for (auto& c : found) {
    std::sort(c.indices.begin(), c.indices.end());
    out.emplace_back(c.indices.begin(), c.indices.end());
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
    if (a.size() != b.size()) return a.size() > b.size();
    return a.front() < b.front();
  });
  return out;
}

TEST(PointGrid, ClustersEqualPclEuclideanClusterExtraction) {
  int compared = 0;
  for (unsigned seed = 1; seed <= 6; ++seed) {
    const Cloud points = randomScene(seed, 12, 300, 0.03 * seed, 2000);
    for (double tolerance : {0.02, 0.03, 0.05}) {
      ClusterConfig config;
      config.tolerance_m = tolerance;
      config.min_points = 5;
      config.max_points = 5000;
      const Clusters ours = findClusters(points, config);
      const auto theirs = pclClusters(points, tolerance, config.min_points, config.max_points);
      ASSERT_EQ(ours.size(), theirs.size()) << "seed " << seed << ", tolerance " << tolerance;
      EXPECT_EQ(ours, theirs) << "seed " << seed << ", tolerance " << tolerance;
      compared += static_cast<int>(ours.size());
    }
  }
  EXPECT_GT(compared, 100) << "the scenes must have many clusters to compare";
}

TEST(PointGrid, ClustersOfASubsetUseOnlyTheSubset) {
  // Three points in a row, 2 cm apart: without the middle one the ends are
  // 4 cm apart, farther than the 3 cm tolerance.
  const Cloud points = {{0.0f, 0.0f, 0.0f}, {0.02f, 0.0f, 0.0f}, {0.04f, 0.0f, 0.0f}};
  const std::vector<int> all = {0, 1, 2}, ends = {0, 2};
  EXPECT_EQ(grid::euclideanClusters(points, all, 0.03, 1, 10), (std::vector<std::vector<int>>{{0, 1, 2}}));
  EXPECT_EQ(grid::euclideanClusters(points, ends, 0.03, 1, 10), (std::vector<std::vector<int>>{{0}, {2}}));
}

TEST(PointGrid, ClustersAboveTheMaximumAreDropped) {
  const Cloud points = randomScene(3, 2, 400, 0.01, 0);
  const Clusters theirs = pclClusters(points, 0.03, 1, 350);
  ClusterConfig config;
  config.min_points = 1;
  config.max_points = 350;
  EXPECT_EQ(findClusters(points, config), theirs);
}

TEST(PointGrid, VoxelCentroidsEqualPclVoxelGrid) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    const Cloud points = randomScene(seed, 10, 2000, 0.05, 5000);
    for (double leaf : {0.02, 0.05}) {
      PclCloud theirs;
      pcl::VoxelGrid<pcl::PointXYZ> grid;
      grid.setLeafSize(static_cast<float>(leaf), static_cast<float>(leaf), static_cast<float>(leaf));
      grid.setInputCloud(toPcl(points));
      grid.filter(theirs);
      const Cloud ours = voxelDownsample(points, leaf);
      ASSERT_EQ(ours.size(), theirs.size()) << "seed " << seed << ", leaf " << leaf;
      for (std::size_t i = 0; i < ours.size(); ++i) {
        // Same voxel order; centroids equal up to float summation (PCL sums
        // in float, we in double).
        ASSERT_LT((ours[i] - theirs[i].getVector3fMap()).norm(), 1e-5f) << "voxel " << i << ", seed " << seed;
      }
    }
  }
}

// Chunk by chunk, as back-projection feeds it, the voxel grid gives exactly
// what it gives over the whole cloud at once.
TEST(PointGrid, VoxelAccumulatorOverChunksEqualsVoxelCentroids) {
  const Cloud points = randomScene(5, 10, 2000, 0.05, 5000);
  const Cloud whole = grid::voxelCentroids(points, 0.02);
  for (const std::size_t chunk : {std::size_t{1}, std::size_t{7}, std::size_t{513}, points.size()}) {
    grid::VoxelAccumulator voxels(0.02, 100);  // a table far too small at first: it grows
    voxels.add({});
    for (std::size_t first = 0; first < points.size(); first += chunk) {
      voxels.add(std::span<const Eigen::Vector3f>(points).subspan(first, std::min(chunk, points.size() - first)));
    }
    EXPECT_EQ(voxels.pointsAdded(), points.size());
    EXPECT_EQ(voxels.centroids(), whole) << "chunks of " << chunk;
  }
  EXPECT_TRUE(grid::VoxelAccumulator(0.02, 0).centroids().empty());
}

// Points in scan order, as a depth image's rows give them (runs of
// consecutive points in one voxel, which the voxel grid looks up once per
// run), added as coordinate arrays in chunks of any size: every voxel's
// centroid is the mean of its points summed in their order, voxels in
// cellLess order.
TEST(PointGrid, VoxelAccumulatorOverScanOrderedCoordinatesEqualsPointByPointSums) {
  // A curved surface scanned row by row at 4 mm a sample: each 2 cm voxel
  // is met in runs of about five points on about five rows; then some
  // scattered points.
  std::mt19937 rng(6);
  std::normal_distribution<float> noise(0.0f, 0.002f);
  Cloud points;
  for (int row = 0; row < 150; ++row) {
    for (int column = 0; column < 400; ++column) {
      const float x = -0.8f + 0.004f * static_cast<float>(column), y = 0.5f + 0.004f * static_cast<float>(row);
      points.emplace_back(x, y, 0.7f + 0.2f * std::sin(3.0f * x) * std::cos(2.0f * y) + noise(rng));
    }
  }
  const Cloud scattered = randomScene(6, 4, 500, 0.05, 2000);
  points.insert(points.end(), scattered.begin(), scattered.end());
  constexpr double kLeaf = 0.02;
  const auto inverse = static_cast<float>(1.0 / kLeaf);
  std::map<std::tuple<std::int32_t, std::int32_t, std::int32_t>, std::pair<Eigen::Vector3d, int>> voxels_by_zyx;
  for (const Eigen::Vector3f& p : points) {
    const grid::Cell c = grid::cellOf(p, inverse);
    auto& [sum, count] = voxels_by_zyx.try_emplace({c.z, c.y, c.x}, Eigen::Vector3d::Zero(), 0).first->second;
    sum = Eigen::Vector3d(sum.x() + static_cast<double>(p.x()), sum.y() + static_cast<double>(p.y()),
                          sum.z() + static_cast<double>(p.z()));
    ++count;
  }
  Cloud expected;
  for (const auto& [cell, voxel] : voxels_by_zyx) expected.push_back((voxel.first / voxel.second).cast<float>());
  ASSERT_LT(expected.size(), points.size() / 5) << "the scan has runs";

  std::vector<float> x, y, z;
  for (const Eigen::Vector3f& p : points) {
    x.push_back(p.x());
    y.push_back(p.y());
    z.push_back(p.z());
  }
  for (const std::size_t chunk : {std::size_t{1}, std::size_t{400}, std::size_t{6400}, points.size()}) {
    grid::VoxelAccumulator voxels(kLeaf, 16);  // a table far too small at first: it grows
    for (std::size_t first = 0; first < points.size(); first += chunk) {
      const std::size_t n = std::min(chunk, points.size() - first);
      voxels.add(x.data() + first, y.data() + first, z.data() + first, n);
    }
    EXPECT_EQ(voxels.pointsAdded(), points.size());
    EXPECT_EQ(voxels.centroids(), expected) << "chunks of " << chunk;
  }
  EXPECT_EQ(grid::voxelCentroids(points, kLeaf), expected);
}

TEST(PointGrid, MeanNeighbourDistancesEqualPclStatisticalOutlierRemoval) {
  constexpr int kK = 50;
  for (unsigned seed = 1; seed <= 2; ++seed) {
    // Voxelize first, as preprocessing does: PCL's kNN over duplicate-free points.
    const Cloud points = voxelDownsample(randomScene(seed, 8, 1500, 0.04, 1500), 0.02);
    // Every other point is a query; neighbours come from the whole cloud.
    std::vector<int> queries;
    for (int i = 0; i < static_cast<int>(points.size()); i += 2) queries.push_back(i);
    for (double kth : {0.04, 0.08, 0.2}) {  // the distance hint changes the speed only
      const std::vector<float> ours = grid::meanNeighbourDistances(points, queries, kK, kth);
      // PCL's filter exposes only its decision: compare the kept sets for
      // the same threshold rule (mean + 1 stddev over the queries).
      double sum = 0.0, sq = 0.0;
      for (float d : ours) {
        sum += d;
        sq += static_cast<double>(d) * d;
      }
      const double n = static_cast<double>(ours.size());
      const double threshold = sum / n + std::sqrt((sq - sum * sum / n) / (n - 1.0));
      std::vector<int> kept_ours;
      for (std::size_t q = 0; q < queries.size(); ++q) {
        if (ours[q] <= threshold) kept_ours.push_back(queries[q]);
      }
      pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
      sor.setInputCloud(toPcl(points));
      sor.setIndices(std::make_shared<pcl::Indices>(queries));
      sor.setMeanK(kK);
      sor.setStddevMulThresh(1.0);
      pcl::Indices kept_pcl;
      sor.filter(kept_pcl);
      std::sort(kept_pcl.begin(), kept_pcl.end());
      EXPECT_GT(queries.size() - kept_ours.size(), 10u) << "the scene must have outliers";
      EXPECT_EQ(kept_ours, std::vector<int>(kept_pcl.begin(), kept_pcl.end())) << "seed " << seed << ", kth " << kth;
    }
  }
}

pcl::Indices pclStatisticalInliers(const Cloud& points, const std::vector<int>& ids, int k, double stddev_mul) {
  pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
  sor.setInputCloud(toPcl(points));
  sor.setIndices(std::make_shared<pcl::Indices>(ids));
  sor.setMeanK(k);
  sor.setStddevMulThresh(stddev_mul);
  pcl::Indices kept;
  sor.filter(kept);
  std::sort(kept.begin(), kept.end());
  return kept;
}

// The preprocessing stage's filter with every point its own statistic is
// PCL's filter.
TEST(StatisticalInliers, WithoutAStatisticCellKeepWhatPclKeeps) {
  OutlierRemovalConfig config;
  config.statistic_cell_m = 0.0;
  for (unsigned seed = 1; seed <= 2; ++seed) {
    const Cloud points = voxelDownsample(randomScene(seed, 8, 1500, 0.04, 1500), 0.02);
    std::vector<int> ids;
    for (int i = 0; i < static_cast<int>(points.size()); i += 3) ids.push_back(i);
    for (const double stddev_mul : {1.0, 2.0}) {
      config.stddev_mul = stddev_mul;
      const std::vector<int> ours = statisticalInliers(points, ids, config, 0.02);
      const pcl::Indices theirs = pclStatisticalInliers(points, ids, config.mean_k, stddev_mul);
      EXPECT_LT(ours.size(), ids.size()) << "the scene must have outliers";
      EXPECT_EQ(ours, std::vector<int>(theirs.begin(), theirs.end())) << "seed " << seed << ", stddev_mul " << stddev_mul;
    }
  }
}

// With the default statistic cell, the points of a cell are kept or removed
// together, the decisions are mostly PCL's, and a stray point alone in its
// cell is still judged by its own neighbours.
TEST(StatisticalInliers, PointsOfOneStatisticCellShareTheirDecision) {
  const OutlierRemovalConfig config;
  ASSERT_GT(config.statistic_cell_m, 0.0);
  Cloud points = voxelDownsample(randomScene(3, 8, 1500, 0.04, 1500), 0.02);
  const auto stray = static_cast<int>(points.size());
  points.emplace_back(5.0f, 5.0f, 5.0f);  // far from everything, alone in its cell
  std::vector<int> ids(points.size());
  std::iota(ids.begin(), ids.end(), 0);
  const std::vector<int> kept = statisticalInliers(points, ids, config, 0.02);
  EXPECT_FALSE(std::binary_search(kept.begin(), kept.end(), stray));

  std::map<std::tuple<int, int, int>, std::pair<int, int>> kept_and_all_by_cell;
  const auto inverse = static_cast<float>(1.0 / config.statistic_cell_m);
  for (int i : ids) {
    const grid::Cell c = grid::cellOf(points[static_cast<std::size_t>(i)], inverse);
    auto& [kept_in_cell, in_cell] = kept_and_all_by_cell[{c.x, c.y, c.z}];
    kept_in_cell += std::binary_search(kept.begin(), kept.end(), i) ? 1 : 0;
    ++in_cell;
  }
  std::size_t shared_cells = 0;
  for (const auto& [cell, counts] : kept_and_all_by_cell) {
    EXPECT_TRUE(counts.first == 0 || counts.first == counts.second) << "a cell's points split";
    shared_cells += counts.second > 1 ? 1 : 0;
  }
  EXPECT_GT(shared_cells, 100u) << "the scene must have cells of several points";

  const pcl::Indices exact = pclStatisticalInliers(points, ids, config.mean_k, config.stddev_mul);
  std::vector<int> disagree;
  std::set_symmetric_difference(kept.begin(), kept.end(), exact.begin(), exact.end(), std::back_inserter(disagree));
  EXPECT_GT(ids.size() - exact.size(), 100u) << "the scene must have outliers";
  EXPECT_LT(disagree.size(), ids.size() / 10) << "most decisions are PCL's";
}

TEST(StatisticalInliers, FewPointsAreAllKept) {
  const Cloud points = {{0, 0, 0}, {1, 0, 0}, {0, 5, 0}};
  EXPECT_EQ(statisticalInliers(points, {}, OutlierRemovalConfig{}, 0.02), std::vector<int>{});
  EXPECT_EQ(statisticalInliers(points, {2}, OutlierRemovalConfig{}, 0.02), std::vector<int>{2});
  EXPECT_EQ(statisticalInliers(points, {0, 1, 2}, OutlierRemovalConfig{}, 0.02).size(), 3u)
      << "fewer points than mean_k: no statistic, nothing removed";
}

// The spacing only sizes the search grid: any, even one that cannot, gives
// the same decisions.
TEST(StatisticalInliers, ThePointSpacingChangesNoDecision) {
  const Cloud points = voxelDownsample(randomScene(4, 8, 1500, 0.04, 1500), 0.02);
  std::vector<int> ids(points.size());
  std::iota(ids.begin(), ids.end(), 0);
  const std::vector<int> kept = statisticalInliers(points, ids, OutlierRemovalConfig{}, 0.02);
  EXPECT_LT(kept.size(), ids.size());
  for (const double spacing : {0.005, 0.1, 0.0, -1.0, std::numeric_limits<double>::infinity()}) {
    EXPECT_EQ(statisticalInliers(points, ids, OutlierRemovalConfig{}, spacing), kept) << "spacing " << spacing;
  }
}

// The mean distance to the k nearest by brute force: every distance, ranked.
std::vector<float> bruteMeanNeighbourDistances(const Cloud& points, const std::vector<int>& queries, int k) {
  std::vector<float> out;
  for (int q : queries) {
    std::vector<float> d2;
    for (const auto& p : points) d2.push_back((p - points[static_cast<std::size_t>(q)]).squaredNorm());
    std::nth_element(d2.begin(), d2.begin() + k, d2.end());
    std::sort(d2.begin(), d2.begin() + k + 1);
    double sum = 0.0;
    for (int i = 1; i <= k; ++i) sum += std::sqrt(static_cast<double>(d2[static_cast<std::size_t>(i)]));
    out.push_back(static_cast<float>(sum / k));
  }
  return out;
}

// The search ranks candidates by a histogram scaled to the previous query's
// k-th distance: exact also where that guess is far off (a dense clump next
// to sparse noise), zero (more than k points in one place) or tied (many
// points at one distance).
TEST(PointGrid, MeanNeighbourDistancesAreExactForDuplicatesTiesAndJumpsInDensity) {
  constexpr int kK = 50;
  Cloud points = randomScene(11, 3, 400, 0.005, 300);
  for (int i = 0; i < 2 * kK; ++i) points.emplace_back(0.3f, 0.3f, 0.3f);  // one place, 100 times
  for (int i = 0; i < 4 * kK; ++i) {  // a ring: 200 points at one distance from its centre
    const float a = static_cast<float>(i) * 2.0f * static_cast<float>(M_PI) / (4 * kK);
    points.emplace_back(-0.3f + 0.1f * std::cos(a), -0.3f + 0.1f * std::sin(a), -0.3f);
  }
  points.emplace_back(-0.3f, -0.3f, -0.3f);
  std::vector<int> queries(points.size());
  std::iota(queries.begin(), queries.end(), 0);
  const std::vector<float> expected = bruteMeanNeighbourDistances(points, queries, kK);
  for (double kth : {0.001, 0.04, 0.5}) {
    const std::vector<float> ours = grid::meanNeighbourDistances(points, queries, kK, kth);
    ASSERT_EQ(ours.size(), expected.size());
    for (std::size_t q = 0; q < ours.size(); ++q) {
      // Equal up to the order of the double sum.
      ASSERT_NEAR(ours[q], expected[q], 1e-6f * std::max(expected[q], 1e-3f)) << "query " << q << ", kth " << kth;
    }
    EXPECT_EQ(ours[points.size() - 1], expected[points.size() - 1]);
  }
}

// A block too small for most queries (a distance hint below the real k-th
// distance): the search widens it, looking only at the cells of the next
// shell within the k-th distance found so far, and stays exact.
TEST(PointGrid, MeanNeighbourDistancesStayExactWhereTheBlockWidens) {
  constexpr int kK = 50;
  const Cloud points = voxelDownsample(randomScene(12, 6, 1500, 0.05, 1500), 0.02);
  std::vector<int> queries;
  for (int i = 0; i < static_cast<int>(points.size()); i += 3) queries.push_back(i);
  const std::vector<float> expected = bruteMeanNeighbourDistances(points, queries, kK);
  for (double kth : {0.03, 0.05, 0.08}) {  // 0.08: about the real one, so some queries widen
    const std::vector<float> ours = grid::meanNeighbourDistances(points, queries, kK, kth);
    ASSERT_EQ(ours.size(), expected.size());
    for (std::size_t q = 0; q < ours.size(); ++q) {
      ASSERT_NEAR(ours[q], expected[q], 1e-6f * expected[q]) << "query " << q << ", kth " << kth;
    }
  }
}

// A cell is near a set when some cell of the set is within one step on
// every axis: the same answer from the dilated bitmap (a compact set) and
// from the hash table (a set spread wide, cells at the ends of int32).
TEST(PointGrid, CellNeighbourhoodIsTheSetAndItsNeighbours) {
  std::mt19937 rng(21);
  std::uniform_int_distribution<int> near_box(-12, 12);
  std::vector<grid::Cell> compact;
  for (int i = 0; i < 300; ++i) compact.push_back({near_box(rng), near_box(rng) / 3, near_box(rng) + 1000});
  std::sort(compact.begin(), compact.end(), grid::cellLess);
  compact.erase(std::unique(compact.begin(), compact.end()), compact.end());
  std::vector<grid::Cell> spread = compact;
  spread.push_back({2000000, -5, 1000});
  constexpr std::int32_t kMax = std::numeric_limits<std::int32_t>::max(), kMin = std::numeric_limits<std::int32_t>::min();
  std::vector<grid::Cell> extreme = {{kMax, kMin, 0}, {kMin, kMax, kMax}, {0, 0, kMin}};
  auto brute = [](const std::vector<grid::Cell>& set, const grid::Cell& c) {
    return std::any_of(set.begin(), set.end(), [&](const grid::Cell& s) {
      return std::abs(std::int64_t{s.x} - c.x) <= 1 && std::abs(std::int64_t{s.y} - c.y) <= 1 &&
             std::abs(std::int64_t{s.z} - c.z) <= 1;
    });
  };
  std::vector<grid::Cell> probes;
  for (int i = 0; i < 20000; ++i) probes.push_back({near_box(rng) * 14 / 12, near_box(rng) / 2, near_box(rng) * 14 / 12 + 1000});
  for (const grid::Cell& c : extreme) {
    for (int d = -1; d <= 1; ++d) {
      probes.push_back({static_cast<std::int32_t>(std::clamp<std::int64_t>(std::int64_t{c.x} + d, kMin, kMax)), c.y, c.z});
    }
  }
  probes.push_back({2000001, -4, 1001});
  const grid::CellNeighbourhood of_compact(compact), of_spread(spread), of_extreme(extreme), of_none({});
  EXPECT_TRUE(of_compact.dense());
  EXPECT_FALSE(of_spread.dense());
  EXPECT_FALSE(of_extreme.dense());
  std::size_t near_count = 0;
  for (const grid::Cell& c : probes) {
    ASSERT_EQ(of_compact.contains(c), brute(compact, c)) << c.x << " " << c.y << " " << c.z;
    ASSERT_EQ(of_spread.contains(c), brute(spread, c)) << c.x << " " << c.y << " " << c.z;
    ASSERT_EQ(of_extreme.contains(c), brute(extreme, c)) << c.x << " " << c.y << " " << c.z;
    EXPECT_FALSE(of_none.contains(c));
    near_count += brute(compact, c) ? 1 : 0;
  }
  EXPECT_GT(near_count, probes.size() / 5) << "probes both near and not";
  EXPECT_LT(near_count, probes.size() * 4 / 5);
}

// The grid looks cells up in a dense array over the occupied box when the
// box is small for the number of points, else in its hash table. One point
// a kilometre away makes the box huge: both layouts must give the same
// clusters and neighbour distances for the other points.
TEST(PointGrid, DenseAndHashedCellLookupsAgree) {
  const Cloud near = voxelDownsample(randomScene(7, 8, 800, 0.03, 1000), 0.02);
  Cloud with_far = near;
  with_far.emplace_back(1000.0f, -1000.0f, 500.0f);
  std::vector<int> near_ids(near.size());
  std::iota(near_ids.begin(), near_ids.end(), 0);
  std::vector<int> all_ids(with_far.size());
  std::iota(all_ids.begin(), all_ids.end(), 0);
  ASSERT_TRUE(grid::CellIndex(near, near_ids, 0.03f).denseLookup());
  ASSERT_FALSE(grid::CellIndex(with_far, all_ids, 0.03f).denseLookup());
  for (double tolerance : {0.03, 0.05}) {
    const auto compact = grid::euclideanClusters(near, near_ids, tolerance, 1, 1 << 20);
    const auto spread = grid::euclideanClusters(with_far, near_ids, tolerance, 1, 1 << 20);
    EXPECT_GT(compact.size(), 5u);
    EXPECT_EQ(compact, spread) << "tolerance " << tolerance;
  }
  const std::vector<float> compact = grid::meanNeighbourDistances(near, near_ids, 50, 0.08);
  const std::vector<float> spread = grid::meanNeighbourDistances(with_far, near_ids, 50, 0.08);
  EXPECT_EQ(compact, spread);
}

// Voxels are put in order by a packed 64-bit key, or, for a box wider than
// the key holds (2^21 voxels an axis), by comparing cells: both give the
// same order. A point 50 km above the rest forces the second way; it sorts
// last (z is the slowest coordinate).
TEST(PointGrid, VoxelOrderIsTheSameForAHugeBox) {
  const Cloud near = randomScene(13, 5, 400, 0.05, 800);
  Cloud with_far = near;
  const Eigen::Vector3f far(0.3f, 0.3f, 50000.0f);
  with_far.push_back(far);
  Cloud expected = grid::voxelCentroids(near, 0.02);
  expected.push_back(far);
  EXPECT_EQ(grid::voxelCentroids(with_far, 0.02), expected);
}

// A noisy floor, a noisy wall and clutter (the random scene): every kind of
// plane hypothesis RANSAC meets.
Cloud planesScene() {
  Cloud out = randomScene(11, 6, 300, 0.04, 1500);
  std::mt19937 rng(12);
  std::uniform_real_distribution<float> box(-1.0f, 1.0f);
  std::normal_distribution<float> noise(0.0f, 0.008f);
  for (int i = 0; i < 2500; ++i) out.emplace_back(0.7f + noise(rng), box(rng), box(rng));
  return out;
}

// For planes through random point triples (what RANSAC draws), a threshold
// of 2 cm and thresholds equal to a point's own distance (the boundary),
// the contiguous count and inlier selection equal the PCL model's; then
// RANSAC with each model finds the same plane and inliers, also after the
// model is given other indices.
template <typename Fast, typename Stock>
void expectPclCount(double eps_angle_deg) {
  const PclCloud::Ptr cloud = toPcl(planesScene());
  auto scored = std::make_shared<pcl::Indices>();
  for (int i = 0; i < static_cast<int>(cloud->size()); i += 3) scored->push_back(i);  // a subset, as the sample
  auto fast = std::make_shared<Fast>(cloud, scored);
  auto stock = std::make_shared<Stock>(cloud, false);
  stock->setIndices(scored);
  for (auto* model : {static_cast<Stock*>(fast.get()), stock.get()}) {
    model->setAxis(Eigen::Vector3f::UnitZ());
    model->setEpsAngle(eps_angle_deg * M_PI / 180.0);
  }
  std::mt19937 rng(5);
  std::uniform_int_distribution<std::size_t> pick(0, scored->size() - 1);
  int valid = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    const pcl::Indices triple = {(*scored)[pick(rng)], (*scored)[pick(rng)], (*scored)[pick(rng)]};
    Eigen::VectorXf plane;
    if (!stock->computeModelCoefficients(triple, plane)) continue;
    const Eigen::Vector4f p((*cloud)[(*scored)[pick(rng)]].getVector4fMap());
    const Eigen::Vector4f homogeneous(p.x(), p.y(), p.z(), 1.0f);
    const double boundary = std::abs(Eigen::Vector4f(plane).dot(homogeneous));
    for (double threshold : {0.02, boundary, std::nextafter(boundary, 1.0)}) {
      const std::size_t expected = stock->countWithinDistance(plane, threshold);
      ASSERT_EQ(fast->countWithinDistance(plane, threshold), expected) << "trial " << trial;
      pcl::Indices fast_inliers, stock_inliers;
      fast->selectWithinDistance(plane, threshold, fast_inliers);
      stock->selectWithinDistance(plane, threshold, stock_inliers);
      ASSERT_EQ(fast_inliers, stock_inliers) << "trial " << trial;
      if (expected > 0) ++valid;
    }
  }
  EXPECT_GT(valid, 300);  // enough hypotheses passed the axis test to mean something

  pcl::RandomSampleConsensus<pcl::PointXYZ> with_fast(fast, 0.02), with_stock(stock, 0.02);
  ASSERT_TRUE(with_stock.computeModel());
  ASSERT_TRUE(with_fast.computeModel());
  Eigen::VectorXf fast_plane, stock_plane;
  with_fast.getModelCoefficients(fast_plane);
  with_stock.getModelCoefficients(stock_plane);
  EXPECT_EQ(fast_plane, stock_plane);
  pcl::Indices fast_inliers, stock_inliers;
  with_fast.getInliers(fast_inliers);
  with_stock.getInliers(stock_inliers);
  EXPECT_EQ(fast_inliers, stock_inliers);
  EXPECT_GT(stock_inliers.size(), 500u);

  // Other indices (the refinement takes all candidates): the copy follows.
  auto all = std::make_shared<pcl::Indices>(cloud->size());
  std::iota(all->begin(), all->end(), 0);
  fast->useIndices(all);
  stock->setIndices(all);
  pcl::Indices fast_all, stock_all;
  fast->selectWithinDistance(stock_plane, 0.02, fast_all);
  stock->selectWithinDistance(stock_plane, 0.02, stock_all);
  EXPECT_EQ(fast_all, stock_all);
  EXPECT_GT(stock_all.size(), stock_inliers.size());
  EXPECT_EQ(fast->countWithinDistance(stock_plane, 0.02), stock_all.size());
}

TEST(PlaneModel, HorizontalPlaneCountIsPcls) {
  expectPclCount<ContiguousPerpendicularPlane, pcl::SampleConsensusModelPerpendicularPlane<pcl::PointXYZ>>(10.0);
}

TEST(PlaneModel, VerticalPlaneCountIsPcls) {
  expectPclCount<ContiguousParallelPlane, pcl::SampleConsensusModelParallelPlane<pcl::PointXYZ>>(10.0);
}

// The horizontal model refuses planes tilted clearly beyond the tolerance
// from the angle's cosine: across the limit (normals swept through it, up
// and down) it accepts and refuses exactly the planes PCL's model does.
TEST(PlaneModel, TiltLimitIsPcls) {
  const PclCloud::Ptr cloud = toPcl(planesScene());
  auto all = std::make_shared<pcl::Indices>(cloud->size());
  std::iota(all->begin(), all->end(), 0);
  ContiguousPerpendicularPlane fast(cloud, all);
  pcl::SampleConsensusModelPerpendicularPlane<pcl::PointXYZ> stock(cloud, false);
  stock.setIndices(all);
  const double eps = 10.0 * M_PI / 180.0;
  for (auto* model : {static_cast<pcl::SampleConsensusModelPerpendicularPlane<pcl::PointXYZ>*>(&fast), &stock}) {
    model->setAxis(Eigen::Vector3f::UnitZ());
    model->setEpsAngle(eps);
  }
  int accepted = 0, refused = 0;
  for (int step = -2000; step <= 2000; ++step) {
    for (const double centre : {eps, M_PI - eps}) {
      const double tilt = centre + step * 5e-7;  // +-1 mrad around the limit
      const Eigen::VectorXf plane = Eigen::Vector4f(std::sin(tilt) * 0.6, std::sin(tilt) * 0.8, std::cos(tilt), 0.1);
      const std::size_t expected = stock.countWithinDistance(plane, 1e9);  // every point, or none if refused
      ASSERT_EQ(fast.countWithinDistance(plane, 1e9), expected) << "tilt " << tilt;
      (expected > 0 ? accepted : refused) += 1;
    }
  }
  EXPECT_GT(accepted, 1000);
  EXPECT_GT(refused, 1000);
}

// The sample check skips Eigen's stableNorm away from its limit: RANSAC's
// sample draws (each redrawn until the check passes) stay PCL's, also on a
// cloud of nearly collinear points whose triangles straddle the limit.
TEST(PlaneModel, SampleDrawsArePcls) {
  Cloud points = planesScene();
  std::mt19937 rng(31);
  std::uniform_real_distribution<float> along(-1.0f, 1.0f), off(-4e-5f, 4e-5f);
  for (int i = 0; i < 3000; ++i) {  // a line, 1e-5 m of noise: cross products near dummy_precision
    const float t = along(rng);
    points.emplace_back(0.3f + t, 0.2f + off(rng), 0.5f + off(rng));
  }
  const PclCloud::Ptr cloud = toPcl(points);
  auto all = std::make_shared<pcl::Indices>(cloud->size());
  std::iota(all->begin(), all->end(), 0);
  auto line = std::make_shared<pcl::Indices>(all->end() - 3000, all->end());
  for (const auto& indices : {all, line}) {
    ContiguousPerpendicularPlane fast(cloud, indices);
    pcl::SampleConsensusModelPerpendicularPlane<pcl::PointXYZ> stock(cloud, false);
    stock.setIndices(indices);
    int near_limit = 0;  // accepted samples whose triangle is within 10x of the limit
    for (int draw = 0; draw < 5000; ++draw) {
      pcl::Indices fast_sample, stock_sample;
      int fast_iterations = draw, stock_iterations = draw;
      fast.getSamples(fast_iterations, fast_sample);
      stock.getSamples(stock_iterations, stock_sample);
      ASSERT_EQ(fast_sample, stock_sample) << "draw " << draw;
      if (fast_sample.size() == 3) {
        const Eigen::Vector3f p0 = (*cloud)[fast_sample[0]].getVector3fMap(), p1 = (*cloud)[fast_sample[1]].getVector3fMap(),
                              p2 = (*cloud)[fast_sample[2]].getVector3fMap();
        if ((p1 - p0).cross(p2 - p0).norm() < 1e-4f) ++near_limit;
      }
    }
    if (indices == line) EXPECT_GT(near_limit, 100) << "the line's samples come close to the limit";
  }
}

TEST(PlaneModel, SampleIsOrderedDistinctAndUniform) {
  std::vector<int> values(1000);
  std::iota(values.begin(), values.end(), 0);
  for (int& v : values) v = 3 * v + 7;  // values, not positions, come back
  std::mt19937 rng(12345);
  std::vector<int> taken(values.size(), 0);
  constexpr int kDraws = 2000;
  for (int draw = 0; draw < kDraws; ++draw) {
    const std::vector<int> sample = sampleInOrder(values, 100, rng);
    ASSERT_EQ(sample.size(), 100u);
    ASSERT_TRUE(std::adjacent_find(sample.begin(), sample.end(), std::greater_equal<int>()) == sample.end())
        << "not strictly ascending";
    for (int v : sample) {
      ASSERT_EQ((v - 7) % 3, 0);
      ++taken[static_cast<std::size_t>((v - 7) / 3)];
    }
  }
  // Each value is in a sample with probability 0.1: 200 of 2000 draws
  // expected, standard deviation 13.4; the first and the last ones too
  // (Floyd's algorithm treats the last positions differently).
  for (std::size_t i = 0; i < taken.size(); ++i) EXPECT_NEAR(taken[i], 200, 70) << "value " << i;

  // Every 2 of 4 equally often: 6 subsets, 6000 draws.
  std::map<std::vector<int>, int> subsets;
  for (int draw = 0; draw < 6000; ++draw) ++subsets[sampleInOrder({1, 2, 3, 4}, 2, rng)];
  ASSERT_EQ(subsets.size(), 6u);
  for (const auto& [subset, n] : subsets) EXPECT_NEAR(n, 1000, 150);
  // count 0 and count n - 1 are the edges of the range.
  EXPECT_TRUE(sampleInOrder(values, 0, rng).empty());
  EXPECT_EQ(sampleInOrder(values, values.size() - 1, rng).size(), values.size() - 1);
}

}  // namespace
}  // namespace semmap
