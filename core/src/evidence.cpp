#include "semmap/core/evidence.h"
#include "semmap/core/visibility.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>

#include "point_grid.h"

namespace semmap {
namespace {

// The voxel of p: floor(p * inv_leaf) per axis, in double (as the map's
// voxels have always been keyed), clamped to int32 so that absurd
// coordinates stay defined (they share the outermost voxel; NaN the lowest).
grid::Cell voxelOf(const Eigen::Vector3f& p, double inv_leaf) {
  auto axis = [inv_leaf](float v) {
    constexpr double kLowest = std::numeric_limits<std::int32_t>::min(), kHighest = std::numeric_limits<std::int32_t>::max();
    const double f = std::floor(v * inv_leaf);
    return static_cast<std::int32_t>(f >= kHighest ? kHighest : f >= kLowest ? f : kLowest);
  };
  return {axis(p.x()), axis(p.y()), axis(p.z())};
}

// Voxels are put out in (x, y, z) order of their keys: cellLess orders by
// z, y, x, so the keys go into cells with x and z swapped.
grid::Cell xFirst(const grid::Cell& c) { return {c.z, c.y, c.x}; }

std::uint32_t countAt(const std::vector<std::uint32_t>& counts, std::size_t i, std::uint32_t fallback) {
  return counts.empty() ? fallback : counts[i];
}

}  // namespace

Status EvidenceConfig::validate() const {
  if (!(min_observation_fraction >= 0.0 && min_observation_fraction <= 1.0)) {
    return Status::InvalidArgument("evidence: min_observation_fraction must be in [0, 1]");
  }
  if (!(min_support_ratio >= 0.0 && min_support_ratio <= 1.0)) {
    return Status::InvalidArgument("evidence: min_support_ratio must be in [0, 1]");
  }
  if (!(surface_tolerance_m > 0.0)) return Status::InvalidArgument("evidence: surface_tolerance_m must be > 0");
  return Status::Ok();
}

EvidenceCloud EvidenceCloud::subset(const std::vector<int>& indices) const {
  EvidenceCloud out;
  out.points.reserve(indices.size());
  for (int i : indices) {
    const auto k = static_cast<std::size_t>(i);
    out.points.push_back(points[k]);
    if (!observations.empty()) out.observations.push_back(observations[k]);
    if (!contradictions.empty()) out.contradictions.push_back(contradictions[k]);
  }
  return out;
}

std::uint32_t EvidenceCloud::mostObservations() const {
  std::uint32_t best = 1;
  for (std::size_t i = 0; i < points.size(); ++i) best = std::max(best, countAt(observations, i, 1));
  return best;
}

EvidenceCloud singleObservation(Cloud voxel_points) {
  EvidenceCloud c;
  c.observations.assign(voxel_points.size(), 1);
  c.contradictions.assign(voxel_points.size(), 0);
  c.points = std::move(voxel_points);
  return c;
}

EvidenceCloud fuseEvidence(const EvidenceCloud& a, const EvidenceCloud& b, double leaf_m) {
  // Each cloud's points in voxel order (stably: a voxel's points keep their
  // order), then the two merged voxel by voxel, a's points before b's: the
  // sums of a hash table filled with a, then b, without the table. A map
  // object's cloud comes out of this function, so `a` is usually in order
  // already and only the observation is sorted.
  const double inv = 1.0 / leaf_m;
  struct Sorted {
    std::vector<grid::Cell> cells;
    std::vector<std::uint32_t> order;
  };
  auto inVoxelOrder = [inv](const EvidenceCloud& c) {
    Sorted s;
    s.cells.reserve(c.points.size());
    for (const Eigen::Vector3f& p : c.points) s.cells.push_back(xFirst(voxelOf(p, inv)));
    if (std::is_sorted(s.cells.begin(), s.cells.end(), grid::cellLess)) {
      s.order.resize(s.cells.size());
      std::iota(s.order.begin(), s.order.end(), 0u);
    } else {
      s.order = grid::slotsInCellOrder(s.cells);
    }
    return s;
  };
  const Sorted sa = inVoxelOrder(a), sb = inVoxelOrder(b);
  EvidenceCloud out;
  const std::size_t most = a.points.size() + b.points.size();
  out.points.reserve(most);
  out.observations.reserve(most);
  out.contradictions.reserve(most);
  auto clamp32 = [](std::uint64_t v) { return static_cast<std::uint32_t>(std::min<std::uint64_t>(v, UINT32_MAX)); };
  std::size_t ia = 0, ib = 0;
  while (ia < sa.order.size() || ib < sb.order.size()) {
    // The next voxel: the smaller of the two clouds' next cells.
    const bool from_a = ib == sb.order.size() ||
                        (ia < sa.order.size() && !grid::cellLess(sb.cells[sb.order[ib]], sa.cells[sa.order[ia]]));
    const grid::Cell voxel = from_a ? sa.cells[sa.order[ia]] : sb.cells[sb.order[ib]];
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    std::uint64_t observations = 0, contradictions = 0;
    auto take = [&](const EvidenceCloud& c, const Sorted& s, std::size_t& next) {
      for (; next < s.order.size() && s.cells[s.order[next]] == voxel; ++next) {
        const std::size_t i = s.order[next];
        const std::uint32_t n = std::max<std::uint32_t>(1, countAt(c.observations, i, 1));
        sum += c.points[i].cast<double>() * n;
        observations += n;
        contradictions += countAt(c.contradictions, i, 0);
      }
    };
    take(a, sa, ia);
    take(b, sb, ib);
    out.points.push_back((sum / static_cast<double>(observations)).cast<float>());
    out.observations.push_back(clamp32(observations));
    out.contradictions.push_back(clamp32(contradictions));
  }
  return out;
}

void recordContradictions(EvidenceCloud& cloud, const Cloud& observation, double leaf_m, const Frame& frame,
                          const Detection& detection, const DepthView& depth, const EvidenceConfig& config) {
  if (cloud.contradictions.size() != cloud.points.size()) cloud.contradictions.assign(cloud.points.size(), 0);
  const double inv = 1.0 / leaf_m;
  // The points inside the detection first, then their pixels' depths in a
  // loop of their own: the reads are scattered over the depth image, mostly
  // cache misses, and without the projection's branches in between they
  // overlap (a third of this function's time was waiting for them).
  struct InDetection {
    std::size_t point;
    int u, v;
    float depth_m;
  };
  std::vector<InDetection> inside;
  inside.reserve(cloud.points.size());
  const CameraProjection camera(frame);
  for (std::size_t i = 0; i < cloud.points.size(); ++i) {
    const auto px = camera.project(cloud.points[i]);
    if (!px || !detectionCovers(detection, px->u, px->v, frame.intrinsics)) continue;
    inside.push_back({i, static_cast<int>(std::lround(px->u)), static_cast<int>(std::lround(px->v)), px->depth_m});
  }
  if (inside.empty()) return;
  std::vector<float> measured(inside.size());
  for (std::size_t k = 0; k < inside.size(); ++k) measured[k] = depth.depthAt(inside[k].u, inside[k].v);
  // The observation's voxels and their neighbours, for a bitmap lookup per
  // point (27 hash probes for each point next to no observed voxel were
  // most of this function's time).
  std::vector<grid::Cell> observed;  // a voxel twice (float rounding at a side) marks it twice: no matter
  observed.reserve(observation.size());
  for (const Eigen::Vector3f& p : observation) observed.push_back(voxelOf(p, inv));
  const grid::CellNeighbourhood near_observed(observed);
  for (std::size_t k = 0; k < inside.size(); ++k) {
    if (measured[k] <= 0.0f || std::abs(measured[k] - inside[k].depth_m) > config.surface_tolerance_m) continue;
    const std::size_t i = inside[k].point;
    if (!near_observed.contains(voxelOf(cloud.points[i], inv))) ++cloud.contradictions[i];
  }
}

void recordOutsideDetection(EvidenceCloud& cloud, const Frame& frame, const Detection& detection,
                            const DepthView& depth, const EvidenceConfig& config) {
  if (cloud.contradictions.size() != cloud.points.size()) cloud.contradictions.assign(cloud.points.size(), 0);
  const CameraProjection camera(frame);
  for (std::size_t i = 0; i < cloud.points.size(); ++i) {
    const auto px = camera.project(cloud.points[i]);
    if (!px || detectionCovers(detection, px->u, px->v, frame.intrinsics)) continue;
    if (seesSurface(camera, depth, cloud.points[i], config.surface_tolerance_m)) ++cloud.contradictions[i];
  }
}

Cloud shapePoints(const EvidenceCloud& cloud, const EvidenceConfig& config) {
  const double needed =
      std::max(1.0, std::floor(config.min_observation_fraction * static_cast<double>(cloud.mostObservations())));
  Cloud out;
  out.reserve(cloud.points.size());
  for (std::size_t i = 0; i < cloud.points.size(); ++i) {
    const double seen = countAt(cloud.observations, i, 1);
    const double contradicted = countAt(cloud.contradictions, i, 0);
    if (seen < needed || seen < config.min_support_ratio * (seen + contradicted)) continue;
    out.push_back(cloud.points[i]);
  }
  if (out.size() < 3) return cloud.points;
  return out;
}

}  // namespace semmap
