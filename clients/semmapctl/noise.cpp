#include "noise.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

namespace semmap::tools {

const Confusions& similarLooking() {
  static const Confusions kSimilar = {{"Chair", "Couch"},
                                      {"Couch", "Chair"},
                                      {"Mug", "Coffee cup"},
                                      {"Coffee cup", "Mug"},
                                      {"Television", "Computer monitor"},
                                      {"Computer monitor", "Television"},
                                      {"Book", "Box"},
                                      {"Box", "Book"},
                                      {"Remote control", "Computer keyboard"},
                                      {"Computer keyboard", "Remote control"},
                                      {"Table", "Desk"},
                                      {"Desk", "Table"},
                                      {"Sink", "Bathtub"}};
  return kSimilar;
}

const Confusions& confusableClasses() {
  static const Confusions kConfusable = {{"Mug", "Coffee cup"},       {"Coffee cup", "Mug"},
                                         {"Table", "Desk"},           {"Desk", "Table"},
                                         {"Chair", "Stool"},          {"Stool", "Chair"},
                                         {"Television", "Computer monitor"}, {"Computer monitor", "Television"}};
  return kConfusable;
}

StatusOr<DetectorNoise> DetectorNoise::profile(const std::string& name) {
  DetectorNoise noise;
  if (name == "default") return noise;
  if (name != "heavy") return Status::InvalidArgument("noise: unknown profile '" + name + "' (default, heavy)");
  noise.drop_probability = 0.4;
  noise.jitter_px = 15.0;
  noise.confuse_probability = 0.1;
  noise.confusions = confusableClasses();
  noise.hallucinations_per_frame = 1.0;
  noise.hallucination_min_px = 24.0;
  noise.hallucination_max_px = 320.0;
  noise.log_uniform_size = true;
  noise.scores_like_true_boxes = true;
  noise.burst_start_probability = 1.0 / 150.0;
  noise.burst_frames = 20;
  return noise;
}

Status DetectorNoise::validate() const {
  auto probability = [](double p) { return p >= 0.0 && p <= 1.0; };
  if (!probability(drop_probability) || !probability(confuse_probability) || !probability(burst_start_probability)) {
    return Status::InvalidArgument("noise: probabilities must be in [0, 1]");
  }
  if (!(jitter_px >= 0.0) || !(hallucinations_per_frame >= 0.0)) {
    return Status::InvalidArgument("noise: jitter and hallucination rate must be >= 0");
  }
  if (!(hallucination_min_px >= 1.0) || !(hallucination_max_px >= hallucination_min_px)) {
    return Status::InvalidArgument("noise: hallucination sizes need 1 <= min <= max pixels");
  }
  if (burst_frames < 1) return Status::InvalidArgument("noise: burst_frames must be >= 1");
  return Status::Ok();
}

namespace {

double boxIou(const PixelBox& a, const PixelBox& b) {
  const double w = std::min(a.u_max, b.u_max) - std::max(a.u_min, b.u_min);
  const double h = std::min(a.v_max, b.v_max) - std::max(a.v_min, b.v_min);
  if (w <= 0.0 || h <= 0.0) return 0.0;
  const double area = [](const PixelBox& x) { return (x.u_max - x.u_min) * (x.v_max - x.v_min); }(a) +
                      (b.u_max - b.u_min) * (b.v_max - b.v_min);
  return w * h / (area - w * h);
}

// Follows each object's clean boxes from frame to frame (same label, the
// best-overlapping box of a recent frame), so that a miss burst hides one
// object, not one label.
class BurstTracker {
 public:
  static constexpr double kMinIou = 0.2;   // boxes of one object two frames apart overlap well more
  static constexpr int kMaxGapFrames = 10;  // a track not continued for this long ends

  explicit BurstTracker(const DetectorNoise& noise) : noise_(noise) {}

  // For each of the frame's clean boxes (ordinal: the frame's position in
  // the sequence): whether it falls in its object's miss burst.
  std::vector<bool> hidden(const std::vector<Detection>& boxes, int ordinal, std::mt19937_64& rng) {
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    std::vector<bool> out(boxes.size(), false);
    std::vector<bool> claimed(tracks_.size(), false);
    for (std::size_t i = 0; i < boxes.size(); ++i) {
      Track& t = tracks_[continued(boxes[i], ordinal, claimed)];
      t.box = boxes[i].box;
      t.last_frame = ordinal;
      if (ordinal >= t.hidden_until && unit(rng) < noise_.burst_start_probability) {
        t.hidden_until = ordinal + noise_.burst_frames;
      }
      out[i] = ordinal < t.hidden_until;
    }
    return out;
  }

 private:
  struct Track {
    std::string label;
    PixelBox box;
    int last_frame = 0;
    int hidden_until = 0;  // ordinal of the first frame after the burst
  };

  // The index of the track the box continues (a new one if none).
  std::size_t continued(const Detection& d, int ordinal, std::vector<bool>& claimed) {
    std::size_t best = tracks_.size();
    double best_iou = kMinIou;
    for (std::size_t t = 0; t < tracks_.size(); ++t) {
      if (claimed[t] || tracks_[t].label != d.label || ordinal - tracks_[t].last_frame > kMaxGapFrames) continue;
      const double iou = boxIou(tracks_[t].box, d.box);
      if (iou > best_iou) {
        best_iou = iou;
        best = t;
      }
    }
    if (best == tracks_.size()) {
      tracks_.push_back({d.label, d.box, ordinal, 0});
      claimed.push_back(false);
    }
    claimed[best] = true;
    return best;
  }

  const DetectorNoise& noise_;
  std::vector<Track> tracks_;
};

struct SceneStats {
  std::vector<std::string> labels;  // every label seen, sorted
  double min_score = 0.5, max_score = 0.7;  // of the clean boxes, or the earlier profile's range
};

SceneStats sceneStats(const std::map<int, std::vector<Detection>>& clean, bool scores_like_true_boxes) {
  SceneStats s;
  bool any = false;
  for (const auto& [frame, list] : clean) {
    for (const Detection& d : list) {
      if (std::find(s.labels.begin(), s.labels.end(), d.label) == s.labels.end()) s.labels.push_back(d.label);
      if (!scores_like_true_boxes) continue;
      const double score = d.score;
      s.min_score = any ? std::min(s.min_score, score) : score;
      s.max_score = any ? std::max(s.max_score, score) : score;
      any = true;
    }
  }
  std::sort(s.labels.begin(), s.labels.end());
  return s;
}

Detection hallucination(const DetectorNoise& noise, const SceneStats& scene, double u_max, double v_max,
                        std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  Detection h;
  h.label = scene.labels[static_cast<std::size_t>(unit(rng) * scene.labels.size()) % scene.labels.size()];
  h.score = static_cast<float>(scene.min_score + (scene.max_score - scene.min_score) * unit(rng));
  auto size = [&](double limit) {
    const double lo = noise.hallucination_min_px, hi = noise.hallucination_max_px;
    const double s = noise.log_uniform_size ? lo * std::pow(hi / lo, unit(rng)) : lo + (hi - lo) * unit(rng);
    return std::min(s, limit);
  };
  const double w = size(u_max), ht = size(v_max);
  if (noise.log_uniform_size) {  // uniform centre, the box clipped to the image
    const double cu = unit(rng) * u_max, cv = unit(rng) * v_max;
    h.box = {std::max(0.0, cu - w / 2), std::max(0.0, cv - ht / 2), std::min(u_max, cu + w / 2),
             std::min(v_max, cv + ht / 2)};
  } else {  // the earlier profile: a corner uniform over where the box fits
    h.box.u_min = unit(rng) * (u_max - w);
    h.box.v_min = unit(rng) * (v_max - ht);
    h.box.u_max = h.box.u_min + w;
    h.box.v_max = h.box.v_min + ht;
  }
  return h;
}

}  // namespace

std::map<int, std::vector<Detection>> addDetectorNoise(const std::map<int, std::vector<Detection>>& clean,
                                                       const PinholeIntrinsics& image, const DetectorNoise& noise) {
  std::mt19937_64 rng(noise.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> jitter(0.0, noise.jitter_px > 0.0 ? noise.jitter_px : 1.0);
  std::poisson_distribution<int> hallucinations(noise.hallucinations_per_frame > 0.0 ? noise.hallucinations_per_frame
                                                                                     : 1.0);
  const double u_max = image.width - 1.0, v_max = image.height - 1.0;
  const SceneStats scene = sceneStats(clean, noise.scores_like_true_boxes);
  BurstTracker bursts(noise);

  std::map<int, std::vector<Detection>> out;
  int ordinal = 0;
  for (const auto& [frame, list] : clean) {
    std::vector<Detection>& noisy = out[frame];
    const std::vector<bool> hidden = noise.burst_start_probability > 0.0 ? bursts.hidden(list, ordinal, rng)
                                                                         : std::vector<bool>(list.size(), false);
    ++ordinal;
    for (std::size_t i = 0; i < list.size(); ++i) {
      Detection d = list[i];
      if (unit(rng) < noise.drop_probability || hidden[i]) continue;
      if (noise.jitter_px > 0.0) {
        d.box.u_min = std::clamp(d.box.u_min + jitter(rng), 0.0, u_max);
        d.box.v_min = std::clamp(d.box.v_min + jitter(rng), 0.0, v_max);
        d.box.u_max = std::clamp(d.box.u_max + jitter(rng), d.box.u_min, u_max);
        d.box.v_max = std::clamp(d.box.v_max + jitter(rng), d.box.v_min, v_max);
      }
      if (unit(rng) < noise.confuse_probability) {
        const auto other = noise.confusions.find(d.label);
        if (other != noise.confusions.end()) d.label = other->second;
      }
      noisy.push_back(std::move(d));
    }
    const int extra = noise.hallucinations_per_frame > 0.0 && !scene.labels.empty() ? hallucinations(rng) : 0;
    for (int i = 0; i < extra; ++i) noisy.push_back(hallucination(noise, scene, u_max, v_max, rng));
  }
  return out;
}

Status writeDetections(const std::string& path, const std::map<int, std::vector<Detection>>& detections) {
  std::ofstream out(path);
  if (!out) return Status::FailedPrecondition("cannot write " + path);
  for (const auto& [frame, list] : detections) {
    nlohmann::json dets = nlohmann::json::array();
    for (const Detection& d : list) {
      dets.push_back(
          {{"label", d.label}, {"score", d.score}, {"bbox", {d.box.u_min, d.box.v_min, d.box.u_max, d.box.v_max}}});
    }
    out << nlohmann::json{{"frame", frame}, {"detections", dets}}.dump() << "\n";
  }
  if (!out) return Status::FailedPrecondition("write to " + path + " failed (disk full?)");
  return Status::Ok();
}

}  // namespace semmap::tools
