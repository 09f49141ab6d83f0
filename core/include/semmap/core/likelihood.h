// Stage 8: whether an object exists.
//
// The paper's likelihood over a sliding window of observations (Sec.
// III-E), L = a * hits / (1 / (hits + misses) + hits + misses), is kept as a
// reported figure. Confirming and deleting are decided by a Bayesian
// existence filter instead (ExistenceBelief), as multi-object trackers manage
// tracks: the paper waits for 10 observations before it may delete, so a
// hallucinated box makes an object that stays for ten frames in view, and a
// ratio over a window weighs a miss like a hit although a detector misses far
// more often than it hallucinates the same object twice.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "semmap/core/status.h"

namespace semmap {

struct LikelihoodConfig {
  // The paper's reported likelihood.
  static constexpr int kDefaultWindowSize = 30;  // paper: last 30 observations
  static constexpr double kDefaultScale = 1.0;   // paper: a = 1

  // The existence filter. P(a frame that should see the object observes
  // it | it exists): at most the detector's recall, or misses would weigh
  // too much (on redkitchen the matched objects are observed in 0.97 of
  // the frames that should see them with clean boxes, 0.64 with the heavy
  // noise profile's; docs/MAP_QUALITY.md).
  static constexpr double kDefaultDetectionProbability = 0.5;
  // P(an observation of this class lands on the object | it does not exist):
  // how often a wrong box or a stray cluster repeats at one place. With 0.5
  // above, an object survives while it is observed in more than 27 % of the
  // frames that should see it, close to the paper's L < 0.25 rule.
  static constexpr double kDefaultFalseAlarmProbability = 0.1;
  // Prior of a new object before its first observation (0.56 after it:
  // one box alone is about a coin flip).
  static constexpr double kDefaultBirthProbability = 0.2;
  static constexpr double kDefaultConfirmAbove = 0.95;     // three observations in a row confirm
  static constexpr double kDefaultDeleteBelow = 0.1;       // five misses in a row drop an object seen once
  // Existence is capped here so that a gone object is dropped in bounded
  // time: an object observed in every frame is deleted after 24 misses in a
  // row, as the paper's window deletes one after 23 (30 hits, then misses).
  static constexpr double kDefaultMaxProbability = 0.99999;

  int window_size = kDefaultWindowSize;
  double scale = kDefaultScale;
  double detection_probability = kDefaultDetectionProbability;
  double false_alarm_probability = kDefaultFalseAlarmProbability;
  double birth_probability = kDefaultBirthProbability;
  double confirm_above = kDefaultConfirmAbove;
  double delete_below = kDefaultDeleteBelow;
  double max_probability = kDefaultMaxProbability;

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
  const std::vector<bool>& window() const { return window_; }

 private:
  void recount();
  // true = hit, oldest first. Bits, not a deque: a deque costs every
  // object ~600 bytes of blocks (copied with each change event), and
  // dropping the oldest of a few dozen bits is cheap.
  std::vector<bool> window_;
  int hits_ = 0;
};

// The probability that an object exists, as log-odds updated with every
// frame that should see it (a hit when it was observed, a miss when not),
// and whether it has been confirmed: a tentative object is a hypothesis
// that queries leave out unless asked; once confirmed it stays confirmed
// until it is deleted.
class ExistenceBelief {
 public:
  ExistenceBelief() = default;  // confirmed, probability 0.5
  ExistenceBelief(double log_odds, bool confirmed) : log_odds_(log_odds), confirmed_(confirmed) {}
  // A new object before its first observation: tentative, birth_probability.
  static ExistenceBelief born(const LikelihoodConfig& config);

  void update(bool hit, const LikelihoodConfig& config);
  // Two objects merged into one: the stronger belief, confirmed if either was.
  void mergeWith(const ExistenceBelief& other);
  double probability() const;
  double logOdds() const { return log_odds_; }
  bool confirmed() const { return confirmed_; }
  bool shouldDelete(const LikelihoodConfig& config) const;
  friend bool operator==(const ExistenceBelief&, const ExistenceBelief&) = default;

 private:
  double log_odds_ = 0.0;
  bool confirmed_ = true;
};

}  // namespace semmap
