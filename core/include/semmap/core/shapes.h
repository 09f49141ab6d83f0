// Stage 5: the geometric representations of an object, computed from its
// map-frame points. The set is open: a new representation is one more field
// here and one more line in computeShapes() (plus its serializers).
#pragma once

#include <Eigen/Core>
#include <cstddef>

#include "semmap/core/geometry2d.h"
#include "semmap/core/types.h"

namespace semmap {

struct ObjectShapes {
  Polygon2 footprint;                                     // convex hull of the xy projection (CCW, open)
  OrientedBox2 obb;                                       // minimum-area rectangle around the footprint
  Point2 centroid_2d;                                     // area centroid of the footprint
  Eigen::Vector3d centroid_3d = Eigen::Vector3d::Zero();  // mean of the points
  double z_min_m = 0.0;
  double z_max_m = 0.0;
  std::size_t point_count = 0;
};

// Voxel centroids lie inside the surface they sample, so the convex hull of
// a voxelized cloud is too small all round: by 0.11 leaf for dense samples
// of rectangles of 5-40 cm at any angle and grid offset, 0.21 for discs;
// this is their mean (ComputeShapes.GrownHullOfVoxelCentroidsHasTheSurfacesArea).
// A geometric property of voxelization, not a value tuned on a data set.
inline constexpr double kVoxelHullInsetPerLeaf = 0.16;

// All representations of `points` (map frame). The footprint is their convex
// hull grown by footprint_margin_m (Minkowski sum with a disc; for voxel
// centroids of leaf v, kVoxelHullInsetPerLeaf * v); the OBB and centroid are
// the grown footprint's. Empty input gives empty shapes.
ObjectShapes computeShapes(const Cloud& points, double footprint_margin_m = 0.0);

}  // namespace semmap
