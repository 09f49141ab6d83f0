// Frame validation and DepthView: every bad input is rejected with a message
// that names the problem; every geometry variant reads back the same depth.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "semmap/core/frame.h"
#include "synthetic_scene.h"

namespace semmap {
namespace {

using ::testing::HasSubstr;
namespace ts = test_support;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// A small valid frame: 4x3 pixels, depth in metres, one detection.
Frame goodFrame() {
  Frame f;
  f.sequence = 17;
  f.intrinsics = {4, 3, 2.0, 2.0, 1.5, 1.0};
  f.geometry = DepthImage{std::vector<float>(12, 1.5f)};
  Detection d;
  d.label = "Chair";
  d.score = 0.8f;
  d.box = {0.0, 0.0, 3.0, 2.0};
  f.detections.push_back(d);
  return f;
}

void expectRejected(const Frame& f, const std::string& message_part) {
  const Status s = validateFrame(f);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << s;
  EXPECT_THAT(s.message(), HasSubstr("frame 17")) << "the message names the frame";
  EXPECT_THAT(s.message(), HasSubstr(message_part));
}

TEST(ValidateFrame, AcceptsAGoodFrame) { EXPECT_TRUE(validateFrame(goodFrame()).ok()); }

TEST(ValidateFrame, AcceptsARenderedFrameOfEveryGeometryKind) {
  ts::SyntheticScene scene;
  scene.setFloor({-5, -5}, {5, 5});
  const Eigen::Matrix4d T = ts::lookAt({0, 0, 1.2}, {2, 0, 0});
  for (auto kind :
       {ts::GeometryKind::kDepthMillimetres, ts::GeometryKind::kDepthMetres, ts::GeometryKind::kOrganizedCloud}) {
    EXPECT_TRUE(validateFrame(ts::makeFrame(scene, T, {}, 1, kind)).ok());
  }
}

TEST(ValidateFrame, RejectsDepthSizeMismatch) {
  Frame f = goodFrame();
  f.geometry = DepthImage{std::vector<std::uint16_t>(11, 1000)};
  expectRejected(f, "depth image has 11 pixels but intrinsics say 4x3");
}

TEST(ValidateFrame, RejectsOrganizedCloudSizeMismatch) {
  Frame f = goodFrame();
  f.geometry = OrganizedCloud{Cloud(13, Eigen::Vector3f(0, 0, 1))};
  expectRejected(f, "organized cloud has 13 pixels but intrinsics say 4x3");
}

TEST(ValidateFrame, RejectsNonPositiveImageSize) {
  Frame f = goodFrame();
  f.intrinsics.width = 0;
  expectRejected(f, "intrinsics size 0x3");
}

TEST(ValidateFrame, RejectsNonPositiveFocalLength) {
  Frame f = goodFrame();
  f.intrinsics.fx = 0.0;
  expectRejected(f, "fx, fy must be finite and > 0");
}

TEST(ValidateFrame, RejectsNaNPose) {
  Frame f = goodFrame();
  f.T_map_camera(0, 3) = std::numeric_limits<double>::quiet_NaN();
  expectRejected(f, "T_map_camera contains NaN");
}

TEST(ValidateFrame, RejectsATimestampThatIsNoTime) {
  for (const double t : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                         -std::numeric_limits<double>::infinity()}) {
    Frame f = goodFrame();
    f.timestamp_s = t;
    expectRejected(f, "timestamp_s must be finite");
  }
  Frame zero = goodFrame();
  zero.timestamp_s = 0.0;  // replays of data sets start at 0
  EXPECT_TRUE(validateFrame(zero).ok());
}

TEST(ValidateFrame, RejectsNonRigidRotation) {
  Frame f = goodFrame();
  f.T_map_camera(0, 0) = 2.0;  // a scale, not a rotation
  expectRejected(f, "not rigid");
}

TEST(ValidateFrame, RejectsReflection) {
  Frame f = goodFrame();
  f.T_map_camera(2, 2) = -1.0;  // orthogonal but det = -1
  expectRejected(f, "not rigid");
}

// A pose in millimetres or in another frame (GPS, a world frame far from
// the map) puts the camera implausibly far away: refused with the limit's
// name, not mapped with grid coordinates out of range.
TEST(ValidateFrame, RejectsACameraFartherFromTheMapOriginThanTheLimit) {
  Frame f = goodFrame();
  f.T_map_camera(0, 3) = 0.6 * FrameLimits::kDefaultMaxCameraDistanceM;
  f.T_map_camera(1, 3) = 0.6 * FrameLimits::kDefaultMaxCameraDistanceM;  // 0.85 of it away: accepted
  EXPECT_TRUE(validateFrame(f).ok());
  f.T_map_camera(2, 3) = 0.6 * FrameLimits::kDefaultMaxCameraDistanceM;  // 1.04 of it
  expectRejected(f, "mapper.limits.max_camera_distance_m");
  FrameLimits limits;
  limits.max_camera_distance_m = 10.0;
  f = goodFrame();
  f.T_map_camera(0, 3) = 12.0;
  EXPECT_EQ(validateFrame(f, limits).code(), StatusCode::kInvalidArgument);
  limits.max_camera_distance_m = 0.0;
  EXPECT_EQ(limits.validate().code(), StatusCode::kInvalidArgument);
  limits.max_camera_distance_m = kMaxCoordinateM / 2;  // grid cells of 1 mm still fit int32
  EXPECT_TRUE(limits.validate().ok());
  limits.max_camera_distance_m = kMaxCoordinateM;
  EXPECT_EQ(limits.validate().code(), StatusCode::kInvalidArgument);
}

TEST(ValidateFrame, RejectsBadLastRow) {
  Frame f = goodFrame();
  f.T_map_camera(3, 0) = 0.5;
  expectRejected(f, "last row");
}

TEST(ValidateFrame, RejectsBoxOutsideImage) {
  Frame f = goodFrame();
  f.detections[0].box = {0.0, 0.0, 10.0, 2.0};
  expectRejected(f, "is outside the 4x3 image");
}

TEST(ValidateFrame, AcceptsBoxOnThePixelEdges) {
  Frame f = goodFrame();
  f.detections[0].box = {-0.5, -0.5, 3.5, 2.5};  // the outer edges of the corner pixels
  EXPECT_TRUE(validateFrame(f).ok());
}

TEST(ValidateFrame, RejectsInvertedBox) {
  Frame f = goodFrame();
  f.detections[0].box = {2.0, 0.0, 1.0, 2.0};
  expectRejected(f, "box min exceeds max");
}

TEST(ValidateFrame, RejectsRobotIdLongerThanTheLabelLimit) {
  Frame f = goodFrame();
  f.robot_id = std::string(FrameLimits::kDefaultMaxLabelLength, 'r');
  EXPECT_TRUE(validateFrame(f).ok()) << "the limit itself is allowed";
  f.robot_id += 'r';
  expectRejected(f, "robot_id is longer than 128 bytes");
}

TEST(ValidateFrame, RejectsEmptyLabel) {
  Frame f = goodFrame();
  f.detections[0].label = "";
  expectRejected(f, "detection 0: label is empty");
}

TEST(ValidateFrame, RejectsScoreOutsideUnitInterval) {
  for (float score : {-0.1f, 1.5f, kNaN}) {
    Frame f = goodFrame();
    f.detections[0].score = score;
    expectRejected(f, "score must be in [0, 1]");
  }
}

TEST(ValidateFrame, RejectsMaskOfWrongSize) {
  Frame f = goodFrame();
  f.detections[0].mask.assign(5, 1);
  expectRejected(f, "mask has 5 pixels but the image is 4x3");
}

TEST(ValidateFrame, AcceptsMaskOfImageSize) {
  Frame f = goodFrame();
  f.detections[0].mask.assign(12, 1);
  EXPECT_TRUE(validateFrame(f).ok());
}

TEST(ValidateFrame, RejectsTooManyDetections) {
  Frame f = goodFrame();
  FrameLimits limits;
  limits.max_detections = 2;
  f.detections.assign(3, f.detections[0]);
  const Status s = validateFrame(f, limits);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("3 detections exceed the limit of 2"));
}

// DepthView::row gives every row's depthAt values, as back-projection reads them.
void expectRowsEqualPixels(const DepthView& view) {
  std::vector<float> row(static_cast<std::size_t>(view.width()), -1.0f);
  for (int v = 0; v < view.height(); ++v) {
    view.row(v, row.data());
    for (int u = 0; u < view.width(); ++u) {
      EXPECT_EQ(row[static_cast<std::size_t>(u)], view.depthAt(u, v)) << "u = " << u << ", v = " << v;
    }
  }
}

TEST(DepthView, MillimetresWithZeroAnd65535AsNoMeasurement) {
  Frame f = goodFrame();
  std::vector<std::uint16_t> mm(12, 1234);
  mm[1] = 0;
  mm[2] = 65535;
  mm[4 + 3] = 65534;  // (u=3, v=1): the largest valid value
  f.geometry = DepthImage{mm};
  ASSERT_TRUE(validateFrame(f).ok());
  const DepthView view(f);
  EXPECT_EQ(view.width(), 4);
  EXPECT_EQ(view.height(), 3);
  EXPECT_FLOAT_EQ(view.depthAt(0, 0), 1.234f);
  EXPECT_EQ(view.depthAt(1, 0), 0.0f);
  EXPECT_EQ(view.depthAt(2, 0), 0.0f);
  EXPECT_NEAR(view.depthAt(3, 1), 65.534f, 1e-4f);
  expectRowsEqualPixels(view);
}

TEST(DepthView, MetresWithNonFiniteAndNonPositiveAsNoMeasurement) {
  Frame f = goodFrame();
  std::vector<float> m(12, 2.5f);
  m[1] = kNaN;
  m[2] = std::numeric_limits<float>::infinity();
  m[3] = -1.0f;
  m[4] = 0.0f;
  f.geometry = DepthImage{m};
  const DepthView view(f);
  EXPECT_FLOAT_EQ(view.depthAt(0, 0), 2.5f);
  for (int u = 1; u < 4; ++u) EXPECT_EQ(view.depthAt(u, 0), 0.0f) << "u = " << u;
  EXPECT_EQ(view.depthAt(0, 1), 0.0f);
  expectRowsEqualPixels(view);
}

TEST(DepthView, OrganizedCloudGivesTheOpticalZ) {
  Frame f = goodFrame();
  Cloud cloud(12, Eigen::Vector3f(0.3f, -0.2f, 1.75f));
  cloud[5] = Eigen::Vector3f(kNaN, kNaN, kNaN);  // (u=1, v=1)
  f.geometry = OrganizedCloud{cloud};
  const DepthView view(f);
  EXPECT_FLOAT_EQ(view.depthAt(0, 0), 1.75f);
  EXPECT_EQ(view.depthAt(1, 1), 0.0f);
  expectRowsEqualPixels(view);
}

TEST(DepthView, OutsideTheImageIsNoMeasurement) {
  const Frame f = goodFrame();
  const DepthView view(f);
  EXPECT_EQ(view.depthAt(-1, 0), 0.0f);
  EXPECT_EQ(view.depthAt(4, 0), 0.0f);
  EXPECT_EQ(view.depthAt(0, 3), 0.0f);
  for (const int v : {-1, 3}) {
    std::vector<float> row(4, -1.0f);
    view.row(v, row.data());
    EXPECT_EQ(row, std::vector<float>(4, 0.0f)) << "row " << v;
  }
}

TEST(DepthView, RenderedMillimetresMetresAndCloudAgree) {
  ts::SyntheticScene scene;
  scene.setFloor({-5, -5}, {5, 5}).addBox(ts::boxOnFloor(2.0, 0.0, {0.4, 0.4, 0.5}));
  const Eigen::Matrix4d T = ts::lookAt({0, 0, 1.2}, {2, 0, 0.25});
  const Frame mm = ts::makeFrame(scene, T, {}, 1, ts::GeometryKind::kDepthMillimetres);
  const Frame m = ts::makeFrame(scene, T, {}, 1, ts::GeometryKind::kDepthMetres);
  const Frame cloud = ts::makeFrame(scene, T, {}, 1, ts::GeometryKind::kOrganizedCloud);
  const DepthView vmm(mm), vm(m), vcloud(cloud);
  // The centre pixel looks at the box's front face, 1.8 m ahead along x.
  EXPECT_GT(vm.depthAt(160, 120), 1.0f);
  for (int v = 0; v < 240; v += 7) {
    for (int u = 0; u < 320; u += 7) {
      EXPECT_NEAR(vmm.depthAt(u, v), vm.depthAt(u, v), 0.0006f);
      EXPECT_NEAR(vcloud.depthAt(u, v), vm.depthAt(u, v), 1e-5f);
    }
  }
}

}  // namespace
}  // namespace semmap
