#include "semmap/core/assignment.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

namespace semmap {
namespace {

struct Pixel {
  float u = -1.0f, v = -1.0f;  // projection
  float depth = 0.0f;          // along the optical axis, metres
  bool valid = false;          // false: behind the camera
};

std::vector<Pixel> project(const Cloud& points, const Frame& frame) {
  const CameraProjection camera(frame);
  std::vector<Pixel> out(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (const auto px = camera.project(points[i])) {
      out[i] = {static_cast<float>(px->u), static_cast<float>(px->v), px->depth_m, true};
    }
  }
  return out;
}

bool inside(const Pixel& px, const Detection& d, const PinholeIntrinsics& k) {
  return px.valid && detectionCovers(d, px.u, px.v, k);
}

}  // namespace

Status AssignmentConfig::validate() const {
  if (!(min_inside_fraction >= 0.0 && min_inside_fraction <= 1.0)) {
    return Status::InvalidArgument("assignment: min_inside_fraction must be in [0, 1]");
  }
  if (min_observation_points < 1) return Status::InvalidArgument("assignment: min_observation_points must be >= 1");
  if (!(piece_depth_margin_m >= 0.0)) return Status::InvalidArgument("assignment: piece_depth_margin_m must be >= 0");
  if (!(min_front_coverage > 0.0 && min_front_coverage <= 1.0)) {
    return Status::InvalidArgument("assignment: min_front_coverage must be in (0, 1]");
  }
  if (!(background_gap_m > 0.0)) return Status::InvalidArgument("assignment: background_gap_m must be > 0");
  return Status::Ok();
}

namespace {

// Assigns clusters of one candidate pool to the detections that draw from it.
// Pass 1, one-to-one: (detection, cluster) pairs whose cluster lies mostly
// inside the box, by decreasing in-box count times box coverage, each
// cluster to at most one
// detection, so an object partly hidden behind another gets its own cluster
// rather than the front object's overlap. Pass 2, for detections left over:
// the paper's rule, the cluster with most points inside, shared if need be
// (touching objects form one cluster). Pass 3, pieces: a cluster nobody took
// that lies mostly inside a box and at the depth of that detection's first
// cluster is another visible piece of the same object (a chair's seat and
// the top of its backrest, a box cut in two by an occluder); not for
// support surfaces, which plane fitting delivers whole.
void assignPool(const Frame& frame, const std::vector<std::size_t>& detections, const SegmentedPoints& pool,
                const std::vector<Pixel>& px, const AssignmentConfig& config, bool allow_pieces,
                std::vector<std::vector<int>>& clusters_of) {
  const Clusters& clusters = *pool.clusters;
  struct Pair {
    std::size_t count;
    std::size_t d, c;
    bool mostly_inside;
    float depth_min, depth_max;  // of the in-box points
    double coverage = 0.0;       // share of the box spanned by the in-box points' extent
    double score() const { return static_cast<double>(count) * coverage; }
  };
  std::vector<Pair> pairs;
  for (std::size_t d : detections) {
    for (std::size_t c = 0; c < clusters.size(); ++c) {
      Pair pair{0, d, c, false, std::numeric_limits<float>::infinity(), 0.0f};
      const PixelBox& box = frame.detections[d].box;
      float u_min = std::numeric_limits<float>::infinity(), v_min = u_min, u_max = -u_min, v_max = -u_min;
      for (int i : clusters[c]) {
        if (!inside(px[i], frame.detections[d], frame.intrinsics)) continue;
        ++pair.count;
        pair.depth_min = std::min(pair.depth_min, px[i].depth);
        pair.depth_max = std::max(pair.depth_max, px[i].depth);
        u_min = std::min(u_min, px[i].u), u_max = std::max(u_max, px[i].u);
        v_min = std::min(v_min, px[i].v), v_max = std::max(v_max, px[i].v);
      }
      if (static_cast<int>(pair.count) < config.min_observation_points) continue;
      pair.coverage = (u_max - u_min + 1.0) * (v_max - v_min + 1.0) /
                      ((box.u_max - box.u_min + 1.0) * (box.v_max - box.v_min + 1.0));
      pair.mostly_inside =
          static_cast<double>(pair.count) >= config.min_inside_fraction * static_cast<double>(clusters[c].size());
      pairs.push_back(pair);
    }
  }
  std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) {
    if (a.count != b.count) return a.count > b.count;
    return a.d != b.d ? a.d < b.d : a.c < b.c;
  });
  // Front-most: a cluster that spans at least min_front_coverage of the
  // box makes every cluster more than background_gap_m behind it background
  // (a cabinet seen around a chair), left out of the one-to-one pass.
  std::map<std::size_t, float> front_of;
  for (const Pair& p : pairs) {
    if (!p.mostly_inside || p.coverage < config.min_front_coverage) continue;
    auto [it, added] = front_of.emplace(p.d, p.depth_min);
    if (!added) it->second = std::min(it->second, p.depth_min);
  }
  for (Pair& p : pairs) {
    const auto front = front_of.find(p.d);
    if (front != front_of.end() && p.depth_min > front->second + static_cast<float>(config.background_gap_m)) {
      p.mostly_inside = false;
    }
  }
  std::vector<bool> taken(clusters.size(), false);
  std::map<std::size_t, const Pair*> primary;
  // Pass 1 prefers the cluster that spans the box: the detector drew the
  // box around the object, so a background piece seen through part of it
  // (the counter's base below a chair's backrest) spans less.
  std::vector<const Pair*> by_score;
  for (const Pair& p : pairs) by_score.push_back(&p);
  std::stable_sort(by_score.begin(), by_score.end(),
                   [](const Pair* a, const Pair* b) { return a->score() > b->score(); });
  for (const Pair* q : by_score) {
    const Pair& p = *q;
    if (!p.mostly_inside || !clusters_of[p.d].empty() || taken[p.c]) continue;
    clusters_of[p.d].push_back(static_cast<int>(p.c));
    taken[p.c] = true;
    primary[p.d] = &p;
  }
  for (const Pair& p : pairs) {
    if (!clusters_of[p.d].empty()) continue;
    clusters_of[p.d].push_back(static_cast<int>(p.c));
    primary[p.d] = &p;
  }
  for (const Pair& p : pairs) {
    if (!allow_pieces || !p.mostly_inside || taken[p.c]) continue;
    const Pair& first = *primary.at(p.d);
    const float margin = static_cast<float>(config.piece_depth_margin_m);
    if (p.depth_max < first.depth_min - margin || p.depth_min > first.depth_max + margin) continue;
    clusters_of[p.d].push_back(static_cast<int>(p.c));
    taken[p.c] = true;
  }
}

}  // namespace

std::vector<Observation> assignDetections(const Frame& frame, const SegmentedPoints& objects,
                                          const SegmentedPoints& supports, const LabelPolicy& labels,
                                          const AssignmentConfig& config) {
  const std::vector<Pixel> object_px = project(*objects.points, frame);
  const std::vector<Pixel> support_px = project(*supports.points, frame);
  std::vector<std::size_t> object_dets, support_dets;
  for (std::size_t d = 0; d < frame.detections.size(); ++d) {
    (labels.isSupportClass(frame.detections[d].label) ? support_dets : object_dets).push_back(d);
  }
  std::vector<std::vector<int>> clusters_of(frame.detections.size());
  assignPool(frame, object_dets, objects, object_px, config, /*allow_pieces=*/true, clusters_of);
  // Support surfaces come whole from plane fitting; a second support cluster
  // in a table's box is another surface (a counter behind it).
  assignPool(frame, support_dets, supports, support_px, config, /*allow_pieces=*/false, clusters_of);

  std::vector<Observation> out;
  for (std::size_t d = 0; d < frame.detections.size(); ++d) {
    if (clusters_of[d].empty()) continue;
    const Detection& det = frame.detections[d];
    const bool support = labels.isSupportClass(det.label);
    const SegmentedPoints& source = support ? supports : objects;
    const std::vector<Pixel>& px = support ? support_px : object_px;
    Observation obs;
    obs.detection_index = d;
    obs.label = det.label;
    obs.score = det.score;
    for (int c : clusters_of[d]) {
      for (int i : (*source.clusters)[static_cast<std::size_t>(c)]) {
        if (inside(px[i], det, frame.intrinsics)) obs.points.push_back((*source.points)[i]);
      }
      obs.cluster_ends.push_back(obs.points.size());
    }
    out.push_back(std::move(obs));
  }
  return out;
}

}  // namespace semmap
