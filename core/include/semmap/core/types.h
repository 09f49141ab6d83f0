// Basic value types shared by every stage of the engine.
// Units: metres, radians; points are in the map frame (z up, floor near z = 0)
// unless a name says otherwise.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <vector>

namespace semmap {

// Identifies one object within one map. Never reused within a map.
struct ObjectId {
  std::uint64_t value = 0;
  friend auto operator<=>(const ObjectId&, const ObjectId&) = default;
};

// A point cloud: plain xyz points in metres. Eigen::Vector3f is 12 bytes and
// has no alignment requirement, so a std::vector of it is safe and compact.
using Cloud = std::vector<Eigen::Vector3f>;

// The engine's grids (voxels, cluster, piece and statistic cells) index cells
// by int32 coordinates: cells of at least kMinCellSizeM within kMaxCoordinateM
// of the map origin stay in range (2e6 m / 1 mm = 2e9 < 2^31). The configs'
// cell sizes, the camera's distance from the origin and the sensor range are
// validated against them (a camera at most half of it from the origin, depths
// at most the other half), and back-projection drops the points beyond it
// (extreme intrinsics spread a row wider than its depth).
inline constexpr double kMinCellSizeM = 0.001;
inline constexpr double kMaxCoordinateM = 2e6;

// A point of the map's xy plane, metres.
struct Point2 {
  double x = 0.0;
  double y = 0.0;
  friend bool operator==(const Point2&, const Point2&) = default;
};

// A simple polygon in the xy plane: counter-clockwise, not closed (the first
// vertex is not repeated).
using Polygon2 = std::vector<Point2>;

}  // namespace semmap

template <>
struct std::hash<semmap::ObjectId> {
  std::size_t operator()(const semmap::ObjectId& id) const noexcept { return std::hash<std::uint64_t>()(id.value); }
};
