// Stage 8: existence likelihood over a sliding window of observations
// (paper, Sec. III-E): L = a * hits / (1 / (hits + misses) + hits + misses).
// A single hit gives 0.5, thirty hits give 0.999; misses pull it down.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "semmap/core/status.h"

namespace semmap {

struct LikelihoodConfig {
  static constexpr int kDefaultWindowSize = 30;        // paper: last 30 observations
  static constexpr double kDefaultScale = 1.0;         // paper: a = 1
  static constexpr double kDefaultDeleteBelow = 0.25;  // paper: delete when L < 0.25 ...
  static constexpr int kDefaultMinObservations = 10;   // paper: ... after at least 10 observations

  int window_size = kDefaultWindowSize;
  double scale = kDefaultScale;
  double delete_below = kDefaultDeleteBelow;
  int min_observations = kDefaultMinObservations;

  Status validate() const;
};

// The default plus per-class overrides (keys are labels, compared after
// LabelPolicy::normalize).
struct ExistenceConfig {
  LikelihoodConfig defaults;
  std::map<std::string, LikelihoodConfig> per_class;

  const LikelihoodConfig& forLabel(const std::string& label) const;
  Status validate() const;
};

double existenceLikelihood(int hits, int misses, double scale = LikelihoodConfig::kDefaultScale);

// The window of an object's last observations, oldest first.
class ExistenceHistory {
 public:
  ExistenceHistory() = default;
  explicit ExistenceHistory(std::vector<bool> window) : window_(std::move(window)) { recount(); }

  void record(bool hit, int window_size);
  int hits() const { return hits_; }
  int misses() const { return static_cast<int>(window_.size()) - hits_; }
  int observations() const { return static_cast<int>(window_.size()); }
  double likelihood(double scale) const { return existenceLikelihood(hits(), misses(), scale); }
  bool shouldDelete(const LikelihoodConfig& config) const;
  const std::vector<bool>& window() const { return window_; }

 private:
  void recount();
  // true = hit, oldest first. Bits, not a deque: a deque costs every
  // object ~600 bytes of blocks (copied with each change event), and
  // dropping the oldest of a few dozen bits is cheap.
  std::vector<bool> window_;
  int hits_ = 0;
};

}  // namespace semmap
