#include <gtest/gtest.h>

#include <cmath>
#include <map>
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

// wallAtY with its height per stretch: counter_top_m from x_min up to
// x_split, 2 m beyond (a counter front beside a tall cabinet, found as one
// plane).
WallPlane wallWithACounter(double y_m, double x_min, double x_split, double x_max, double counter_top_m) {
  WallPlane w = wallAtY(y_m, x_min, x_max);
  for (double x = x_min + 0.01; x < x_max; x += 0.02) {
    const double top = x < x_split ? counter_top_m : 2.0;
    HeightRange& h = w.heights.try_emplace(heightStretchOf(-x), HeightRange{0.0, top}).first->second;
    h.z_max_m = std::max(h.z_max_m, top);
  }
  return w;
}

WallMemory memory(WallMemoryConfig config = {}) { return WallMemory(config, kBand, kAxisToleranceDeg); }

const Eigen::Vector3f kEye(0, 0, 1);  // lookingAlongY's camera

// The points not in a remembered wall's band.
Cloud offTheWalls(const WallMemory& walls, const Cloud& points) {
  const std::vector<WallMemory::Contact> contact = walls.contactOf(points, kEye);
  Cloud kept;
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (contact[i] != WallMemory::Contact::kInBand) kept.push_back(points[i]);
  }
  return kept;
}

TEST(WallMemory, ARemovedWallsBandIsTakenOutOfLaterPointsWithinItsExtent) {
  WallMemory walls = memory();
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(0, 2.01f, 1)}).size(), 1u) << "nothing remembered yet";
  walls.update({wallAtY(2.0, -1.0, 1.0)}, lookingAlongY(2.0f), 1);
  ASSERT_EQ(walls.size(), 1u);
  const Cloud kept = offTheWalls(walls, {Eigen::Vector3f(0, 2.01f, 1),      // in the band: wall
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
  EXPECT_TRUE(offTheWalls(walls, {Eigen::Vector3f(1.5f, 2.0f, 1)}).empty()) << "the extent grew to x = 2";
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
  EXPECT_TRUE(offTheWalls(walls, {Eigen::Vector3f(0.99f, 10.0f, 1), Eigen::Vector3f(-0.99f, 10.0f, 1)}).empty());
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(1.1f, 10.0f, 1), Eigen::Vector3f(-1.1f, 10.0f, 1)}).size(), 2u);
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
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(0, 2.0f, 1)}).size(), 1u);
}

// redkitchen: one frame fitted the counter front (0.9 m high) and a cabinet
// front beside it as one plane; a rectangle over both reached over the
// keyboard on the counter and removed it.
TEST(WallMemory, AWallIsAsTallAsItsPointsAlongIt) {
  WallMemory walls = memory();
  walls.update({wallWithACounter(2.0, -1.0, 0.0, 1.0, 0.9)}, lookingAlongY(2.0f), 1);
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(0.5f, 2.0f, 1.5f)}).size(), 0u) << "the cabinet front";
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(-0.5f, 2.0f, 0.5f)}).size(), 0u) << "the counter front";
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(-0.5f, 2.0f, 1.0f)}).size(), 1u) << "above the counter";
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(-0.01f, 2.0f, 1.5f)}).size(), 0u)
      << "the band reaches into the stretch beside";

  // Found again further along, as high as the counter: the counter stays
  // low, the extension is as high as it was found.
  WallPlane more = wallWithACounter(2.0, -2.0, 0.0, -0.8, 0.9);
  walls.update({more}, lookingAlongY(2.0f), 2);
  ASSERT_EQ(walls.size(), 1u);
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(-1.5f, 2.0f, 0.5f)}).size(), 0u);
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(-1.5f, 2.0f, 1.5f), Eigen::Vector3f(-0.5f, 2.0f, 1.0f)}).size(), 2u);
}

TEST(WallMemory, PointsJustBehindAWallAreItsWhereTheLineOfSightCrossesIt) {
  WallMemory walls = memory();
  walls.update({wallWithACounter(2.0, -1.0, 0.0, 1.0, 0.9)}, lookingAlongY(2.0f), 1);
  using C = WallMemory::Contact;
  const std::vector<C> contact = walls.contactOf(
      {
          Eigen::Vector3f(0.5f, 2.03f, 1.5f),   // 3 cm behind the cabinet front: depth noise
          Eigen::Vector3f(0.5f, 2.10f, 1.5f),   // 10 cm behind it
          Eigen::Vector3f(0.5f, 1.97f, 1.5f),   // 3 cm in front of it: an object
          Eigen::Vector3f(-0.5f, 2.03f, 1.0f),  // seen over the counter front's edge: on the counter
          Eigen::Vector3f(-0.5f, 2.03f, 0.5f),  // behind the counter front
      },
      kEye);
  EXPECT_EQ(contact, (std::vector<C>{C::kJustBehind, C::kNone, C::kNone, C::kNone, C::kJustBehind}));
  EXPECT_EQ(walls.contactOf({Eigen::Vector3f(0.5f, 2.01f, 1.5f)}, kEye), std::vector<C>{C::kInBand});

  // Seen at a grazing angle, the crossing lies 19 cm along from the point:
  // over the counter the point, at the cabinet the crossing.
  const Eigen::Vector3f grazing(2.0f, 1.7f, 1.0f);
  EXPECT_EQ(walls.contactOf({Eigen::Vector3f(-0.1f, 2.03f, 1.5f)}, grazing), std::vector<C>{C::kJustBehind});
  EXPECT_EQ(walls.contactOf({Eigen::Vector3f(-0.3f, 2.03f, 1.5f)}, grazing), std::vector<C>{C::kNone});
  // From the other side of the wall, behind is the other way.
  const Eigen::Vector3f beyond(0.0f, 3.0f, 1.0f);
  EXPECT_EQ(walls.contactOf({Eigen::Vector3f(0.5f, 1.97f, 1.5f), Eigen::Vector3f(0.5f, 2.03f, 1.5f)}, beyond),
            (std::vector<C>{C::kJustBehind, C::kNone}));
  // An eye in the band (walking through a remembered curtain) has no behind.
  EXPECT_EQ(walls.contactOf({Eigen::Vector3f(0.5f, 2.03f, 1.5f)}, Eigen::Vector3f(0.0f, 2.01f, 1.0f)),
            std::vector<C>{C::kNone});
  WallMemoryConfig band_only;
  band_only.behind_bands = 0.0;
  WallMemory no_behind = memory(band_only);
  no_behind.update({wallWithACounter(2.0, -1.0, 0.0, 1.0, 0.9)}, lookingAlongY(2.0f), 1);
  EXPECT_EQ(no_behind.contactOf({Eigen::Vector3f(0.5f, 2.03f, 1.5f)}, kEye), std::vector<C>{C::kNone});
}

// RANSAC's sign is arbitrary: a flipped plane's stretches count backwards.
WallPlane flipped(WallPlane w) {
  w.normal = -w.normal;
  w.offset_m = -w.offset_m;
  std::swap(w.along_min_m, w.along_max_m);
  w.along_min_m = -w.along_min_m;
  w.along_max_m = -w.along_max_m;
  std::map<int, HeightRange> heights;
  for (const auto& [stretch, range] : w.heights) heights.emplace(-stretch - 1, range);
  w.heights = std::move(heights);
  return w;
}

TEST(WallMemory, HeightsJoinWhereTheyAreWhicheverWayTheFoundWallFacesOrTurns) {
  WallMemory walls = memory();
  walls.update({wallWithACounter(2.0, -1.0, 0.0, 1.0, 0.9)}, lookingAlongY(2.0f), 1);
  walls.update({flipped(wallWithACounter(2.0, -2.0, -1.0, -0.8, 0.5))}, lookingAlongY(2.0f), 2);
  ASSERT_EQ(walls.size(), 1u);
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(-1.5f, 2.0f, 0.4f)}).size(), 0u);
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(-1.5f, 2.0f, 0.7f)}).size(), 1u) << "as low as it was found there";
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(0.5f, 2.0f, 1.5f)}).size(), 0u) << "the cabinet is where it was";

  // Far from the map origin a turned plane measures along from elsewhere:
  // the stretches stay where their points were.
  WallMemory far = memory();
  far.update({wallWithACounter(10.0, -1.0, 0.0, 1.0, 0.9)}, lookingAlongY(0.5f), 1);
  WallPlane turned = wallWithACounter(10.0, -0.15, 2.0, 0.15, 0.9);  // 30 cm, 7 degrees, on the wall's band
  const double e = 7.0 * M_PI / 180.0;
  turned.normal = Eigen::Vector2d(-std::sin(e), std::cos(e));
  turned.offset_m = turned.normal.dot(Eigen::Vector2d(0.0, 10.0));
  const Eigen::Vector2d along(-turned.normal.y(), turned.normal.x());
  turned.along_min_m = along.dot(Eigen::Vector2d(0.15, 10.0));
  turned.along_max_m = along.dot(Eigen::Vector2d(-0.15, 10.0));
  std::map<int, HeightRange> heights;
  for (double x = -0.14; x < 0.15; x += 0.02) {
    heights.emplace(heightStretchOf(along.dot(Eigen::Vector2d(x, 10.0))), HeightRange{0.0, 0.9});
  }
  turned.heights = heights;
  far.update({turned}, lookingAlongY(0.5f), 2);
  ASSERT_EQ(far.size(), 1u);
  const WallPlane& w = far.wall(0);
  ASSERT_GT(std::abs(w.normal.x()), 0.03) << "the plane turned";
  for (double x : {-0.9, -0.6, -0.4, 0.4, 0.6, 0.9}) {
    const Eigen::Vector2d q(x, 10.0);
    const Eigen::Vector2d on = q - (w.normal.dot(q) - w.offset_m) * w.normal;  // on the turned plane
    auto at = [&](float z) { return Eigen::Vector3f(static_cast<float>(on.x()), static_cast<float>(on.y()), z); };
    EXPECT_EQ(offTheWalls(far, {at(0.5f)}).size(), 0u) << x;
    EXPECT_EQ(offTheWalls(far, {at(1.5f)}).size(), x < 0.0 ? 1u : 0u) << x << ": the counter ends at x = 0";
  }
}

// Walls stored before heights were remembered stay as tall as their extent.
TEST(WallMemory, AWallWithoutHeightsIsARectangle) {
  WallMemory walls = memory();
  RememberedWall stored;
  stored.plane = wallAtY(2.0, -1.0, 1.0);
  walls.restore({stored});
  walls.update({wallWithACounter(2.0, -1.0, 1.0, 1.0, 0.9)}, lookingAlongY(2.0f), 1);
  ASSERT_EQ(walls.size(), 1u);
  EXPECT_TRUE(walls.wall(0).heights.empty());
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(-0.5f, 2.0f, 1.5f)}).size(), 0u);
}

TEST(WallMemory, KeepsAtMostMaxWallsTheOnesFoundLatest) {
  WallMemoryConfig config;
  config.max_walls = 2;
  WallMemory walls = memory(config);
  for (int i = 0; i < 3; ++i) walls.update({wallAtY(2.0 + i, -1.0, 1.0)}, lookingAlongY(0.5f), i + 1);
  ASSERT_EQ(walls.size(), 2u);
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(0, 2.0f, 1)}).size(), 1u) << "the first wall went";
  EXPECT_TRUE(offTheWalls(walls, {Eigen::Vector3f(0, 4.0f, 1)}).empty());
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
  c = {};
  c.behind_bands = -1.0;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c.behind_bands = std::nan("");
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
  EXPECT_EQ(offTheWalls(walls, {Eigen::Vector3f(0, 2.0f, 1)}).size(), 1u);
}

}  // namespace
}  // namespace semmap
