// Box-cluster assignment on a rendered scene (each detection gets its own
// object's points, not the background; support classes get support points;
// masks narrow the points) and the shapes computed from an object's points.
#include <gtest/gtest.h>

#include <algorithm>
#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "semmap/core/assignment.h"
#include "semmap/core/cloud_filters.h"
#include "semmap/core/geometry2d.h"
#include "semmap/core/preprocess.h"
#include "semmap/core/segmentation.h"
#include "semmap/core/shapes.h"
#include "synthetic_scene.h"

namespace semmap {
namespace {

namespace ts = test_support;

constexpr double kPi = 3.14159265358979323846;
constexpr double kNearM = 0.03;
constexpr double kTableTopZ = 0.75;

double axisAngleError(double a, double b) { return std::abs(std::remainder(a - b, kPi)); }

// A box with a cabinet right behind it (background seen through its
// detection box), a rotated box, and a table. No wall.
struct Scene {
  ts::SyntheticScene scene;
  ts::SceneBox box = ts::boxOnFloor(1.7, -0.3, {0.3, 0.3, 0.4});
  ts::SceneBox cabinet = ts::boxOnFloor(2.15, -0.3, {0.3, 0.7, 0.7});
  ts::SceneBox rotated = ts::boxOnFloor(2.0, -0.95, {0.5, 0.25, 0.4}, 30.0 * kPi / 180.0);
  ts::SceneTable table = ts::tableAt(1.9, 0.5, 1.2, 0.8, kTableTopZ);
  ts::SceneBox table_bounds{{1.9, 0.5, 0.5 * kTableTopZ}, {1.2, 0.8, kTableTopZ}, 0.0};
  Eigen::Matrix4d T_map_camera = ts::lookAt({0, 0, 1.5}, {2.0, -0.2, 0.3});
  PinholeIntrinsics k = ts::defaultIntrinsics();

  Scene() { scene.setFloor({-1, -4}, {6, 4}).addBox(box).addBox(cabinet).addBox(rotated).addTable(table); }
  Detection detect(const std::string& label, const ts::SceneBox& b) const {
    return ts::detectionOf(label, k, T_map_camera, b);
  }
};

// Runs stages 2-4 on one frame of the scene.
struct Pipeline {
  Frame frame;
  PreprocessedFrame pre;
  Clusters object_clusters, support_clusters;

  Pipeline(const Scene& s, std::vector<Detection> detections)
      : frame(ts::makeFrame(s.scene, s.T_map_camera, std::move(detections), 1, ts::GeometryKind::kDepthMillimetres)) {
    EXPECT_TRUE(validateFrame(frame).ok());
    StatusOr<PreprocessedFrame> result = preprocess(frame, PreprocessConfig{});
    EXPECT_TRUE(result.ok()) << result.status();
    if (result.ok()) pre = std::move(result).value();
    object_clusters = findClusters(pre.object_points, ClusterConfig{});
    support_clusters = findClusters(pre.support_points, ClusterConfig{});
  }
  std::vector<Observation> assign() const {
    return assignDetections(frame, {&pre.object_points, &object_clusters}, {&pre.support_points, &support_clusters},
                            LabelPolicy::defaults(), AssignmentConfig{});
  }
};

bool allNear(const Cloud& points, const ts::SceneBox& b) {
  return std::all_of(points.begin(), points.end(),
                     [&](const Eigen::Vector3f& p) { return ts::distanceToBox(b, p) <= kNearM; });
}

TEST(AssignDetections, EachBoxGetsItsOwnObjectNotTheBackground) {
  const Scene s;
  const Pipeline run(s, {s.detect("Box", s.box), s.detect("Cabinet", s.cabinet), s.detect("Box", s.rotated)});
  const std::vector<Observation> obs = run.assign();
  ASSERT_EQ(obs.size(), 3u);
  const ts::SceneBox* expected[] = {&s.box, &s.cabinet, &s.rotated};
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(obs[i].detection_index, i);
    EXPECT_FLOAT_EQ(obs[i].score, 0.9f);
    EXPECT_GE(obs[i].points.size(), 50u) << "detection " << i;
    EXPECT_TRUE(allNear(obs[i].points, *expected[i])) << "detection " << i << " took points of another object";
  }
  EXPECT_EQ(obs[0].label, "Box");
  EXPECT_EQ(obs[1].label, "Cabinet");
}

TEST(AssignDetections, SupportClassGetsTheTableTop) {
  const Scene s;
  const Pipeline run(s, {s.detect("Table", s.table_bounds)});
  const std::vector<Observation> obs = run.assign();
  ASSERT_EQ(obs.size(), 1u);
  EXPECT_EQ(obs[0].label, "Table");
  EXPECT_GE(obs[0].points.size(), static_cast<std::size_t>(PlaneRemovalConfig::kDefaultMinSupportPoints));
  for (const Eigen::Vector3f& p : obs[0].points) {
    ASSERT_NEAR(p.z(), kTableTopZ, 0.04) << "not a table-top point: " << p.transpose();
    ASSERT_LE(ts::distanceToBox(s.table.top, p), kNearM) << p.transpose();
  }
}

TEST(AssignDetections, TheSameBoxLabelledAsANonSupportClassGetsObjectPoints) {
  const Scene s;
  const Pipeline run(s, {s.detect("Chair", s.table_bounds)});
  const std::vector<Observation> obs = run.assign();
  ASSERT_EQ(obs.size(), 1u);
  for (const Eigen::Vector3f& p : obs[0].points) {
    ASSERT_EQ(std::find(run.pre.support_points.begin(), run.pre.support_points.end(), p), run.pre.support_points.end());
  }
}

TEST(AssignDetections, MaskNarrowsThePoints) {
  const Scene s;
  Detection masked = s.detect("Box", s.box);
  const double u_mid = 0.5 * (masked.box.u_min + masked.box.u_max);
  masked.mask.assign(static_cast<std::size_t>(s.k.width) * s.k.height, 0);
  for (int v = 0; v < s.k.height; ++v) {
    for (int u = 0; u <= static_cast<int>(u_mid); ++u) masked.mask[static_cast<std::size_t>(v) * s.k.width + u] = 1;
  }
  const Pipeline run(s, {s.detect("Box", s.box), masked});
  const std::vector<Observation> obs = run.assign();
  ASSERT_EQ(obs.size(), 2u);
  const Cloud& full = obs[0].points;
  const Cloud& left = obs[1].points;
  EXPECT_GE(left.size(), 10u);
  EXPECT_LT(left.size(), full.size());
  EXPECT_GT(left.size(), full.size() / 4) << "about half the box is left of the middle";
  for (const Eigen::Vector3f& p : left) {
    EXPECT_NE(std::find(full.begin(), full.end(), p), full.end()) << "a masked point must be one of the box's points";
    const std::optional<Eigen::Vector2d> px = ts::projectPoint(s.k, s.T_map_camera, p.cast<double>());
    ASSERT_TRUE(px.has_value());
    EXPECT_LE(px->x(), static_cast<int>(u_mid) + 0.5) << "outside the mask";
  }
}

TEST(AssignDetections, DetectionOverEmptyFloorGivesNoObservation) {
  const Scene s;
  const ts::SceneBox nothing = ts::boxOnFloor(1.2, 0.0, {0.2, 0.2, 0.2});  // not in the scene: bare floor
  const Pipeline run(s, {s.detect("Box", nothing), s.detect("Box", s.box)});
  const std::vector<Observation> obs = run.assign();
  ASSERT_EQ(obs.size(), 1u);
  EXPECT_EQ(obs[0].detection_index, 1u) << "the first detection found no cluster";
}

// A thin frame in front (a chair's back seen edge-on: little but the
// outline) and a dense patch 1.3 m behind it, seen through it and filling
// most of the box: by count times coverage the patch would win.
TEST(AssignDetections, TheBoxTakesTheFrontObjectNotBackgroundAMetreBehind) {
  Frame frame;
  frame.intrinsics = ts::defaultIntrinsics();  // camera = map frame: z forward
  Detection d;
  d.label = "Chair";
  d.score = 0.9f;
  d.box = {100, 60, 220, 180};
  frame.detections = {d};
  const PinholeIntrinsics& k = frame.intrinsics;
  auto at = [&](double u, double v, double z) {
    return Eigen::Vector3f(static_cast<float>((u - k.cx) * z / k.fx), static_cast<float>((v - k.cy) * z / k.fy),
                           static_cast<float>(z));
  };
  Cloud points;
  Clusters clusters(2);
  for (int i = 0; i <= 20; ++i) {  // the frame's outline at 1.5 m
    const double t = 100 + 6.0 * i;
    for (const Eigen::Vector3f& p : {at(t, 60, 1.5), at(t, 180, 1.5), at(100, 60 + 6.0 * i, 1.5), at(220, 60 + 6.0 * i, 1.5)}) {
      clusters[0].push_back(static_cast<int>(points.size()));
      points.push_back(p);
    }
  }
  for (int i = 0; i < 30; ++i) {  // the patch at 2.8 m
    for (int j = 0; j < 30; ++j) {
      clusters[1].push_back(static_cast<int>(points.size()));
      points.push_back(at(110 + 100.0 * i / 29, 70 + 100.0 * j / 29, 2.8));
    }
  }
  const Cloud no_support;
  const Clusters no_support_clusters;
  const std::vector<Observation> obs = assignDetections(frame, {&points, &clusters}, {&no_support, &no_support_clusters},
                                                        LabelPolicy::defaults(), AssignmentConfig{});
  ASSERT_EQ(obs.size(), 1u);
  ASSERT_FALSE(obs[0].points.empty());
  for (const Eigen::Vector3f& p : obs[0].points) EXPECT_NEAR(p.z(), 1.5, 1e-3) << "background in the observation";
  AssignmentConfig without;
  without.background_gap_m = 10.0;  // the rule out of reach: the patch wins, as before it
  const std::vector<Observation> old = assignDetections(frame, {&points, &clusters}, {&no_support, &no_support_clusters},
                                                        LabelPolicy::defaults(), without);
  ASSERT_EQ(old.size(), 1u);
  EXPECT_NEAR(old[0].points.front().z(), 2.8, 1e-3);
}

TEST(ComputeShapes, OfARotatedBoxsSurfacePoints) {
  const ts::SceneBox box{{1.0, 2.0, 0.25}, {0.8, 0.3, 0.5}, 30.0 * kPi / 180.0};
  const Cloud points = ts::sampleBoxSurface(box, 0.01);
  const ObjectShapes s = computeShapes(points);
  EXPECT_EQ(s.point_count, points.size());
  EXPECT_NEAR(polygonArea(s.footprint), 0.8 * 0.3, 1e-5);
  EXPECT_NEAR(s.obb.length_m, 0.8, 1e-5);
  EXPECT_NEAR(s.obb.width_m, 0.3, 1e-5);
  EXPECT_NEAR(axisAngleError(s.obb.yaw_rad, box.yaw_rad), 0.0, 1e-4);
  EXPECT_NEAR(s.obb.center.x, 1.0, 1e-5);
  EXPECT_NEAR(s.obb.center.y, 2.0, 1e-5);
  EXPECT_NEAR(s.centroid_2d.x, 1.0, 1e-5);
  EXPECT_NEAR(s.centroid_2d.y, 2.0, 1e-5);
  EXPECT_NEAR(s.centroid_3d.x(), 1.0, 1e-4);  // the sampling is symmetric about the centre
  EXPECT_NEAR(s.centroid_3d.y(), 2.0, 1e-4);
  EXPECT_NEAR(s.centroid_3d.z(), 0.25, 1e-4);
  EXPECT_NEAR(s.z_min_m, 0.0, 1e-6);
  EXPECT_NEAR(s.z_max_m, 0.5, 1e-6);
}

// Where kVoxelHullInsetPerLeaf comes from: dense uniform samples (one per
// 2 mm square) of flat rectangles and discs of 5-40 cm at random angles and
// grid offsets, voxelized at 2 cm. The hull of the voxel centroids misses
// 0.11 leaf of outline all round on the rectangles, 0.21 on the discs; grown
// by their mean it has the surfaces' area to 1 % on average, and each family's is
// closer to it than the plain hull.
TEST(ComputeShapes, GrownHullOfVoxelCentroidsHasTheSurfacesArea) {
  constexpr double kLeafM = 0.02, kSpacingM = 0.002;
  std::mt19937 random(7);
  auto uniform = [&](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(random); };
  double plain_error[2] = {0.0, 0.0}, grown_error[2] = {0.0, 0.0};  // rectangles, discs
  constexpr int kShapes = 100;
  for (int n = 0; n < kShapes; ++n) {
    const bool disc = n % 2 == 1;
    const double a = uniform(0.05, 0.4), b = disc ? a : uniform(0.05, 0.4), yaw = uniform(0.0, kPi);
    const double area = disc ? kPi * a * a / 4 : a * b;
    const Eigen::Vector2d origin(uniform(0.0, 1.0), uniform(0.0, 1.0));
    Cloud dense;
    while (dense.size() < static_cast<std::size_t>(area / (kSpacingM * kSpacingM))) {
      const double u = uniform(-a / 2, a / 2), v = uniform(-b / 2, b / 2);
      if (disc && u * u + v * v > a * a / 4) continue;
      const Eigen::Vector2d p = origin + Eigen::Rotation2Dd(yaw) * Eigen::Vector2d(u, v);
      dense.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), 0.0f);
    }
    const Cloud voxels = voxelDownsample(dense, kLeafM);
    plain_error[disc] += (polygonArea(computeShapes(voxels).footprint) / area - 1.0) / (kShapes / 2);
    grown_error[disc] +=
        (polygonArea(computeShapes(voxels, kVoxelHullInsetPerLeaf * kLeafM).footprint) / area - 1.0) / (kShapes / 2);
  }
  for (int disc : {0, 1}) {
    EXPECT_LT(plain_error[disc], -0.03) << (disc ? "discs" : "rectangles") << ": the plain hull is too small";
    EXPECT_LT(std::abs(grown_error[disc]), std::abs(plain_error[disc])) << (disc ? "discs" : "rectangles");
  }
  EXPECT_NEAR((grown_error[0] + grown_error[1]) / 2, 0.0, 0.01) << grown_error[0] << " " << grown_error[1];
}

TEST(ComputeShapes, GrowingMovesEveryEdgeOutByTheMargin) {
  const Cloud square = {{0.0f, 0.0f, 0.0f}, {1.0f, 0.0f, 0.0f}, {1.0f, 1.0f, 0.0f}, {0.0f, 1.0f, 0.0f}};
  const ObjectShapes s = computeShapes(square, 0.1);
  EXPECT_NEAR(s.obb.length_m, 1.2, 1e-9);
  EXPECT_NEAR(s.obb.width_m, 1.2, 1e-9);
  EXPECT_NEAR(polygonArea(s.footprint), 1.0 + 4 * 0.1 + kPi * 0.01, 0.001) << "rounded corners";
  EXPECT_NEAR(s.centroid_2d.x, 0.5, 1e-9);
  EXPECT_EQ(computeShapes(square, 0.0).footprint.size(), 4u);
}

TEST(ComputeShapes, EmptyCloudGivesEmptyShapes) {
  const ObjectShapes s = computeShapes({});
  EXPECT_EQ(s.point_count, 0u);
  EXPECT_TRUE(s.footprint.empty());
}

TEST(ComputeShapes, OfAnObservedRotatedBoxMatchItsFootprint) {
  const Scene s;
  const Pipeline run(s, {s.detect("Box", s.rotated)});
  const std::vector<Observation> obs = run.assign();
  ASSERT_EQ(obs.size(), 1u);
  const ObjectShapes shapes = computeShapes(obs[0].points);
  // The top face is fully visible, so the footprint is the box's, give or
  // take a voxel at the edges.
  EXPECT_NEAR(shapes.obb.length_m, s.rotated.size.x(), 0.04);
  EXPECT_NEAR(shapes.obb.width_m, s.rotated.size.y(), 0.04);
  EXPECT_NEAR(axisAngleError(shapes.obb.yaw_rad, s.rotated.yaw_rad), 0.0, 5.0 * kPi / 180.0);
  EXPECT_NEAR(polygonArea(shapes.footprint), s.rotated.size.x() * s.rotated.size.y(), 0.03);
  EXPECT_NEAR(shapes.centroid_2d.x, s.rotated.center.x(), 0.03);
  EXPECT_NEAR(shapes.centroid_2d.y, s.rotated.center.y(), 0.03);
  EXPECT_NEAR(shapes.z_max_m, s.rotated.size.z(), 0.02);
  EXPECT_LT(shapes.z_min_m, 0.06) << "the sides reach down to the floor seam";
}

}  // namespace
}  // namespace semmap

namespace semmap {
namespace {

TEST(AssignDetections, AnObjectCutInTwoByAnOccluderKeepsBothPieces) {
  // A long low bench seen behind a thin post that splits it into a left and
  // a right piece (two clusters), and a tall cabinet far behind, visible
  // above the bench inside the bench's box.
  ts::SyntheticScene scene;
  const ts::SceneBox bench = ts::boxOnFloor(2.5, 0.0, {0.4, 1.2, 0.45});
  const ts::SceneBox post = ts::boxOnFloor(1.6, 0.0, {0.08, 0.08, 1.0});
  const ts::SceneBox cabinet = ts::boxOnFloor(4.0, 0.1, {0.3, 0.3, 0.6});
  scene.setFloor({-1, -4}, {6, 4}).addBox(bench).addBox(post).addBox(cabinet);
  const Eigen::Matrix4d T = ts::lookAt({0, 0, 1.2}, {2.5, 0.0, 0.2});
  const Detection d = ts::detectionOf("Bench", ts::defaultIntrinsics(), T, bench);
  const Frame frame = ts::makeFrame(scene, T, {d}, 1, ts::GeometryKind::kDepthMillimetres);
  ASSERT_TRUE(validateFrame(frame).ok());
  auto pre = preprocess(frame, PreprocessConfig{});
  ASSERT_TRUE(pre.ok());
  const Clusters clusters = findClusters(pre->object_points, ClusterConfig{});
  const auto bench_clusters = std::count_if(clusters.begin(), clusters.end(), [&](const std::vector<int>& c) {
    return std::all_of(c.begin(), c.end(),
                       [&](int i) { return ts::distanceToBox(bench, pre->object_points[i]) <= kNearM; });
  });
  ASSERT_GE(bench_clusters, 2) << "the post must split the bench into separate clusters for this test";
  const Clusters none;
  const Cloud no_points;
  const auto obs = assignDetections(frame, {&pre->object_points, &clusters}, {&no_points, &none},
                                    LabelPolicy::defaults(), AssignmentConfig{});
  ASSERT_EQ(obs.size(), 1u);
  int left = 0, right = 0;
  for (const Eigen::Vector3f& p : obs[0].points) {
    EXPECT_LE(ts::distanceToBox(bench, p), kNearM) << "not a bench point: " << p.transpose();
    (p.y() > 0.0f ? left : right) += 1;
  }
  EXPECT_GT(left, 50) << "the piece left of the post is missing";
  EXPECT_GT(right, 50) << "the piece right of the post is missing";
  // Each piece's points are together, and the observation says where each
  // ends (the mapper tells wall strips from objects per cluster).
  const std::vector<std::size_t>& ends = obs[0].cluster_ends;
  ASSERT_EQ(ends.size(), static_cast<std::size_t>(bench_clusters));
  EXPECT_TRUE(std::is_sorted(ends.begin(), ends.end()));
  EXPECT_EQ(ends.back(), obs[0].points.size());
  std::size_t begin = 0;
  for (const std::size_t end : ends) {
    ASSERT_GT(end, begin);
    const bool first_left = obs[0].points[begin].y() > 0.0f;
    for (std::size_t i = begin; i < end; ++i) EXPECT_EQ(obs[0].points[i].y() > 0.0f, first_left) << i;
    begin = end;
  }
}

}  // namespace
}  // namespace semmap
