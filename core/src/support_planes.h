// Geometry on a support surface's plane (a table top, z = top_z in the map
// frame) for objects too flat to segment from depth: where a detection box's
// rays meet the plane, and which points of the plane a frame sees.
// Pure functions; thread-safe.
#pragma once

#include <functional>
#include <optional>

#include "semmap/core/frame.h"
#include "semmap/core/geometry2d.h"
#include "semmap/core/types.h"

namespace semmap::support {

// The quadrilateral (map xy, convex) where the rays through the box's
// corners meet the plane; nullopt when a corner's ray misses it (the camera
// at or below the plane, a ray at or above the horizon) or meets it beyond
// max_range_m.
std::optional<Polygon2> boxOnPlane(const Frame& frame, const PixelBox& box, double top_z, double max_range_m);

struct PlaneSamples {
  Cloud accepted;          // on the plane, accepted by the predicate
  std::size_t tested = 0;  // inside both polygons
};
// The plane's points on a grid of `step_m` inside both `quad` and
// `footprint`, each given to `accept`.
PlaneSamples samplePlane(const Polygon2& quad, const Polygon2& footprint, double top_z, double step_m,
                         const std::function<bool(const Eigen::Vector3f&)>& accept);

}  // namespace semmap::support
