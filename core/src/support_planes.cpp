#include "support_planes.h"

#include <algorithm>
#include <cmath>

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
  auto bounds = [](const Polygon2& p) {
    std::pair<Point2, Point2> b{p.front(), p.front()};
    for (const Point2& c : p) {
      b.first = {std::min(b.first.x, c.x), std::min(b.first.y, c.y)};
      b.second = {std::max(b.second.x, c.x), std::max(b.second.y, c.y)};
    }
    return b;
  };
  const auto [qlo, qhi] = bounds(quad);
  const auto [flo, fhi] = bounds(footprint);
  // On the grid anchored at the quadrilateral's corner, from the first
  // line inside the footprint's bounds.
  auto first = [&](double q, double f) { return q + step_m / 2 + std::max(0.0, std::ceil((f - q) / step_m)) * step_m; };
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
