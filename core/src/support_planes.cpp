#include "support_planes.h"

#include <algorithm>
#include <cmath>

#include "geometry_adapters.h"

namespace semmap::support {

std::optional<Polygon2> boxOnPlane(const Frame& frame, const PixelBox& box, double top_z, double max_range_m) {
  const Eigen::Matrix3d R = frame.T_map_camera.topLeftCorner<3, 3>();
  const Eigen::Vector3d eye = frame.T_map_camera.topRightCorner<3, 1>();
  const PinholeIntrinsics& k = frame.intrinsics;
  if (!(eye.z() > top_z)) return std::nullopt;
  std::vector<Point2> corners;
  for (const auto& [u, v] : {std::pair{box.u_min, box.v_min}, std::pair{box.u_max, box.v_min},
                             std::pair{box.u_max, box.v_max}, std::pair{box.u_min, box.v_max}}) {
    const Eigen::Vector3d ray = R * Eigen::Vector3d((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
    if (!(ray.z() < 0.0)) return std::nullopt;
    const Eigen::Vector3d p = eye + ray * ((top_z - eye.z()) / ray.z());
    if ((p - eye).norm() > max_range_m) return std::nullopt;
    corners.push_back({p.x(), p.y()});
  }
  return convexHull(corners);
}

PlaneSamples samplePlane(const Polygon2& quad, const Polygon2& footprint, double top_z, double step_m,
                         const std::function<bool(const Eigen::Vector3f&)>& accept) {
  PlaneSamples out;
  if (quad.empty() || footprint.empty()) return out;
  // The grid spans where both polygons' bounds meet (a box near the horizon
  // meets the plane over metres; the table is smaller).
  const geo::Box qb = geo::envelope(quad), fb = geo::envelope(footprint);
  const Point2 qlo = qb.min_corner(), qhi = qb.max_corner(), flo = fb.min_corner(), fhi = fb.max_corner();
  // On the grid anchored at the quadrilateral's corner, from the first
  // line inside the footprint's bounds.
  auto first = [&](double start, double from) {
    return start + step_m / 2 + std::max(0.0, std::ceil((from - start) / step_m)) * step_m;
  };
  const double hi_x = std::min(qhi.x, fhi.x), hi_y = std::min(qhi.y, fhi.y);
  for (double x = first(qlo.x, flo.x); x < hi_x; x += step_m) {
    for (double y = first(qlo.y, flo.y); y < hi_y; y += step_m) {
      if (!polygonContains(quad, {x, y}) || !polygonContains(footprint, {x, y})) continue;
      ++out.tested;
      const Eigen::Vector3f p(static_cast<float>(x), static_cast<float>(y), static_cast<float>(top_z));
      if (accept(p)) out.accepted.push_back(p);
    }
  }
  return out;
}

}  // namespace semmap::support
