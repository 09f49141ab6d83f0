// Point cloud filters shared by several stages.
#pragma once

#include "semmap/core/types.h"

namespace semmap {

// One point per occupied voxel (the centroid of its points), in a
// deterministic order. leaf_m > 0. The same voxels and centroids as PCL's
// VoxelGrid, computed with a hash over voxel coordinates instead of sorting
// every point (point_grid.h).
Cloud voxelDownsample(const Cloud& points, double leaf_m);

}  // namespace semmap
