// Per-voxel evidence of an object's cloud. The paper merges every
// observation's points into the object, so a single stray observation (a box
// that caught the table edge, a wall behind a screen) widens the footprint
// for good. Here each voxel of an object counts
//   observations:   how many of the object's observations contained it, and
//   contradictions: how often a frame saw its surface inside the object's
//                   detection (depth agrees, inside the box or mask) while the
//                   observation did not contain it, i.e. the surface there
//                   belongs to something else.
// Shapes are built from the voxels with enough support (shapePoints()).
// Pure functions; thread-safe.
#pragma once

#include <cstdint>
#include <vector>

#include "semmap/core/frame.h"
#include "semmap/core/status.h"
#include "semmap/core/types.h"

namespace semmap {

struct EvidenceConfig {
  // Share of the observations of the object's best-observed voxel that a
  // voxel must have (at least one). Relative to the best voxel rather than
  // to a frame count, so it means the same after merges and splits.
  static constexpr double kDefaultMinObservationFraction = 0.05;
  // observations / (observations + contradictions) a voxel needs: more often
  // confirmed than contradicted.
  static constexpr double kDefaultMinSupportRatio = 0.5;
  // A measured depth within this of the voxel's depth sees that voxel's
  // surface (Kinect-class noise at 3 m is ~2 cm, plus half a voxel).
  static constexpr double kDefaultSurfaceToleranceM = 0.03;

  double min_observation_fraction = kDefaultMinObservationFraction;
  double min_support_ratio = kDefaultMinSupportRatio;
  double surface_tolerance_m = kDefaultSurfaceToleranceM;

  Status validate() const;
};

// Parallel arrays; empty count arrays mean "observed once, never
// contradicted" for every point.
struct EvidenceCloud {
  Cloud points;                               // voxel centroids, map frame
  std::vector<std::uint32_t> observations;    // per point, >= 1
  std::vector<std::uint32_t> contradictions;  // per point

  std::size_t size() const { return points.size(); }
  // The points at `indices` with their counts.
  EvidenceCloud subset(const std::vector<int>& indices) const;
  // Observations of the best-observed point (1 for an empty cloud).
  std::uint32_t mostObservations() const;
};

// A fresh observation: one count per (already voxelized) point.
EvidenceCloud singleObservation(Cloud voxel_points);

// Fuses `b` into `a` on a voxel grid of leaf_m: counts add, centroids are
// averaged by observation count. Hand-written because PCL's VoxelGrid cannot
// carry per-point counts; output order is deterministic (by voxel index).
EvidenceCloud fuseEvidence(const EvidenceCloud& a, const EvidenceCloud& b, double leaf_m);

// Adds a contradiction to every voxel of `cloud` that `frame` sees inside
// `detection` while `observation` (the detection's points, voxelized with
// leaf_m) has no point in that voxel or its 26 neighbours.
void recordContradictions(EvidenceCloud& cloud, const Cloud& observation, double leaf_m, const Frame& frame,
                          const Detection& detection, const DepthView& depth, const EvidenceConfig& config);

// For an observation of a flat object, whose points come from the box's
// rays on its support plane: adds a contradiction to every voxel of `cloud`
// that the frame sees (depth agrees) outside the detection. A box bounds all
// of its object that is in view, so such a voxel is table, not object: the
// votes of the views keep the part of the plane inside all of their boxes.
void recordOutsideDetection(EvidenceCloud& cloud, const Frame& frame, const Detection& detection,
                            const DepthView& depth, const EvidenceConfig& config);

// The points that shape the object: enough observations relative to its
// best-observed voxel and (min_support_ratio) more often confirmed than
// contradicted. Falls back to all points when fewer than three pass.
Cloud shapePoints(const EvidenceCloud& cloud, const EvidenceConfig& config);

}  // namespace semmap
