// Stage 7: refinement. An object merged more than K times is re-clustered so
// that wrong merges are undone: the biggest part stays the object and every
// other part above the minimum size that the frame shows apart becomes a new
// object of the same class (the paper splits every part; its reference code
// only discards them). A part is shown apart when the frame sees it outside
// the box that observed the object; one the box holds is the same object to
// the detector (a screen whose glossy middle has no depth), and one the frame
// does not see gives no evidence: both stay (Mapper's refine()).
//
// A part is a group of clusters whose footprints overlap: two chairs side by
// side are two parts, while a chair seen as seat and backrest top (two
// clusters, one above the other) is one. Splitting the latter would only be
// undone by the next observation, which overlaps both.
#pragma once

#include <vector>

#include "semmap/core/segmentation.h"
#include "semmap/core/status.h"
#include "semmap/core/types.h"

namespace semmap {

struct RefinementConfig {
  static constexpr int kDefaultMaxMerges = 5;  // issue #2 / paper: K = 5

  bool enabled = true;
  int max_merges = kDefaultMaxMerges;  // re-cluster once an object has been merged more often
  ClusterConfig clustering;            // how its points are re-clustered

  Status validate() const;
};

// The parts of an object's points (indices into `points`, ascending), biggest
// first; only clusters of at least clustering.min_points take part. Empty if
// no cluster is large enough.
std::vector<std::vector<int>> separateParts(const Cloud& points, const ClusterConfig& clustering);

}  // namespace semmap
