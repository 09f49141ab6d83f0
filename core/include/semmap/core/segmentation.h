// Stage 3: geometric segmentation by Euclidean cluster extraction (connected
// components of "closer than tolerance_m", as PCL's EuclideanClusterExtraction
// computes them, on a hash grid instead of a kd-tree).
#pragma once

#include <vector>

#include "semmap/core/status.h"
#include "semmap/core/types.h"

namespace semmap {

struct ClusterConfig {
  static constexpr double kDefaultToleranceM = 0.03;  // 1.5 voxels at 2 cm: joins diagonal neighbours, not gaps
  static constexpr int kDefaultMinPoints = 25;  // paper: 100 points; see README "Parameters" for the 2 cm equivalent
  static constexpr int kDefaultMaxPoints = 1'000'000;

  double tolerance_m = kDefaultToleranceM;
  int min_points = kDefaultMinPoints;
  int max_points = kDefaultMaxPoints;

  Status validate() const;
};

// Indices into `points`, one vector per cluster, largest cluster first (ties
// by smallest first index), indices ascending inside a cluster.
using Clusters = std::vector<std::vector<int>>;

Clusters findClusters(const Cloud& points, const ClusterConfig& config);

}  // namespace semmap
