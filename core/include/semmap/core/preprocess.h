// Stage 2: preprocessing. Back-projects a frame into the map frame, voxel
// downsamples it, removes the floor and walls (RANSAC planes), sets
// horizontal support surfaces (table tops) apart and removes statistical
// outliers. Pure function; thread-safe for distinct inputs.
#pragma once

#include <cmath>
#include <map>

#include "semmap/core/frame.h"
#include "semmap/core/status.h"
#include "semmap/core/types.h"

namespace semmap {

struct PlaneRemovalConfig {
  static constexpr double kDefaultDistanceThresholdM =
      0.02;  // RANSAC inlier band (PCL planar segmentation tutorial uses 1-2 cm)
  static constexpr int kDefaultMaxIterations = 1000;  // RANSAC draws per plane (PCL stops early at 99 % confidence)
  static constexpr double kDefaultAxisToleranceDeg = 10.0;  // how far from horizontal/vertical a plane may tilt
  static constexpr double kDefaultFloorMaxHeightM =
      0.15;                                           // a horizontal plane below this is the floor (map floor at z = 0)
  static constexpr int kDefaultMinFloorPoints = 200;  // 0.08 m^2 at 2 cm: smaller patches are not worth a RANSAC round
  static constexpr int kDefaultMinSupportPoints = 750;  // 0.3 m^2 at 2 cm: a table top, larger than a chair seat
  static constexpr int kDefaultMinWallPoints =
      1500;                                    // 0.6 m^2 at 2 cm: a wall or cabinet front, larger than a TV screen
  static constexpr int kDefaultMaxPlanes = 8;  // per orientation and frame
  // RANSAC scores hypotheses on this many random candidates, then takes the
  // inliers among all (0 = score on all, as pcl::SACSegmentation). 2000 keep
  // a plane of 5 % of the points at ~100 +- 10 sample inliers; the smallest
  // plane that counts (min_floor_points) is still found when it is the
  // largest left. Counting every point's inliers was most of a frame's time
  // (the maps it gives: git log of this line).
  static constexpr int kDefaultRansacSamplePoints = 2000;
  // Seed of that random subset: the same frame always gives the same planes
  // (as PCL's RANSAC, which draws its hypotheses with a fixed seed of its
  // own). Another seed draws another subset: how much the mapping metrics
  // move with it is their run-to-run spread (semmap-bench frame --seeds).
  static constexpr int kDefaultRandomSeed = 12345;
  static constexpr double kDefaultComponentToleranceM = 0.05;  // plane inliers are split into connected pieces
  static constexpr int kDefaultMinPiecePoints = 50;            // 0.02 m^2 at 2 cm
  static constexpr double kDefaultMinPieceWidthM = 0.10;       // thinner pieces are slices of other structures
  static constexpr double kDefaultMinPieceFill = 0.5;          // voxel area / outline area of a real surface

  double distance_threshold_m = kDefaultDistanceThresholdM;
  int max_iterations = kDefaultMaxIterations;
  double axis_tolerance_deg = kDefaultAxisToleranceDeg;
  double floor_max_height_m = kDefaultFloorMaxHeightM;
  int min_floor_points = kDefaultMinFloorPoints;
  int min_support_points = kDefaultMinSupportPoints;
  int min_wall_points = kDefaultMinWallPoints;
  int max_planes = kDefaultMaxPlanes;
  int ransac_sample_points = kDefaultRansacSamplePoints;
  int random_seed = kDefaultRandomSeed;
  // A plane's surface pieces are its connected pieces of inliers with at
  // least min_piece_points, a narrow side of at least min_piece_width_m and
  // voxels filling at least min_piece_fill of their outline; the plane
  // counts when its largest surface piece has the min_*_points above, and
  // then all its surface pieces are removed. A table top or a wall split by
  // what stands in front of it stays one surface, while a slice through an
  // object (a backrest at table height, a box cut by a wall's band) goes
  // back to the object points.
  double component_tolerance_m = kDefaultComponentToleranceM;
  int min_piece_points = kDefaultMinPiecePoints;
  double min_piece_width_m = kDefaultMinPieceWidthM;
  double min_piece_fill = kDefaultMinPieceFill;
};

struct OutlierRemovalConfig {
  // Off by default: at 2 cm voxels the k-NN rule (PCL's tutorial values,
  // 50 / 1 sigma) removes surface edges, whose voxels have fewer close
  // neighbours, and every footprint shrinks by up to a voxel. Strays are
  // dropped anyway by the clusters' minimum size and, in a map, by the
  // voxels' multi-view evidence. Measurements: docs/MAP_QUALITY.md.
  static constexpr bool kDefaultEnabled = false;
  static constexpr int kDefaultMeanK = 50;
  static constexpr double kDefaultStddevMul = 1.0;
  // The points of one cell of this edge (on a grid from the map origin)
  // share the mean k-NN distance of the first of them: a surface's statistic
  // hardly changes within 4 cm (two voxel leaves), and a stray point, usually
  // alone in its cell, keeps its own. Speed vs. exact: docs/PERFORMANCE.md.
  static constexpr double kDefaultStatisticCellM = 0.04;
  bool enabled = kDefaultEnabled;
  int mean_k = kDefaultMeanK;
  double stddev_mul = kDefaultStddevMul;
  double statistic_cell_m = kDefaultStatisticCellM;  // 0: every point its own statistic (exact, as PCL)
};

struct PreprocessConfig {
  static constexpr double kDefaultMinRangeM = 0.3;    // below a Kinect-class sensor's minimum range
  static constexpr double kDefaultMaxRangeM = 4.0;    // depth noise grows quadratically; beyond ~4 m it exceeds a voxel
  static constexpr double kDefaultVoxelLeafM = 0.02;  // issue #2 / paper: 2 cm

  double min_range_m = kDefaultMinRangeM;
  double max_range_m = kDefaultMaxRangeM;
  double voxel_leaf_m = kDefaultVoxelLeafM;
  PlaneRemovalConfig planes;
  OutlierRemovalConfig outliers;

  Status validate() const;
};

struct PreprocessTimings {
  double transform_ms = 0.0;  // back-projection + transform to the map frame
  double voxel_ms = 0.0;
  double planes_ms = 0.0;
  double outliers_ms = 0.0;
};

struct HeightRange {
  double z_min_m = 0.0, z_max_m = 0.0;
};

// A wall the frame removed: the vertical plane normal . (x, y) = offset_m
// (map frame) over the extent of its removed pieces.
struct WallPlane {
  // Length of the stretches along a wall that `heights` tells apart: a few
  // 2 cm voxels more than the narrowest piece a plane keeps as surface
  // (10 cm, min_piece_width_m), so that a piece found fills the stretches it
  // spans, and shorter than a cabinet is wide (60 cm), so that a counter
  // front is not as tall as the cabinet beside it. A stretch no frame found
  // (behind what stood in front of the wall) is no wall until one does.
  static constexpr double kHeightStretchM = 0.25;

  Eigen::Vector2d normal = Eigen::Vector2d::UnitX();  // unit, horizontal
  double offset_m = 0.0;
  double along_min_m = 0.0, along_max_m = 0.0;  // along (-normal.y(), normal.x())
  double z_min_m = 0.0, z_max_m = 0.0;
  // The z range of its points in each stretch along it (key: the
  // stretch's index, floor(along / kHeightStretchM)). A plane through a low
  // counter front and a tall cabinet front beside it is tall only where
  // the cabinet is. Empty: as tall as z_min_m..z_max_m everywhere (walls
  // stored before schema 10).
  std::map<int, HeightRange> heights;
};

// The index of the stretch of a wall's `heights` that holds `along_m`.
inline int heightStretchOf(double along_m) {
  return static_cast<int>(std::floor(along_m / WallPlane::kHeightStretchM));
}

struct PreprocessedFrame {
  Cloud object_points;           // map frame, after plane and outlier removal
  Cloud support_points;          // horizontal support surfaces (table tops), map frame
  std::size_t input_points = 0;  // valid measurements within range
  std::size_t voxel_points = 0;  // after downsampling
  std::size_t floor_points = 0;
  std::size_t wall_points = 0;
  std::vector<WallPlane> walls;  // the planes of wall_points
  PreprocessTimings timings;
};

// Expects a frame that passed validateFrame().
StatusOr<PreprocessedFrame> preprocess(const Frame& frame, const PreprocessConfig& config);

// The outlier stage on its own: the points of `ids` (ascending indices into
// `points`) that pcl::StatisticalOutlierRemoval's rule keeps. A point goes
// when its mean distance to its mean_k nearest neighbours (among all of
// `points`, as PCL searches its whole input cloud) exceeds the mean of those
// distances over `ids` plus stddev_mul standard deviations; with a
// statistic cell, a point's distance is its cell's first point's. Exact k-NN
// on a hash grid (point_grid.h) instead of a kd-tree; point_spacing_m (the
// voxel leaf) only sizes that grid. `config` as validate() accepts it.
// Ascending.
std::vector<int> statisticalInliers(const Cloud& points, const std::vector<int>& ids, const OutlierRemovalConfig& config,
                                    double point_spacing_m);

}  // namespace semmap
