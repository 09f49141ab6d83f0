// One sensor frame as the engine consumes it: geometry (a depth image or an
// organized cloud), pinhole intrinsics, the camera pose and 2D detections.
//
// A Frame is a plain value owned by the caller; validateFrame() is pure and
// thread-safe. Pixel coordinates: pixel centres at integers, u right, v down.
// Camera frame: x right, y down, z forward (optical).
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "semmap/core/status.h"
#include "semmap/core/types.h"

namespace semmap {

struct PinholeIntrinsics {
  int width = 0;                                  // pixels
  int height = 0;                                 // pixels
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;  // pixels
};

// Depth image, row-major, width x height of the intrinsics. 0 (and, for
// uint16, 65535) or non-finite values mean "no measurement".
struct DepthImage {
  std::variant<std::vector<std::uint16_t>, std::vector<float>> data;  // millimetres | metres
};

// Organized cloud in the camera frame, row-major, width x height of the
// intrinsics; NaN points mean "no measurement".
struct OrganizedCloud {
  Cloud points_camera;
};

// Axis-aligned pixel box, inclusive bounds.
struct PixelBox {
  double u_min = 0.0, v_min = 0.0, u_max = 0.0, v_max = 0.0;
};

struct Detection {
  std::string label;
  float score = 0.0f;  // [0, 1]
  PixelBox box;
  // Optional binary mask, width x height of the image, row-major; non-zero =
  // the object. Empty = no mask (the box alone selects points).
  std::vector<std::uint8_t> mask;
};

struct Frame {
  std::uint64_t sequence = 0;  // per producer, for error messages and ordering
  double timestamp_s = 0.0;
  std::string robot_id;
  PinholeIntrinsics intrinsics;
  Eigen::Matrix4d T_map_camera = Eigen::Matrix4d::Identity();  // must be rigid
  std::variant<DepthImage, OrganizedCloud> geometry;
  std::vector<Detection> detections;
};

// Limits that validation enforces; all inclusive.
struct FrameLimits {
  static constexpr int kDefaultMaxImageSide = 4096;  // px, larger than any RGB-D sensor
  // Max entry of |R^T R - I|: poses stored as text (7-Scenes) are off by ~1e-4.
  static constexpr double kDefaultRigidTolerance = 1e-3;
  static constexpr std::size_t kDefaultMaxDetections = 256;
  static constexpr std::size_t kDefaultMaxLabelLength = 128;
  // Farthest camera position from the map origin: 100 km, beyond any
  // building or campus map, so a pose in the wrong unit or frame is refused
  // instead of mapped as garbage. At most kMaxCoordinateM / 2 (types.h): the
  // grid cells' coordinates stay in range.
  static constexpr double kDefaultMaxCameraDistanceM = 1e5;

  int max_image_side = kDefaultMaxImageSide;
  double rigid_tolerance = kDefaultRigidTolerance;
  std::size_t max_detections = kDefaultMaxDetections;
  std::size_t max_label_length = kDefaultMaxLabelLength;  // detection labels and the robot id, bytes
  double max_camera_distance_m = kDefaultMaxCameraDistanceM;

  Status validate() const;
};

// Checks everything the pipeline relies on; the message names the frame and
// the field, e.g. "frame 17: depth image has 76800 pixels but intrinsics say
// 640x480". A frame that fails must not reach the map.
Status validateFrame(const Frame& frame, const FrameLimits& limits = {});

// Projects map-frame points into a frame's image (pinhole, no distortion).
// Holds a copy of the pose and intrinsics; cheap to build per frame.
class CameraProjection {
 public:
  explicit CameraProjection(const Frame& frame);

  struct Pixel {
    double u = 0.0, v = 0.0;  // pixels, centres at integers
    float depth_m = 0.0f;     // along the optical axis
  };
  // nullopt for points at or behind the camera plane. Inline: the
  // evidence and visibility steps project every point of an object.
  std::optional<Pixel> project(const Eigen::Vector3f& p_map) const {
    const Eigen::Vector3f p = R_camera_map_ * p_map + t_camera_map_;
    if (p.z() <= 0.0f) return std::nullopt;
    return Pixel{k_.fx * p.x() / p.z() + k_.cx, k_.fy * p.y() / p.z() + k_.cy, p.z()};
  }
  const PinholeIntrinsics& intrinsics() const { return k_; }

 private:
  Eigen::Matrix3f R_camera_map_;
  Eigen::Vector3f t_camera_map_;
  PinholeIntrinsics k_;
};

// Whether image point (u, v) (pixels, centres at integers) lies inside the
// detection: inside its box (inclusive bounds, half a pixel of slack) and,
// when the detection has a mask, on a mask pixel.
inline bool detectionCovers(const Detection& detection, double u, double v, const PinholeIntrinsics& intrinsics) {
  // A pixel centre at u covers [u - 0.5, u + 0.5).
  const auto& box = detection.box;
  if (u < box.u_min - 0.5 || u >= box.u_max + 0.5 || v < box.v_min - 0.5 || v >= box.v_max + 0.5) return false;
  if (detection.mask.empty()) return true;
  const long iu = std::lround(u), iv = std::lround(v);
  if (iu < 0 || iv < 0 || iu >= intrinsics.width || iv >= intrinsics.height) return false;
  return detection.mask[static_cast<std::size_t>(iv) * static_cast<std::size_t>(intrinsics.width) +
                        static_cast<std::size_t>(iu)] != 0;
}

// Read-only per-pixel depth (metres along the optical axis) of a validated
// frame, whatever its geometry variant. Returns 0 where there is no
// measurement. Holds a pointer to the frame: the frame must outlive it.
class DepthView {
 public:
  explicit DepthView(const Frame& frame);
  // Inline: back-projection reads every pixel through it.
  float depthAt(int u, int v) const {
    if (u < 0 || v < 0 || u >= width_ || v >= height_) return 0.0f;
    const std::size_t i = static_cast<std::size_t>(v) * static_cast<std::size_t>(width_) + static_cast<std::size_t>(u);
    if (mm_) return fromMillimetres(mm_[i]);
    return fromMetres(m_ ? m_[i] : cloud_[i].z());
  }
  // depthAt(u, v) for every u of row v into out[0 .. width() - 1] (all 0
  // for a row outside the image): one loop per row, which vectorizes.
  void row(int v, float* out) const;
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  // A stored depth in metres, 0 for no measurement: millimetres 0 and 65535,
  // metres that are not finite or not positive. (depthAt and row.)
  static float fromMillimetres(std::uint16_t d) { return (d == 0 || d == 65535) ? 0.0f : static_cast<float>(d) * 0.001f; }
  static float fromMetres(float z) { return (std::isfinite(z) && z > 0.0f) ? z : 0.0f; }

  const std::uint16_t* mm_ = nullptr;
  const float* m_ = nullptr;
  const Eigen::Vector3f* cloud_ = nullptr;
  int width_ = 0, height_ = 0;
};

}  // namespace semmap
