// Whether a mapped object should have been seen in a frame: the test that
// decides if a missing detection counts as a miss. An object counts as
// expected-visible when enough of its points project into the image within
// the sensor's range and the measured depth there is not clearly closer than
// the point (not occluded). Pixels without a depth measurement tell nothing,
// so they count as not visible. Pure; thread-safe.
#pragma once

#include <cmath>
#include <optional>

#include "semmap/core/frame.h"
#include "semmap/core/status.h"
#include "semmap/core/types.h"

namespace semmap {

struct VisibilityConfig {
  static constexpr double kDefaultOcclusionMarginM = 0.10;   // depth noise + object thickness at a few metres
  static constexpr double kDefaultMinVisibleFraction = 0.5;  // a clear majority, so partial views are no miss
  static constexpr int kDefaultMaxSamples = 256;             // points tested per object

  double occlusion_margin_m = kDefaultOcclusionMarginM;
  double min_visible_fraction = kDefaultMinVisibleFraction;
  int max_samples = kDefaultMaxSamples;

  Status validate() const;
};

// The depth range in which the sensor measures (the preprocessing range:
// what the pipeline cannot observe can be no miss).
struct SensorRange {
  double min_m = 0.0;
  double max_m = 0.0;
};

// The depth the frame measured at p's pixel beside p's own depth (both
// along the optical axis); nullopt when p is behind the camera, outside the
// image or its pixel has no measurement. Inline: asked per voxel.
struct DepthAtPoint {
  float measured_m = 0.0f;
  float point_m = 0.0f;
};
inline std::optional<DepthAtPoint> depthAtPoint(const CameraProjection& camera, const DepthView& depth,
                                                const Eigen::Vector3f& p_map) {
  const auto px = camera.project(p_map);
  if (!px) return std::nullopt;
  const int u = static_cast<int>(std::lround(px->u)), v = static_cast<int>(std::lround(px->v));
  const PinholeIntrinsics& k = camera.intrinsics();
  if (u < 0 || v < 0 || u >= k.width || v >= k.height) return std::nullopt;
  const float measured = depth.depthAt(u, v);
  if (!(measured > 0.0f)) return std::nullopt;
  return DepthAtPoint{measured, px->depth_m};
}

// Whether the frame's measured depth at p's pixel agrees with p's depth
// within tolerance_m: the frame sees the surface at p (not hidden, not
// missing, not empty space). Inline: evidence votes ask it per voxel.
inline bool seesSurface(const CameraProjection& camera, const DepthView& depth, const Eigen::Vector3f& p_map,
                        double tolerance_m) {
  const std::optional<DepthAtPoint> d = depthAtPoint(camera, depth, p_map);
  return d && std::abs(d->measured_m - d->point_m) <= tolerance_m;
}

// Fraction in [0, 1] of the (deterministically subsampled) points that the
// frame (its camera and depth) sees.
double visibleFraction(const Cloud& points_map, const CameraProjection& camera, const DepthView& depth,
                       const SensorRange& range, const VisibilityConfig& config);

}  // namespace semmap
