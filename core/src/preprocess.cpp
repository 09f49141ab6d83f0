#include "semmap/core/preprocess.h"

#include <pcl/ModelCoefficients.h>
#include <pcl/console/print.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/sample_consensus/ransac.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <numeric>
#include <optional>
#include <random>

#include "pcl_bridge.h"
#include "plane_model.h"
#include "point_grid.h"
#include "semmap/core/geometry2d.h"
#include "stopwatch.h"

namespace semmap {
namespace {

using pclb::PclCloud;

// The frame's valid measurements within range, in the map frame, voxel
// downsampled (config.voxel_leaf_m): the voxel grid takes them a chunk of
// rows at a time as they are back-projected, so the full-resolution cloud
// (3.7 MB at 640x480) is never allocated: allocated anew every frame, it
// was sometimes handed back to the kernel in between, and its page faults
// were paid again.
// Fills the transform and voxel timings.
Cloud backProjectToVoxels(const Frame& frame, const PreprocessConfig& config, std::size_t& input_points,
                          PreprocessTimings& timings) {
  const PinholeIntrinsics& k = frame.intrinsics;
  const Eigen::Matrix3f R = frame.T_map_camera.topLeftCorner<3, 3>().cast<float>();
  const Eigen::Vector3f t = frame.T_map_camera.topRightCorner<3, 1>().cast<float>();
  // A depth of 0 is "no measurement" (DepthView), also when min_range_m is 0.
  const float min_z = std::max(static_cast<float>(config.min_range_m), std::numeric_limits<float>::min());
  const float max_z = static_cast<float>(config.max_range_m);
  // A point farther than kMaxCoordinateM from the map origin is beyond what
  // the grids can index (types.h): valid intrinsics can still put it there
  // (an fx of 1e-6 spreads a row over thousands of kilometres). Dropped;
  // false for NaN too.
  constexpr auto kBound = static_cast<float>(kMaxCoordinateM);
  auto withinBound = [&](float x, float y, float z) {
    return std::abs(x) <= kBound && std::abs(y) <= kBound && std::abs(z) <= kBound;
  };
  const auto width = static_cast<std::size_t>(k.width);
  constexpr std::size_t kChunkRows = 16;  // 10k points at 640 pixels a row: 120 KB, stays in cache
  const std::size_t chunk_points = width * kChunkRows;
  grid::VoxelAccumulator voxels(config.voxel_leaf_m, width * static_cast<std::size_t>(k.height));
  // The chunk's points, coordinates apart (what the voxel grid reads).
  std::vector<float> chunk_x(chunk_points), chunk_y(chunk_points), chunk_z(chunk_points);
  std::size_t chunk_size = 0;
  Stopwatch watch;
  auto addChunk = [&] {
    timings.transform_ms += watch.lapMs();
    voxels.add(chunk_x.data(), chunk_y.data(), chunk_z.data(), chunk_size);
    chunk_size = 0;
    timings.voxel_ms += watch.lapMs();
  };

  if (std::holds_alternative<DepthImage>(frame.geometry)) {
    // A row at a time: every pixel's map-frame point in arrays of their own
    // (loops without branches, which vectorize), then the valid ones
    // appended in order. The arithmetic is Eigen's R * p_camera + t on
    // p_camera = ((u - cx) z / fx, (v - cy) z / fy, z), in its order, so
    // the points are the same floats.
    const DepthView depth(frame);
    // Whether any pixel within range can land beyond the bound: usually not,
    // and then the per-pixel test is skipped.
    const double corner_x = std::max(std::abs(k.cx), std::abs(k.width - 1 - k.cx)) / k.fx,
                 corner_y = std::max(std::abs(k.cy), std::abs(k.height - 1 - k.cy)) / k.fy;
    const bool may_leave_bound =
        t.cast<double>().norm() + config.max_range_m * std::sqrt(corner_x * corner_x + corner_y * corner_y + 1.0) >
        kMaxCoordinateM;
    const float inv_fx = static_cast<float>(1.0 / k.fx), inv_fy = static_cast<float>(1.0 / k.fy);
    const float cx = static_cast<float>(k.cx), cy = static_cast<float>(k.cy);
    std::vector<float> column_offset(width), z(width), x_map(width), y_map(width), z_map(width);
    for (std::size_t u = 0; u < width; ++u) column_offset[u] = static_cast<float>(u) - cx;
    for (int v = 0; v < k.height; ++v) {
      depth.row(v, z.data());
      const float row_offset = static_cast<float>(v) - cy;
      for (std::size_t u = 0; u < width; ++u) {
        const float xc = column_offset[u] * z[u] * inv_fx, yc = row_offset * z[u] * inv_fy, zc = z[u];
        x_map[u] = R(0, 0) * xc + (R(0, 1) * yc + R(0, 2) * zc) + t.x();
        y_map[u] = R(1, 0) * xc + (R(1, 1) * yc + R(1, 2) * zc) + t.y();
        z_map[u] = R(2, 0) * xc + (R(2, 1) * yc + R(2, 2) * zc) + t.z();
      }
      // The valid ones appended without a branch per pixel (each written,
      // the end advanced only past a valid one).
      float* into_x = chunk_x.data() + chunk_size;
      float* into_y = chunk_y.data() + chunk_size;
      float* into_z = chunk_z.data() + chunk_size;
      std::size_t valid = 0;
      for (std::size_t u = 0; u < width; ++u) {
        into_x[valid] = x_map[u];
        into_y[valid] = y_map[u];
        into_z[valid] = z_map[u];
        const bool in_range = z[u] >= min_z && z[u] <= max_z;
        valid += (in_range && (!may_leave_bound || withinBound(x_map[u], y_map[u], z_map[u]))) ? 1 : 0;
      }
      chunk_size += valid;
      if (chunk_size + width > chunk_points) addChunk();
    }
  } else {
    for (const Eigen::Vector3f& p : std::get<OrganizedCloud>(frame.geometry).points_camera) {
      if (!p.allFinite() || p.z() < min_z || p.z() > max_z) continue;
      const Eigen::Vector3f p_map = R * p + t;
      if (!withinBound(p_map.x(), p_map.y(), p_map.z())) continue;
      chunk_x[chunk_size] = p_map.x();
      chunk_y[chunk_size] = p_map.y();
      chunk_z[chunk_size] = p_map.z();
      if (++chunk_size == chunk_points) addChunk();
    }
  }
  addChunk();
  input_points = voxels.pointsAdded();
  Cloud out = voxels.centroids();
  timings.voxel_ms += watch.lapMs();
  return out;
}

enum class PlaneKind { kFloor, kSupport, kWall };

// The pieces of a plane's inliers that are the surface itself: every
// connected piece of at least min_piece_points whose narrow side (in the
// plane) is at least min_piece_width_m and whose voxels fill at least
// min_piece_fill of its outline. A table top or wall split by what stands in
// front of it stays one surface, while a slice through an object (a
// backrest at table height) goes back to the object points. The plane counts
// only if its largest such piece has at least `min_points`: a plane through
// table legs and the foot of boxes (a band above the floor) has a large
// piece, but a sparse one, and its small pieces that pass (a box's two faces
// cut at one height) are not a surface on their own.
std::vector<int> surfacePieces(const Cloud& cloud, const pcl::Indices& inliers, const pcl::ModelCoefficients& plane,
                               const PlaneRemovalConfig& config, int min_points, double voxel_leaf_m) {
  // Connected pieces on a hash grid (point_grid.h): the same components as
  // pcl::EuclideanClusterExtraction without building a kd-tree per plane.
  const std::vector<std::vector<int>> pieces =  // largest first
      grid::euclideanClusters(cloud, inliers, config.component_tolerance_m, std::max(1, config.min_piece_points),
                              std::numeric_limits<int>::max());
  bool has_large_surface = false;

  // In-plane 2D axes: xy for a horizontal plane; the horizontal direction
  // along the plane and z for a vertical one.
  const Eigen::Vector3f normal(plane.values[0], plane.values[1], plane.values[2]);
  const bool horizontal = std::abs(normal.z()) > 0.5f * normal.norm();
  Eigen::Vector3f e1 = Eigen::Vector3f::UnitX(), e2 = Eigen::Vector3f::UnitY();
  if (!horizontal) {
    e1 = Eigen::Vector3f(-normal.y(), normal.x(), 0.0f).normalized();
    e2 = Eigen::Vector3f::UnitZ();
  }
  const double leaf_area = voxel_leaf_m * voxel_leaf_m;
  std::vector<int> out;
  for (const auto& piece : pieces) {  // largest first
    if (!has_large_surface && static_cast<int>(piece.size()) < min_points) return {};
    std::vector<Point2> in_plane;
    in_plane.reserve(piece.size());
    for (int i : piece) {
      const Eigen::Vector3f& p = cloud[static_cast<std::size_t>(i)];
      in_plane.push_back({p.dot(e1), p.dot(e2)});
    }
    const Polygon2 hull = convexHull(in_plane);
    if (minAreaRectangle(hull).width_m < config.min_piece_width_m) continue;
    // A surface fills its outline; a slice through another object (a box's
    // top edge and sides cut by a wall's band) is a sparse frame around it.
    if (static_cast<double>(piece.size()) * leaf_area < config.min_piece_fill * polygonArea(hull)) continue;
    out.insert(out.end(), piece.begin(), piece.end());
    has_large_surface = true;  // the largest piece that passes has min_points (see above)
  }
  return out;
}

// Which plane, if any, took a voxel.
enum class Surface : std::uint8_t { kNone, kFloor, kSupport, kWall };

struct FittedPlane {
  pcl::ModelCoefficients coefficients;  // a, b, c, d
  pcl::Indices inliers;                 // among all candidates
};

// The dominant plane among `candidates` (sorted indices into `cloud`) of a
// PCL plane model constrained to the axis (perpendicular or parallel to z).
// RANSAC scores its hypotheses on at most config.ransac_sample_points of the
// candidates (a fixed-seed random subset) and the plane it finds is then
// refined and its inliers taken among all candidates, as
// pcl::SACSegmentation with optimized coefficients does on its input: the
// cost of RANSAC's up to max_iterations inlier counts no longer grows with
// the number of points.
template <typename Model>
std::optional<FittedPlane> fitPlane(const PclCloud::Ptr& cloud, const std::vector<int>& candidates,
                                    const PlaneRemovalConfig& config) {
  const auto sample_size = static_cast<std::size_t>(config.ransac_sample_points);
  auto scored = std::make_shared<pcl::Indices>();
  if (sample_size > 0 && candidates.size() > sample_size) {
    std::mt19937 rng(static_cast<std::uint32_t>(config.random_seed));
    *scored = sampleInOrder(candidates, sample_size, rng);
  } else {
    *scored = candidates;
  }
  auto model = std::make_shared<Model>(cloud, std::move(scored));
  model->setAxis(Eigen::Vector3f::UnitZ());
  model->setEpsAngle(config.axis_tolerance_deg * M_PI / 180.0);
  pcl::RandomSampleConsensus<pcl::PointXYZ> ransac(model, config.distance_threshold_m);
  ransac.setMaxIterations(config.max_iterations);
  if (!ransac.computeModel()) return std::nullopt;
  Eigen::VectorXf coefficients;
  ransac.getModelCoefficients(coefficients);
  pcl::Indices inliers;
  ransac.getInliers(inliers);
  if (coefficients.size() < 4 || inliers.size() < 3) return std::nullopt;

  // Least-squares refinement on the sample's inliers, then on all the
  // candidates' inliers of the refined plane (SACSegmentation refines once,
  // on all its input's inliers; the first round only brings the sample's
  // plane to where the all-points refinement starts from the same inliers).
  model->useIndices(std::make_shared<pcl::Indices>(candidates));
  Eigen::VectorXf refined;
  for (int round = 0; round < 2; ++round) {
    model->optimizeModelCoefficients(inliers, coefficients, refined);
    model->selectWithinDistance(refined, config.distance_threshold_m, inliers);
    coefficients = refined;
    if (inliers.size() < 3) return std::nullopt;
  }
  FittedPlane out;
  out.coefficients.values.assign(coefficients.data(), coefficients.data() + coefficients.size());
  out.inliers = std::move(inliers);
  return out;
}

// The wall through `removed` (indices into `points`) of a vertical plane
// with these coefficients; its offset is the removed points' mean, robust
// to a fitted normal's tilt as a table's height is. nullopt if the plane
// is not vertical enough to have a horizontal normal.
std::optional<WallPlane> wallOf(const Cloud& points, const std::vector<int>& removed,
                                const pcl::ModelCoefficients& coefficients) {
  Eigen::Vector2d normal(coefficients.values[0], coefficients.values[1]);
  if (!(normal.norm() > 0.5)) return std::nullopt;
  normal.normalize();
  const Eigen::Vector2d along(-normal.y(), normal.x());
  WallPlane wall;
  wall.normal = normal;
  wall.along_min_m = wall.z_min_m = std::numeric_limits<double>::infinity();
  wall.along_max_m = wall.z_max_m = -std::numeric_limits<double>::infinity();
  double offset_sum = 0.0;
  for (const int i : removed) {
    const Eigen::Vector3d p = points[static_cast<std::size_t>(i)].cast<double>();
    offset_sum += normal.dot(p.head<2>());
    const double s = along.dot(p.head<2>());
    wall.along_min_m = std::min(wall.along_min_m, s);
    wall.along_max_m = std::max(wall.along_max_m, s);
    wall.z_min_m = std::min(wall.z_min_m, p.z());
    wall.z_max_m = std::max(wall.z_max_m, p.z());
    HeightRange& stretch = wall.heights.try_emplace(heightStretchOf(s), HeightRange{p.z(), p.z()}).first->second;
    stretch.z_min_m = std::min(stretch.z_min_m, p.z());
    stretch.z_max_m = std::max(stretch.z_max_m, p.z());
  }
  wall.offset_m = offset_sum / static_cast<double>(removed.size());
  return wall;
}

// Repeatedly fits the dominant plane of the kind's orientation among
// `candidates` (sorted indices into `cloud`), marking its surface pieces in
// `surface_of` as floor, support or wall (horizontal planes below
// floor_max_height_m are floor). `candidates` keeps what is left, sorted.
void removePlanes(const Cloud& points, const PclCloud::Ptr& cloud, PlaneKind kind, const PlaneRemovalConfig& config,
                  double voxel_leaf_m, std::vector<int>& candidates, std::vector<Surface>& surface_of,
                  std::vector<WallPlane>* walls = nullptr) {
  const bool horizontal = kind != PlaneKind::kWall;
  const int min_points = kind == PlaneKind::kFloor     ? config.min_floor_points
                         : kind == PlaneKind::kSupport ? std::min(config.min_floor_points, config.min_support_points)
                                                       : config.min_wall_points;
  for (int plane = 0; plane < config.max_planes; ++plane) {
    if (static_cast<int>(candidates.size()) < min_points) break;
    const std::optional<FittedPlane> fitted =
        horizontal ? fitPlane<ContiguousPerpendicularPlane>(cloud, candidates, config)
                   : fitPlane<ContiguousParallelPlane>(cloud, candidates, config);
    if (!fitted || static_cast<int>(fitted->inliers.size()) < min_points) break;
    const pcl::Indices& inliers = fitted->inliers;
    const pcl::ModelCoefficients& coefficients = fitted->coefficients;

    Surface surface = Surface::kWall;
    int surface_min = min_points;
    if (horizontal) {
      // Plane height from its inliers (robust to the fitted normal's tilt).
      double z_sum = 0.0;
      for (int i : inliers) z_sum += (*cloud)[i].z;
      const bool is_floor = z_sum / static_cast<double>(inliers.size()) < config.floor_max_height_m;
      surface = is_floor ? Surface::kFloor : Surface::kSupport;
      surface_min = is_floor ? config.min_floor_points : config.min_support_points;
    }
    const std::vector<int> removed = surfacePieces(points, inliers, coefficients, config, surface_min, voxel_leaf_m);
    if (removed.empty()) break;  // the dominant plane is only scattered pieces: nothing planar is left
    if (walls && surface == Surface::kWall) {
      if (std::optional<WallPlane> wall = wallOf(points, removed, coefficients)) walls->push_back(*wall);
    }
    for (const int i : removed) surface_of[static_cast<std::size_t>(i)] = surface;
    std::erase_if(candidates, [&](int i) { return surface_of[static_cast<std::size_t>(i)] != Surface::kNone; });
  }
}

}  // namespace

std::vector<int> statisticalInliers(const Cloud& points, const std::vector<int>& ids, const OutlierRemovalConfig& config,
                                    double point_spacing_m) {
  const int k = config.mean_k;
  if (ids.size() < 2) return ids;  // no spread to measure
  // Which point's statistic each of `ids` takes: its own, or its cell's
  // first's.
  std::vector<int> measured;
  std::vector<std::uint32_t> measured_of(ids.size());
  if (config.statistic_cell_m > 0.0) {
    const auto inverse_cell = static_cast<float>(1.0 / config.statistic_cell_m);
    grid::CellTable cells(ids.size() / 2 + 16);
    for (std::size_t n = 0; n < ids.size(); ++n) {
      const std::uint32_t slot = cells.findOrInsert(grid::cellOf(points[static_cast<std::size_t>(ids[n])], inverse_cell));
      if (slot == measured.size()) measured.push_back(ids[n]);
      measured_of[n] = slot;
    }
  } else {
    measured = ids;
    std::iota(measured_of.begin(), measured_of.end(), 0u);
  }
  // The k-th neighbour distance on a surface sampled at the point spacing
  // (k + 1 points on a disc of that radius) sizes the grid; only speed
  // depends on it, so a spacing that cannot size one takes the default
  // voxel leaf's.
  const double spacing_m = point_spacing_m > 0.0 && std::isfinite(point_spacing_m)
                               ? point_spacing_m
                               : PreprocessConfig::kDefaultVoxelLeafM;
  const double kth_distance_m = spacing_m * std::sqrt((k + 1) / M_PI);
  const std::vector<float> measured_distances = grid::meanNeighbourDistances(points, measured, k, kth_distance_m);
  std::vector<float> distances(ids.size());
  for (std::size_t n = 0; n < ids.size(); ++n) distances[n] = measured_distances[measured_of[n]];
  double sum = 0.0, sq_sum = 0.0;
  for (float d : distances) {
    sum += d;
    sq_sum += static_cast<double>(d) * d;
  }
  const auto n = static_cast<double>(distances.size());
  const double stddev = std::sqrt(std::max(0.0, sq_sum - sum * sum / n) / (n - 1.0));
  const double threshold = sum / n + config.stddev_mul * stddev;
  std::vector<int> kept;
  kept.reserve(ids.size());
  for (std::size_t i = 0; i < ids.size(); ++i) {
    if (distances[i] <= threshold) kept.push_back(ids[i]);
  }
  return kept;
}

Status PreprocessConfig::validate() const {
  if (!(min_range_m >= 0.0) || !(max_range_m > min_range_m) || !(max_range_m <= kMaxCoordinateM / 2)) {
    static_assert(kMaxCoordinateM / 2 == 1e6, "the message says 1e6");
    return Status::InvalidArgument("preprocess: need 0 <= min_range_m < max_range_m <= 1e6 m");
  }
  // Grid cells of less than a millimetre could overflow their int32 coordinates (types.h).
  static_assert(kMinCellSizeM == 0.001, "the messages say 0.001 m");
  if (!(voxel_leaf_m >= kMinCellSizeM)) return Status::InvalidArgument("preprocess: voxel_leaf_m must be >= 0.001 m");
  if (!(planes.distance_threshold_m > 0.0)) {
    return Status::InvalidArgument("preprocess: planes.distance_threshold_m must be > 0");
  }
  if (planes.max_iterations <= 0 || planes.max_planes < 0) {
    return Status::InvalidArgument("preprocess: planes.max_iterations must be > 0 and max_planes >= 0");
  }
  if (!(planes.axis_tolerance_deg > 0.0 && planes.axis_tolerance_deg < 45.0)) {
    return Status::InvalidArgument("preprocess: planes.axis_tolerance_deg must be in (0, 45)");
  }
  if (planes.min_floor_points <= 0 || planes.min_support_points <= 0 || planes.min_wall_points <= 0) {
    return Status::InvalidArgument("preprocess: planes.min_*_points must be > 0");
  }
  if (!(planes.component_tolerance_m >= kMinCellSizeM)) {
    return Status::InvalidArgument("preprocess: planes.component_tolerance_m must be >= 0.001 m");
  }
  if (planes.ransac_sample_points < 0 || (planes.ransac_sample_points > 0 && planes.ransac_sample_points < 3)) {
    return Status::InvalidArgument("preprocess: planes.ransac_sample_points must be 0 (all points) or >= 3");
  }
  if (planes.random_seed < 0) return Status::InvalidArgument("preprocess: planes.random_seed must be >= 0");
  if (planes.min_piece_points < 1 || !(planes.min_piece_width_m >= 0.0)) {
    return Status::InvalidArgument("preprocess: planes.min_piece_points must be >= 1, min_piece_width_m >= 0");
  }
  if (!(planes.min_piece_fill >= 0.0 && planes.min_piece_fill <= 1.0)) {
    return Status::InvalidArgument("preprocess: planes.min_piece_fill must be in [0, 1]");
  }
  if (outliers.enabled && (outliers.mean_k <= 0 || !(outliers.stddev_mul > 0.0))) {
    return Status::InvalidArgument("preprocess: outliers.mean_k and outliers.stddev_mul must be > 0");
  }
  if (!(outliers.statistic_cell_m == 0.0 || outliers.statistic_cell_m >= kMinCellSizeM) ||
      !std::isfinite(outliers.statistic_cell_m)) {
    return Status::InvalidArgument(
        "preprocess: outliers.statistic_cell_m must be 0 (every point its own statistic) or >= 0.001 m");
  }
  return Status::Ok();
}

StatusOr<PreprocessedFrame> preprocess(const Frame& frame, const PreprocessConfig& config) {
  // "RANSAC found no model" is an expected outcome here (no plane of the
  // requested orientation is left), not an error worth PCL's console line.
  static std::once_flag quiet_pcl;
  std::call_once(quiet_pcl, [] { pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS); });
  PreprocessedFrame out;
  // Hash over voxel coordinates (point_grid.h): pcl::VoxelGrid's voxels and
  // centroids without sorting every point.
  const Cloud voxel_points = backProjectToVoxels(frame, config, out.input_points, out.timings);
  Stopwatch watch;
  const PclCloud::Ptr voxels = pclb::toPcl(voxel_points);  // for PCL's RANSAC
  out.voxel_points = voxels->size();
  out.timings.voxel_ms += watch.lapMs();

  // The floor is searched among the low points only (the map's floor is
  // near z = 0), so a large table top can never hide it; then support
  // surfaces and walls among everything that is left.
  std::vector<Surface> surface_of(voxels->size(), Surface::kNone);
  std::vector<int> low, rest;
  for (int i = 0; i < static_cast<int>(voxels->size()); ++i) {
    ((*voxels)[i].z < config.planes.floor_max_height_m ? low : rest).push_back(i);
  }
  if (!voxels->empty()) {
    removePlanes(voxel_points, voxels, PlaneKind::kFloor, config.planes, config.voxel_leaf_m, low, surface_of);
    const auto high = static_cast<std::ptrdiff_t>(rest.size());
    rest.insert(rest.end(), low.begin(), low.end());
    std::inplace_merge(rest.begin(), rest.begin() + high, rest.end());
    removePlanes(voxel_points, voxels, PlaneKind::kSupport, config.planes, config.voxel_leaf_m, rest, surface_of);
    removePlanes(voxel_points, voxels, PlaneKind::kWall, config.planes, config.voxel_leaf_m, rest, surface_of,
                 &out.walls);
  }
  std::vector<int> support;
  for (int i = 0; i < static_cast<int>(surface_of.size()); ++i) {
    switch (surface_of[static_cast<std::size_t>(i)]) {
      case Surface::kFloor: ++out.floor_points; break;
      case Surface::kWall: ++out.wall_points; break;
      case Surface::kSupport: support.push_back(i); break;
      case Surface::kNone: break;
    }
  }
  out.support_points = pclb::fromPcl(*voxels, support);
  out.timings.planes_ms = watch.lapMs();

  if (config.outliers.enabled && static_cast<int>(rest.size()) > config.outliers.mean_k) {
    out.object_points = pclb::fromPcl(*voxels, statisticalInliers(voxel_points, rest, config.outliers, config.voxel_leaf_m));
  } else {
    out.object_points = pclb::fromPcl(*voxels, rest);
  }
  out.timings.outliers_ms = watch.lapMs();
  return out;
}

}  // namespace semmap
