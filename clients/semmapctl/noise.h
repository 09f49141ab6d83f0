// A noisy detector made from clean detections, to test how the mapper holds
// up when boxes are dropped, jittered, confused with similar classes and
// hallucinated. Deterministic for a given seed.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "semmap/core/frame.h"
#include "semmap/core/status.h"

namespace semmap::tools {

// The label pairs a detector swaps: label -> the label it is taken for.
using Confusions = std::map<std::string, std::string>;

// Pairs an image detector mixes up; some associate (Chair/Couch), some do
// not (Book/Box), so both kinds of confusion are exercised.
const Confusions& similarLooking();
// The confusable classes of the "heavy" profile (issue 26): Mug/Coffee cup,
// Table/Desk, Chair/Stool, Television/Computer monitor, both ways.
const Confusions& confusableClasses();

struct DetectorNoise {
  double drop_probability = 0.2;          // each box is missed
  double jitter_px = 8.0;                 // std. dev. of each box edge, pixels
  double confuse_probability = 0.1;       // label replaced by its entry in `confusions`
  Confusions confusions = similarLooking();
  double hallucinations_per_frame = 0.1;  // mean (Poisson) number of boxes on nothing in particular
  // A hallucination's width and height, each drawn in [min, max] pixels,
  // uniformly or (log_uniform_size) uniformly in log size.
  double hallucination_min_px = 20.0;
  double hallucination_max_px = 150.0;
  bool log_uniform_size = false;
  // Hallucination scores: false: in [0.5, 0.7]; true: in the range of the
  // clean boxes' scores, so that no score threshold can remove them.
  bool scores_like_true_boxes = false;
  // Miss bursts: each object (boxes of one label followed from frame to
  // frame by overlap) vanishes for burst_frames frames in a row, a burst
  // starting with this probability in every frame it is detected.
  double burst_start_probability = 0.0;
  int burst_frames = 20;
  std::uint64_t seed = 1;

  // The named profiles: "default" (these fields' defaults) and "heavy"
  // (issue 26: drop 40 %, 15 px jitter, 10 % swaps of confusable classes,
  // 1 hallucination a frame log-uniform 24-320 px scored like true boxes,
  // bursts of 20 missed frames starting with probability 1/150).
  static StatusOr<DetectorNoise> profile(const std::string& name);
  Status validate() const;
};

std::map<int, std::vector<Detection>> addDetectorNoise(const std::map<int, std::vector<Detection>>& clean,
                                                       const PinholeIntrinsics& image, const DetectorNoise& noise);

// Writes detections in the .jsonl format readDetections() reads.
Status writeDetections(const std::string& path, const std::map<int, std::vector<Detection>>& detections);

}  // namespace semmap::tools
