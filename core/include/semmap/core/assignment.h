// Stage 4: box-cluster assignment. Each detection gets the cluster with the
// most points inside its box (points are projected back into the image with
// the frame's pose); the cluster's points inside the box (and inside the
// mask, when one is given) become the observation's cloud. Clusters that lie
// mostly inside a box are handed out one-to-one first, ranked by in-box count
// times the share of the box their points span, so an object partly
// hidden behind another gets its own cluster, and further pieces of an object
// seen in parts join it (see assignPool in the .cpp). Support classes
// (LabelPolicy::isSupportClass, e.g. Table) choose among the clusters of the
// support-surface points instead of the object points.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "semmap/core/frame.h"
#include "semmap/core/label_policy.h"
#include "semmap/core/segmentation.h"
#include "semmap/core/status.h"
#include "semmap/core/types.h"

namespace semmap {

struct AssignmentConfig {
  // A cluster that lies mostly outside the box is background seen through
  // it (a cabinet behind a chair); clusters with at least this share of
  // their points inside are preferred. If none qualifies, the paper's rule
  // (most points inside) decides alone.
  static constexpr double kDefaultMinInsideFraction = 0.5;
  static constexpr int kDefaultMinObservationPoints = 10;  // fewer in-box points make no usable shape

  // A further cluster inside the box joins the observation as another piece
  // of the object when its depth range comes within this of the first
  // cluster's (parts of one object lie close along the view ray; background
  // seen through the box lies farther back).
  static constexpr double kDefaultPieceDepthMarginM = 0.25;

  // A cluster that spans this share of the box and lies in front makes the
  // clusters more than background_gap_m behind it background.
  static constexpr double kDefaultMinFrontCoverage = 0.5;
  static constexpr double kDefaultBackgroundGapM = 1.0;  // a wall or shelf behind the object, not its far side

  double min_inside_fraction = kDefaultMinInsideFraction;
  double min_front_coverage = kDefaultMinFrontCoverage;
  double background_gap_m = kDefaultBackgroundGapM;
  int min_observation_points = kDefaultMinObservationPoints;
  double piece_depth_margin_m = kDefaultPieceDepthMarginM;

  Status validate() const;
};

struct Observation {
  std::size_t detection_index = 0;
  std::string label;
  float score = 0.0f;
  Cloud points;  // map frame
  // The points are the box's rays on a support plane (a flat object whose
  // depth cannot be told from the table's), not measured surface points.
  bool on_support_plane = false;
  // Where the points of each cluster they came from end (ascending, the
  // last is points.size()). Empty: the points are one cluster.
  std::vector<std::size_t> cluster_ends;
};

// Candidate points and their clusters, as produced by stages 2 and 3.
struct SegmentedPoints {
  const Cloud* points = nullptr;
  const Clusters* clusters = nullptr;
};

// One observation per detection that found a cluster, in detection order.
std::vector<Observation> assignDetections(const Frame& frame, const SegmentedPoints& objects,
                                          const SegmentedPoints& supports, const LabelPolicy& labels,
                                          const AssignmentConfig& config);

}  // namespace semmap
