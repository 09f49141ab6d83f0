// Preprocessing and clustering of a rendered room corner: floor, one wall, a
// table (slab on four legs, top at 0.75 m) and two separate boxes on the
// floor. Planes must go, the table top must become support points, and the
// two boxes must come out as their own clusters.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "semmap/core/preprocess.h"
#include "semmap/core/segmentation.h"
#include "synthetic_scene.h"

namespace semmap {
namespace {

namespace ts = test_support;

constexpr double kWallX = 3.5;
constexpr double kTableTopZ = 0.75;
constexpr double kNearM = 0.03;       // "on a surface": voxel centroids lie within a voxel and a half
constexpr double kFloorSeamM = 0.04;  // the RANSAC band plus a voxel above the floor
// Support points may come from the slab's 4 cm edge: the RANSAC band (2 cm)
// plus one voxel (2 cm) below the top.
constexpr double kSupportBandM = PlaneRemovalConfig::kDefaultDistanceThresholdM + PreprocessConfig::kDefaultVoxelLeafM;

struct RoomCorner {
  ts::SyntheticScene scene;
  ts::SceneTable table = ts::tableAt(1.9, 0.5, 1.2, 0.8, kTableTopZ);
  ts::SceneBox box_a = ts::boxOnFloor(1.7, -0.3, {0.3, 0.3, 0.4});
  ts::SceneBox box_b = ts::boxOnFloor(1.9, -0.8, {0.3, 0.3, 0.4});
  Eigen::Matrix4d T_map_camera = ts::lookAt({0, 0, 1.5}, {2.0, -0.1, 0.3});

  RoomCorner() {
    scene.setFloor({-1, -4}, {6, 4}).addWall({{kWallX, -4}, {kWallX, 4}, 2.5}).addTable(table);
    scene.addBox(box_a).addBox(box_b);
  }

  std::vector<ts::SceneBox> solids() const {
    std::vector<ts::SceneBox> out = {table.top, box_a, box_b};
    out.insert(out.end(), table.legs.begin(), table.legs.end());
    return out;
  }
  Frame frame(ts::GeometryKind kind) const { return ts::makeFrame(scene, T_map_camera, {}, 1, kind); }
};

double distanceToNearestSolid(const RoomCorner& room, const Eigen::Vector3f& p) {
  double best = 1e9;
  for (const ts::SceneBox& b : room.solids()) best = std::min(best, ts::distanceToBox(b, p));
  return best;
}

PreprocessedFrame preprocessOk(const Frame& frame, const PreprocessConfig& config = {}) {
  EXPECT_TRUE(validateFrame(frame).ok());
  StatusOr<PreprocessedFrame> pre = preprocess(frame, config);
  EXPECT_TRUE(pre.ok()) << pre.status();
  return pre.ok() ? std::move(pre).value() : PreprocessedFrame{};
}

// The cluster made only of `box`'s points, or nullptr.
const std::vector<int>* clusterOf(const Clusters& clusters, const Cloud& points, const ts::SceneBox& box) {
  for (const std::vector<int>& c : clusters) {
    const bool all_on_box =
        std::all_of(c.begin(), c.end(), [&](int i) { return ts::distanceToBox(box, points[i]) <= kNearM; });
    if (all_on_box) return &c;
  }
  return nullptr;
}

Cloud select(const Cloud& points, const std::vector<int>& indices) {
  Cloud out;
  for (int i : indices) out.push_back(points[i]);
  return out;
}

// Checks everything the scene's known answer says about a preprocessed frame.
void expectRoomInterpretation(const RoomCorner& room, const PreprocessedFrame& pre) {
  EXPECT_GT(pre.input_points, pre.voxel_points);
  EXPECT_GT(pre.floor_points, 1000u);
  EXPECT_GT(pre.wall_points, static_cast<std::size_t>(PlaneRemovalConfig::kDefaultMinWallPoints));
  ASSERT_FALSE(pre.object_points.empty());

  // Floor and wall are gone: what is left lies on the table, its legs or a box.
  for (const Eigen::Vector3f& p : pre.object_points) {
    ASSERT_LE(distanceToNearestSolid(room, p), kNearM) << "stray point " << p.transpose();
    ASSERT_GT(std::abs(p.x() - kWallX), 0.02) << "wall point " << p.transpose();
  }

  // The table top became support points, all at its height and over it.
  EXPECT_GE(pre.support_points.size(), static_cast<std::size_t>(PlaneRemovalConfig::kDefaultMinSupportPoints));
  for (const Eigen::Vector3f& p : pre.support_points) {
    ASSERT_NEAR(p.z(), kTableTopZ, kSupportBandM) << p.transpose();
    ASSERT_LE(ts::distanceToBox(room.table.top, p), kNearM) << p.transpose();
  }

  // Each box is a cluster of its own, centred over its footprint.
  const Clusters clusters = findClusters(pre.object_points, ClusterConfig{});
  for (const ts::SceneBox* box : {&room.box_a, &room.box_b}) {
    const std::vector<int>* cluster = clusterOf(clusters, pre.object_points, *box);
    ASSERT_NE(cluster, nullptr) << "no cluster for the box at " << box->center.transpose();
    EXPECT_GE(cluster->size(), 100u);
    const Eigen::Vector3d c = ts::centroid(select(pre.object_points, *cluster));
    EXPECT_LE(std::abs(c.x() - box->center.x()), 0.5 * box->size.x());
    EXPECT_LE(std::abs(c.y() - box->center.y()), 0.5 * box->size.y());
    // Nearly every point of the box above the floor seam is in its cluster
    // (floor specks beside the box's foot may form their own bits).
    const auto on_box = std::count_if(
        pre.object_points.begin(), pre.object_points.end(),
        [&](const Eigen::Vector3f& p) { return ts::distanceToBox(*box, p) <= kNearM && p.z() > kFloorSeamM; });
    EXPECT_GE(static_cast<double>(cluster->size()), 0.95 * static_cast<double>(on_box));
  }
}

TEST(Preprocess, RemovesFloorAndWallKeepsTableTopAsSupportAndBoxesAsClusters) {
  const RoomCorner room;
  expectRoomInterpretation(room, preprocessOk(room.frame(ts::GeometryKind::kDepthMetres)));
}

TEST(Preprocess, ThePlaneSampleSeedPicksTheSubsetNotTheInterpretation) {
  const RoomCorner room;
  const Frame frame = room.frame(ts::GeometryKind::kDepthMetres);
  PreprocessConfig config;
  config.planes.ransac_sample_points = 500;  // fewer than the room's voxels: the seed matters
  const PreprocessedFrame a = preprocessOk(frame, config), again = preprocessOk(frame, config);
  EXPECT_EQ(a.object_points, again.object_points) << "the same seed, the same planes";
  EXPECT_EQ(a.support_points, again.support_points);
  ASSERT_GT(a.voxel_points, 500u);
  expectRoomInterpretation(room, a);
  config.planes.random_seed = 7;
  expectRoomInterpretation(room, preprocessOk(frame, config));
}

TEST(Preprocess, MillimetreDepthGivesTheSameInterpretation) {
  const RoomCorner room;
  expectRoomInterpretation(room, preprocessOk(room.frame(ts::GeometryKind::kDepthMillimetres)));
}

TEST(Preprocess, OrganizedCloudGivesTheSameResultAsDepth) {
  const RoomCorner room;
  const PreprocessedFrame from_depth = preprocessOk(room.frame(ts::GeometryKind::kDepthMetres));
  const PreprocessedFrame from_cloud = preprocessOk(room.frame(ts::GeometryKind::kOrganizedCloud));
  expectRoomInterpretation(room, from_cloud);
  // The same measurements, so the same numbers up to float rounding at voxel
  // borders: the synthetic floor lies exactly on a voxel boundary (z = 0), so
  // rounding moves a few percent of its points between two voxel layers.
  EXPECT_EQ(from_cloud.input_points, from_depth.input_points);
  auto near = [](std::size_t a, std::size_t b) { return std::abs(static_cast<double>(a) - b) <= 0.05 * b; };
  EXPECT_TRUE(near(from_cloud.voxel_points, from_depth.voxel_points));
  EXPECT_TRUE(near(from_cloud.floor_points, from_depth.floor_points));
  EXPECT_TRUE(near(from_cloud.wall_points, from_depth.wall_points));
  EXPECT_TRUE(near(from_cloud.support_points.size(), from_depth.support_points.size()));
  EXPECT_TRUE(near(from_cloud.object_points.size(), from_depth.object_points.size()));
  EXPECT_LT((ts::centroid(from_cloud.object_points) - ts::centroid(from_depth.object_points)).norm(), 0.02);
}

// The table top is one perfect plane at 0.75 m: it is support, not object
// points (where a cluster of table top would compete with the objects
// standing on it for their detection boxes). RANSAC's band around the top
// also takes the upper edge of the sides the camera sees; with some
// plane-sample seeds their least squares tilt the plane by about a degree
// and a strip along the far edge leaves the band (plane-sample seeds 1-30,
// three geometry kinds: 2 of 90 runs left points, at most 28). Over ten
// seeds: in nearly every run no table-top point left, and at most one run
// whose strip is a cluster (seed 2, organized cloud: 27 points). The mapper
// removes a mapped table's band from observations (structure memory).
TEST(Preprocess, TableTopIsSupport) {
  const RoomCorner room;
  int runs = 0, runs_with_points_left = 0, runs_with_a_top_cluster = 0;
  for (const int seed : {PlaneRemovalConfig::kDefaultRandomSeed, 1, 2, 3, 4, 5, 6, 7, 8, 9}) {
    PreprocessConfig config;
    config.planes.random_seed = seed;
    for (auto kind :
         {ts::GeometryKind::kDepthMetres, ts::GeometryKind::kDepthMillimetres, ts::GeometryKind::kOrganizedCloud}) {
      const PreprocessedFrame pre = preprocessOk(room.frame(kind), config);
      auto on_top = [&](const Eigen::Vector3f& p) {
        return p.z() > kTableTopZ - 0.01 && ts::distanceToBox(room.table.top, p) <= kNearM;
      };
      const auto top_points_left = std::count_if(pre.object_points.begin(), pre.object_points.end(), on_top);
      const Clusters clusters = findClusters(pre.object_points, ClusterConfig{});
      runs_with_a_top_cluster += std::any_of(clusters.begin(), clusters.end(), [&](const std::vector<int>& cluster) {
        const auto top = std::count_if(cluster.begin(), cluster.end(), [&](int i) { return on_top(pre.object_points[i]); });
        return 2 * top >= static_cast<long>(cluster.size());
      });
      EXPECT_LE(top_points_left, 2 * ClusterConfig::kDefaultMinPoints)
          << "seed " << seed << ", geometry kind " << static_cast<int>(kind) << ": " << top_points_left
          << " table-top points left as object points, " << pre.support_points.size() << " support points";
      EXPECT_GE(pre.support_points.size(), static_cast<std::size_t>(PlaneRemovalConfig::kDefaultMinSupportPoints));
      ++runs;
      if (top_points_left > 0) ++runs_with_points_left;
    }
  }
  EXPECT_LE(runs_with_points_left, runs / 10) << "of " << runs << " runs";
  EXPECT_LE(runs_with_a_top_cluster, 1) << "of " << runs << " runs";
}

// Valid but extreme intrinsics (a focal length of a millionth of a pixel)
// spread a row over thousands of kilometres: points beyond kMaxCoordinateM,
// which no grid can index, are dropped, the rest is mapped as usual.
TEST(Preprocess, PointsBeyondTheCoordinateBoundAreDropped) {
  const RoomCorner room;
  for (auto kind : {ts::GeometryKind::kDepthMetres, ts::GeometryKind::kOrganizedCloud}) {
    Frame frame = room.frame(kind);
    frame.intrinsics.fx = frame.intrinsics.fy = 1e-6;
    if (kind == ts::GeometryKind::kOrganizedCloud) {  // the camera-frame points as such intrinsics would give
      for (Eigen::Vector3f& p : std::get<OrganizedCloud>(frame.geometry).points_camera) p.head<2>() *= 1e9f;
    }
    ASSERT_TRUE(validateFrame(frame).ok());
    const PreprocessedFrame pre = preprocessOk(frame);
    const PreprocessedFrame usual = preprocessOk(room.frame(kind));
    EXPECT_LT(pre.input_points, usual.input_points / 10) << "geometry kind " << static_cast<int>(kind);
    for (const Cloud* cloud : {&pre.object_points, &pre.support_points}) {
      for (const Eigen::Vector3f& p : *cloud) ASSERT_LE(p.cwiseAbs().maxCoeff(), kMaxCoordinateM) << p.transpose();
    }
  }
}

TEST(Preprocess, RangeLimitsDropNearAndFarMeasurements) {
  const RoomCorner room;
  PreprocessConfig config;
  config.max_range_m = 2.0;  // the wall (~3.5 m along the optical axis) is out of range
  const StatusOr<PreprocessedFrame> pre = preprocess(room.frame(ts::GeometryKind::kDepthMetres), config);
  ASSERT_TRUE(pre.ok()) << pre.status();
  EXPECT_EQ(pre->wall_points, 0u);
  const Eigen::Matrix4d T_camera_map = room.T_map_camera.inverse();
  for (const Cloud* cloud : {&pre->object_points, &pre->support_points}) {
    for (const Eigen::Vector3f& p : *cloud) {
      const double z = (T_camera_map * p.cast<double>().homogeneous()).z();
      ASSERT_LE(z, 2.0 + 0.02) << p.transpose();
    }
  }
}

TEST(Preprocess, EmptyViewGivesNoPoints) {
  const ts::SyntheticScene nothing;
  const StatusOr<PreprocessedFrame> pre =
      preprocess(ts::makeFrame(nothing, ts::lookAt({0, 0, 1}, {1, 0, 1}), {}), PreprocessConfig{});
  ASSERT_TRUE(pre.ok()) << pre.status();
  EXPECT_EQ(pre->input_points, 0u);
  EXPECT_TRUE(pre->object_points.empty());
  EXPECT_TRUE(pre->support_points.empty());
}

// A minimum range of 0 is valid: a pixel without a measurement (depth 0,
// or a NaN point) must still give no point, not one at the camera.
TEST(Preprocess, WithoutAMinimumRangeMissingDepthStillGivesNoPoints) {
  const ts::SyntheticScene nothing;
  PreprocessConfig config;
  config.min_range_m = 0.0;
  ASSERT_TRUE(config.validate().ok());
  for (const ts::GeometryKind kind :
       {ts::GeometryKind::kDepthMillimetres, ts::GeometryKind::kDepthMetres, ts::GeometryKind::kOrganizedCloud}) {
    const StatusOr<PreprocessedFrame> pre =
        preprocess(ts::makeFrame(nothing, ts::lookAt({0, 0, 1}, {1, 0, 1}), {}, 1, kind), config);
    ASSERT_TRUE(pre.ok()) << pre.status();
    EXPECT_EQ(pre->input_points, 0u) << "geometry " << static_cast<int>(kind);
  }
}

TEST(PreprocessConfig, ValidateRejectsBadRanges) {
  PreprocessConfig c;
  EXPECT_TRUE(c.validate().ok());
  c.max_range_m = c.min_range_m;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c = {};
  c.voxel_leaf_m = 0.0;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c = {};
  c.planes.axis_tolerance_deg = 60.0;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c = {};
  c.planes.random_seed = -1;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c = {};
  c.outliers.statistic_cell_m = -0.01;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c.outliers.statistic_cell_m = 0.0;  // every point its own statistic
  EXPECT_TRUE(c.validate().ok());
  // Cells under a millimetre could overflow the grids' int32 cell
  // coordinates; so could points farther than the coordinate bound.
  c = {};
  c.voxel_leaf_m = 0.0005;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c.voxel_leaf_m = kMinCellSizeM;
  EXPECT_TRUE(c.validate().ok());
  c = {};
  c.outliers.statistic_cell_m = 1e-6;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c = {};
  c.planes.component_tolerance_m = 1e-6;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c = {};
  c.max_range_m = std::numeric_limits<double>::infinity();
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c.max_range_m = kMaxCoordinateM;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  ClusterConfig clustering;
  clustering.tolerance_m = 1e-6;
  EXPECT_EQ(clustering.validate().code(), StatusCode::kInvalidArgument);
}

TEST(FindClusters, SeparatesGroupsFartherApartThanTheTolerance) {
  Cloud points;
  for (int i = 0; i < 30; ++i) points.emplace_back(0.02f * i, 0.0f, 0.0f);         // 0 .. 0.58
  for (int i = 0; i < 40; ++i) points.emplace_back(1.0f + 0.02f * i, 0.0f, 0.0f);  // 1.0 .. 1.78
  for (int i = 0; i < 10; ++i) points.emplace_back(3.0f + 0.02f * i, 0.0f, 0.0f);  // too small
  const Clusters clusters = findClusters(points, ClusterConfig{});
  ASSERT_EQ(clusters.size(), 2u);
  EXPECT_EQ(clusters[0].size(), 40u) << "largest first";
  EXPECT_EQ(clusters[0].front(), 30);
  EXPECT_EQ(clusters[1].size(), 30u);
  EXPECT_TRUE(std::is_sorted(clusters[1].begin(), clusters[1].end()));
}

TEST(FindClusters, FewerPointsThanTheMinimumGiveNoCluster) {
  const Cloud points(10, Eigen::Vector3f::Zero());
  EXPECT_TRUE(findClusters(points, ClusterConfig{}).empty());
}

}  // namespace
}  // namespace semmap
