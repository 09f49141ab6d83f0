#include "semmap/core/likelihood.h"

#include <algorithm>

#include "semmap/core/label_policy.h"

namespace semmap {

Status LikelihoodConfig::validate() const {
  if (window_size < 1) return Status::InvalidArgument("likelihood: window_size must be >= 1");
  if (!(scale > 0.0)) return Status::InvalidArgument("likelihood: scale must be > 0");
  if (!(delete_below >= 0.0 && delete_below <= 1.0)) {
    return Status::InvalidArgument("likelihood: delete_below must be in [0, 1]");
  }
  if (min_observations < 1 || min_observations > window_size) {
    return Status::InvalidArgument("likelihood: min_observations must be in [1, window_size]");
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

bool ExistenceHistory::shouldDelete(const LikelihoodConfig& config) const {
  return observations() >= config.min_observations && likelihood(config.scale) < config.delete_below;
}

void ExistenceHistory::recount() { hits_ = static_cast<int>(std::count(window_.begin(), window_.end(), true)); }

}  // namespace semmap
