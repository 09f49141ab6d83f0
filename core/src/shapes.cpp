#include "semmap/core/shapes.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace semmap {
namespace {

// The Minkowski sum of a convex polygon and a disc of `radius`, the disc as a
// regular 16-gon whose edges touch the circle (the grown outline is never
// inside the exact one, and at most 2 % outside).
Polygon2 grown(const Polygon2& hull, double radius) {
  // A line or a point stays one: it has no outline to grow.
  if (hull.size() < 3 || !(radius > 0.0)) return hull;
  constexpr int kSides = 16;
  const double step = 2.0 * std::numbers::pi / kSides;
  const double r = radius / std::cos(step / 2.0);
  std::vector<Point2> points;
  points.reserve(hull.size() * kSides);
  for (const Point2& v : hull) {
    for (int k = 0; k < kSides; ++k) {
      const double angle = (k + 0.5) * step;  // edges face the axes: an axis-aligned edge moves by exactly `radius`
      points.push_back({v.x + r * std::cos(angle), v.y + r * std::sin(angle)});
    }
  }
  return convexHull(points);
}

}  // namespace

ObjectShapes computeShapes(const Cloud& points, double footprint_margin_m) {
  ObjectShapes s;
  s.point_count = points.size();
  if (points.empty()) return s;
  std::vector<Point2> xy;
  xy.reserve(points.size());
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double z_min = std::numeric_limits<double>::infinity(), z_max = -z_min;
  for (const Eigen::Vector3f& p : points) {
    xy.push_back({p.x(), p.y()});
    sum += p.cast<double>();
    z_min = std::min(z_min, static_cast<double>(p.z()));
    z_max = std::max(z_max, static_cast<double>(p.z()));
  }
  s.footprint = grown(convexHull(xy), footprint_margin_m);
  s.obb = minAreaRectangle(s.footprint);
  s.centroid_2d = polygonCentroid(s.footprint);
  s.centroid_3d = sum / static_cast<double>(points.size());
  s.z_min_m = z_min;
  s.z_max_m = z_max;
  return s;
}

}  // namespace semmap
