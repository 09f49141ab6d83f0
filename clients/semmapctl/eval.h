// The paper's evaluation (Dengler et al., Sec. IV), scored as the paper's
// own code scored it: ground-truth footprints are matched one-to-one to map
// objects of the same label (after the label policy's association groups),
// greedily by decreasing IoU over every pair with IoU > 0. The headline
// means (mean and std of IoU, Hausdorff and centre-of-mass distance, for
// the polygon footprints and their oriented boxes) are over all matched
// pairs; a match with IoU > 0.5 is a true positive, and the same means over
// the true positives only are reported beside them (`*_tp`).
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "semmap/storage/geojson.h"
#include "semmap/core/label_policy.h"
#include "semmap/core/status.h"

namespace semmap::tools {

struct GroundTruthObject {
  std::string id;
  std::string label;
  Polygon2 footprint;
  bool difficult = false;
};

// Reads the "objects" of a ground_truth.json (shared/data/redkitchen format).
StatusOr<std::vector<GroundTruthObject>> readGroundTruth(const std::string& path);

struct EvalConfig {
  static constexpr double kDefaultMatchIou = 0.5;  // paper: a true positive has IoU > 0.5
  static constexpr double kDefaultPairIou = 0.0;   // paper's code: every same-label pair with IoU > 0 is scored
  double match_iou = kDefaultMatchIou;
  double pair_iou = kDefaultPairIou;
};

struct MeanStd {
  double mean = 0.0;
  double std = 0.0;  // population standard deviation
};

struct ShapeScores {
  MeanStd iou, hausdorff_m, com_m;
};

struct EvalMatch {
  std::string gt_id, map_id, label;
  bool tp = false;  // polygon IoU > match_iou
  double polygon_iou = 0.0, polygon_hausdorff_m = 0.0, polygon_com_m = 0.0;
  double obb_iou = 0.0, obb_hausdorff_m = 0.0, obb_com_m = 0.0;
};

struct EvalResult {
  int gt = 0, tp = 0, fp = 0;
  ShapeScores polygon, obb;            // over all matched pairs: the headline
  ShapeScores polygon_tp, obb_tp;      // over the true positives only
  std::vector<EvalMatch> matches;      // every matched pair, by ground-truth order
  std::vector<std::string> missed_gt;  // ground-truth ids without a true positive
};

EvalResult evaluate(const std::vector<GroundTruthObject>& gt, const std::vector<storage::MapFeature>& map,
                    const LabelPolicy& labels, const EvalConfig& config = {});

// {"gt", "tp", "fp", "pairs", "polygon": {"iou": {"mean", "std"}, "hausdorff_m": ..., "com_m": ...},
//  "obb": {...}, "polygon_tp": {...}, "obb_tp": {...}, "matches": [...], "missed": [...]}
nlohmann::json evalToJson(const EvalResult& result);
std::string evalToTable(const EvalResult& result);

}  // namespace semmap::tools
