#include "semmap/core/visibility.h"

#include <algorithm>
#include <cmath>

namespace semmap {

Status VisibilityConfig::validate() const {
  if (!(occlusion_margin_m >= 0.0)) return Status::InvalidArgument("visibility: occlusion_margin_m must be >= 0");
  if (!(min_visible_fraction > 0.0 && min_visible_fraction <= 1.0)) {
    return Status::InvalidArgument("visibility: min_visible_fraction must be in (0, 1]");
  }
  if (max_samples < 1) return Status::InvalidArgument("visibility: max_samples must be >= 1");
  return Status::Ok();
}

double visibleFraction(const Cloud& points_map, const CameraProjection& camera, const DepthView& depth,
                       const SensorRange& range, const VisibilityConfig& config) {
  if (points_map.empty()) return 0.0;
  const std::size_t stride = std::max<std::size_t>(1, points_map.size() / static_cast<std::size_t>(config.max_samples));
  std::size_t tested = 0, seen = 0;
  for (std::size_t i = 0; i < points_map.size(); i += stride) {
    ++tested;
    const std::optional<DepthAtPoint> d = depthAtPoint(camera, depth, points_map[i]);
    if (!d || d->point_m < range.min_m || d->point_m > range.max_m) continue;  // not measured there: unknown
    if (d->measured_m < d->point_m - config.occlusion_margin_m) continue;      // something in front: occluded
    ++seen;
  }
  return tested ? static_cast<double>(seen) / static_cast<double>(tested) : 0.0;
}

}  // namespace semmap
