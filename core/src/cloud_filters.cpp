#include "semmap/core/cloud_filters.h"

#include "point_grid.h"

namespace semmap {

Cloud voxelDownsample(const Cloud& points, double leaf_m) { return grid::voxelCentroids(points, leaf_m); }

}  // namespace semmap
