#include "semmap/core/likelihood.h"

#include <algorithm>
#include <cmath>

#include "semmap/core/label_policy.h"

namespace semmap {

namespace {

double logit(double p) { return std::log(p / (1.0 - p)); }

bool openUnit(double p) { return p > 0.0 && p < 1.0; }

}  // namespace

Status LikelihoodConfig::validate() const {
  if (window_size < 1) return Status::InvalidArgument("likelihood: window_size must be >= 1");
  if (!(scale > 0.0)) return Status::InvalidArgument("likelihood: scale must be > 0");
  for (const auto& [name, p] : {std::pair{"detection_probability", detection_probability},
                                {"false_alarm_probability", false_alarm_probability},
                                {"birth_probability", birth_probability},
                                {"confirm_above", confirm_above},
                                {"delete_below", delete_below},
                                {"max_probability", max_probability}}) {
    if (!openUnit(p)) return Status::InvalidArgument(std::string("likelihood: ") + name + " must be in (0, 1)");
  }
  if (!(detection_probability > false_alarm_probability)) {
    return Status::InvalidArgument(
        "likelihood: detection_probability must be above false_alarm_probability, or an observation would be "
        "evidence against the object");
  }
  if (!(delete_below < birth_probability && birth_probability < confirm_above && confirm_above < max_probability)) {
    return Status::InvalidArgument(
        "likelihood: need delete_below < birth_probability < confirm_above < max_probability");
  }
  return Status::Ok();
}

const LikelihoodConfig& ExistenceConfig::forLabel(const std::string& label) const {
  if (per_class.empty()) return defaults;
  const std::string key = LabelPolicy::normalize(label);
  for (const auto& [name, config] : per_class) {
    if (LabelPolicy::normalize(name) == key) return config;
  }
  return defaults;
}

Status ExistenceConfig::validate() const {
  SEMMAP_RETURN_IF_ERROR(defaults.validate());
  for (const auto& [name, config] : per_class) {
    SEMMAP_RETURN_IF_ERROR(config.validate().withContext("class '" + name + "'"));
  }
  return Status::Ok();
}

double existenceLikelihood(int hits, int misses, double scale) {
  const int n = hits + misses;
  if (n <= 0) return 0.0;
  return scale * hits / (1.0 / n + n);
}

void ExistenceHistory::record(bool hit, int window_size) {
  window_.push_back(hit);
  hits_ += hit ? 1 : 0;
  const auto excess = static_cast<std::ptrdiff_t>(window_.size()) - std::max(1, window_size);
  if (excess > 0) {
    hits_ -= static_cast<int>(std::count(window_.begin(), window_.begin() + excess, true));
    window_.erase(window_.begin(), window_.begin() + excess);
  }
}

void ExistenceHistory::recount() { hits_ = static_cast<int>(std::count(window_.begin(), window_.end(), true)); }

ExistenceBelief ExistenceBelief::born(const LikelihoodConfig& config) {
  return ExistenceBelief(logit(config.birth_probability), false);
}

void ExistenceBelief::update(bool hit, const LikelihoodConfig& config) {
  const double pd = config.detection_probability, pf = config.false_alarm_probability;
  log_odds_ += hit ? std::log(pd / pf) : std::log((1.0 - pd) / (1.0 - pf));
  log_odds_ = std::min(log_odds_, logit(config.max_probability));
  if (log_odds_ >= logit(config.confirm_above)) confirmed_ = true;
}

void ExistenceBelief::mergeWith(const ExistenceBelief& other) {
  log_odds_ = std::max(log_odds_, other.log_odds_);
  confirmed_ = confirmed_ || other.confirmed_;
}

double ExistenceBelief::probability() const { return 1.0 / (1.0 + std::exp(-log_odds_)); }

bool ExistenceBelief::shouldDelete(const LikelihoodConfig& config) const {
  return log_odds_ < logit(config.delete_below);
}

}  // namespace semmap
