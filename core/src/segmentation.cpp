#include "semmap/core/segmentation.h"

#include <numeric>

#include "point_grid.h"

namespace semmap {

Status ClusterConfig::validate() const {
  if (!(tolerance_m >= kMinCellSizeM)) return Status::InvalidArgument("clustering: tolerance_m must be >= 0.001 m");
  if (min_points < 1 || max_points < min_points) {
    return Status::InvalidArgument("clustering: need 1 <= min_points <= max_points");
  }
  return Status::Ok();
}

Clusters findClusters(const Cloud& points, const ClusterConfig& config) {
  if (static_cast<int>(points.size()) < config.min_points) return {};
  std::vector<int> all(points.size());
  std::iota(all.begin(), all.end(), 0);
  // Connected components on a hash grid of cells of edge tolerance_m: the
  // same clusters as pcl::EuclideanClusterExtraction over a kd-tree (unit
  // test), without building the tree (the tree was most of a frame's time).
  return grid::euclideanClusters(points, all, config.tolerance_m, config.min_points, config.max_points);
}

}  // namespace semmap
