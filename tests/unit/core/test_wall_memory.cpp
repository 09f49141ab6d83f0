#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "semmap/core/wall_memory.h"

namespace semmap {
namespace {

constexpr double kBand = 0.02;
constexpr double kAxisToleranceDeg = 10.0;

// A camera 1 m above the floor at the map origin, looking along +y at a
// wall whose depth image reads depth_m everywhere.
Frame lookingAlongY(float depth_m) {
  Frame frame;
  frame.intrinsics = {100, 100, 100.0, 100.0, 49.5, 49.5};
  Eigen::Matrix3d R;
  R.col(0) = Eigen::Vector3d(1, 0, 0);   // camera x: map x
  R.col(1) = Eigen::Vector3d(0, 0, -1);  // camera y (down): map -z
  R.col(2) = Eigen::Vector3d(0, 1, 0);   // optical axis: map y
  frame.T_map_camera.topLeftCorner<3, 3>() = R;
  frame.T_map_camera.topRightCorner<3, 1>() = Eigen::Vector3d(0, 0, 1);
  frame.geometry = DepthImage{std::vector<float>(100 * 100, depth_m)};
  return frame;
}

// The wall y = y_m (normal +y) over x in [x_min, x_max], z in [0, 2].
WallPlane wallAtY(double y_m, double x_min, double x_max) {
  WallPlane w;
  w.normal = Eigen::Vector2d(0, 1);
  w.offset_m = y_m;
  w.along_min_m = -x_max;  // along (-normal.y, normal.x) = -x
  w.along_max_m = -x_min;
  w.z_min_m = 0.0;
  w.z_max_m = 2.0;
  return w;
}

WallMemory memory(WallMemoryConfig config = {}) { return WallMemory(config, kBand, kAxisToleranceDeg); }

TEST(WallMemory, ARemovedWallsBandIsTakenOutOfLaterPointsWithinItsExtent) {
  WallMemory walls = memory();
  EXPECT_EQ(walls.offTheWalls({Eigen::Vector3f(0, 2.01f, 1)}).size(), 1u) << "nothing remembered yet";
  walls.update({wallAtY(2.0, -1.0, 1.0)}, lookingAlongY(2.0f), 1);
  ASSERT_EQ(walls.size(), 1u);
  const Cloud kept = walls.offTheWalls({Eigen::Vector3f(0, 2.01f, 1),      // in the band: wall
                                        Eigen::Vector3f(0, 1.9f, 1),       // 10 cm in front: an object
                                        Eigen::Vector3f(1.5f, 2.0f, 1),    // beyond the wall's end
                                        Eigen::Vector3f(0, 2.0f, 2.5f)});  // above its top
  ASSERT_EQ(kept.size(), 3u);
  EXPECT_FLOAT_EQ(kept[0].y(), 1.9f);
  EXPECT_FLOAT_EQ(kept[1].x(), 1.5f);
  EXPECT_FLOAT_EQ(kept[2].z(), 2.5f);
}

TEST(WallMemory, AWallFoundAgainExtendsTheRememberedOneWhateverWayItsNormalPoints) {
  WallMemory walls = memory();
  walls.update({wallAtY(2.0, -1.0, 1.0)}, lookingAlongY(2.0f), 1);
  WallPlane continued = wallAtY(2.01, 0.5, 2.0);  // RANSAC's sign is arbitrary: the same plane, flipped
  continued.normal = -continued.normal;
  continued.offset_m = -continued.offset_m;
  continued.along_min_m = 0.5;  // along is now +x
  continued.along_max_m = 2.0;
  walls.update({continued, wallAtY(2.3, -1.0, 1.0)}, lookingAlongY(2.0f), 2);
  EXPECT_EQ(walls.size(), 2u) << "the flipped plane continues the first wall; one 30 cm behind is another";
  EXPECT_TRUE(walls.offTheWalls({Eigen::Vector3f(1.5f, 2.0f, 1)}).empty()) << "the extent grew to x = 2";
  EXPECT_NEAR(walls.wall(0).offset_m, 2.005, 1e-9) << "the plane is the mean of its sightings";
}

// Far from the map origin, turning the plane's normal turns its along axis
// about the origin: the extent must stay where the walls were seen.
TEST(WallMemory, AMergedWallKeepsItsExtentWhereTheWallsWere) {
  WallMemory walls = memory();
  walls.update({wallAtY(10.0, -1.0, 1.0)}, lookingAlongY(0.5f), 1);
  const double e = 0.01;  // the same wall fitted 0.01 rad turned about its centre
  WallPlane turned = wallAtY(10.0, -1.0, 1.0);
  turned.normal = Eigen::Vector2d(-std::sin(e), std::cos(e));
  turned.offset_m = turned.normal.dot(Eigen::Vector2d(0.0, 10.0));
  const Eigen::Vector2d along(-turned.normal.y(), turned.normal.x());
  const double s1 = along.dot(Eigen::Vector2d(-1.0, 10.0 - std::tan(e))),
               s2 = along.dot(Eigen::Vector2d(1.0, 10.0 + std::tan(e)));
  turned.along_min_m = std::min(s1, s2);
  turned.along_max_m = std::max(s1, s2);
  walls.update({turned}, lookingAlongY(0.5f), 2);
  ASSERT_EQ(walls.size(), 1u);
  EXPECT_TRUE(walls.offTheWalls({Eigen::Vector3f(0.99f, 10.0f, 1), Eigen::Vector3f(-0.99f, 10.0f, 1)}).empty());
  EXPECT_EQ(walls.offTheWalls({Eigen::Vector3f(1.1f, 10.0f, 1), Eigen::Vector3f(-1.1f, 10.0f, 1)}).size(), 2u);
}

TEST(WallMemory, AWallFittedWithAnotherTiltIsAWallOfItsOwn) {
  WallMemory walls = memory();
  walls.update({wallAtY(2.0, -1.0, 1.0)}, lookingAlongY(2.0f), 1);
  // Through the same centre, but 5 cm off the plane at its ends: bending the
  // first into it would put both 2-3 cm off where the other was fitted.
  WallPlane tilted = wallAtY(2.0, -1.0, 1.0);
  tilted.normal = Eigen::Vector2d(-0.05, 1.0).normalized();
  tilted.offset_m = tilted.normal.y() * 2.0;
  walls.update({tilted}, lookingAlongY(2.0f), 2);
  EXPECT_EQ(walls.size(), 2u);
  EXPECT_EQ(walls.wall(0).offset_m, 2.0) << "the first wall is as it was";
}

TEST(WallMemory, AWallThatFramesSeeThroughIsForgotten) {
  WallMemoryConfig config;
  config.seen_through_frames = 3;
  WallMemory walls = memory(config);
  walls.update({wallAtY(2.0, -1.0, 1.0)}, lookingAlongY(2.0f), 1);
  walls.update({}, lookingAlongY(2.05f), 2);  // it is still there, not found: kept
  walls.update({}, lookingAlongY(1.0f), 3);   // something in front of it: tells nothing
  walls.update({}, lookingAlongY(3.0f), 4);   // the depth is a metre beyond it
  walls.update({}, lookingAlongY(3.0f), 5);
  EXPECT_EQ(walls.size(), 1u) << "two frames could be bad poses";
  walls.update({wallAtY(2.0, -1.0, 1.0)}, lookingAlongY(3.0f), 6);  // found again: the count starts anew
  walls.update({}, lookingAlongY(3.0f), 7);
  walls.update({}, lookingAlongY(3.0f), 8);
  EXPECT_EQ(walls.size(), 1u);
  Frame elsewhere = lookingAlongY(3.0f);  // another robot's frame, facing away: tells nothing
  elsewhere.T_map_camera.topLeftCorner<3, 3>() *= Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()).matrix();
  walls.update({}, elsewhere, 9);
  EXPECT_EQ(walls.size(), 1u);
  walls.update({}, lookingAlongY(3.0f), 10);
  EXPECT_EQ(walls.size(), 0u) << "three frames in a row that saw it saw through it";
  EXPECT_EQ(walls.offTheWalls({Eigen::Vector3f(0, 2.0f, 1)}).size(), 1u);
}

TEST(WallMemory, KeepsAtMostMaxWallsTheOnesFoundLatest) {
  WallMemoryConfig config;
  config.max_walls = 2;
  WallMemory walls = memory(config);
  for (int i = 0; i < 3; ++i) walls.update({wallAtY(2.0 + i, -1.0, 1.0)}, lookingAlongY(0.5f), i + 1);
  ASSERT_EQ(walls.size(), 2u);
  EXPECT_EQ(walls.offTheWalls({Eigen::Vector3f(0, 2.0f, 1)}).size(), 1u) << "the first wall went";
  EXPECT_TRUE(walls.offTheWalls({Eigen::Vector3f(0, 4.0f, 1)}).empty());
}

TEST(WallMemory, ConfigRefusesValuesThatMeanNothing) {
  EXPECT_TRUE(WallMemoryConfig{}.validate().ok());
  WallMemoryConfig c;
  c.seen_through_frames = 0;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c = {};
  c.seen_through_margin_m = 0.0;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c = {};
  c.max_walls = 0;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
}

TEST(WallMemory, DisabledItNeitherLearnsNorRemoves) {
  WallMemoryConfig config;
  config.enabled = false;
  WallMemory walls = memory(config);
  walls.update({wallAtY(2.0, -1.0, 1.0)}, lookingAlongY(2.0f), 1);
  EXPECT_EQ(walls.size(), 0u);
  RememberedWall stored;  // a map stored while it was enabled
  stored.plane = wallAtY(2.0, -1.0, 1.0);
  walls.restore({stored});
  EXPECT_EQ(walls.offTheWalls({Eigen::Vector3f(0, 2.0f, 1)}).size(), 1u);
}

}  // namespace
}  // namespace semmap
