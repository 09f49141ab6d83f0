// The only file of the benchmark that includes PCL (see reference_pipeline.h
// for what the reference reproduces and what it leaves out).
#include "reference_pipeline.h"

#include <pcl/common/transforms.h>
#include <pcl/console/print.h>
#include <pcl/filters/extract_indices.h>
#include <pcl/filters/project_inliers.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/extract_clusters.h>
#include <pcl/segmentation/sac_segmentation.h>
#include <pcl/surface/convex_hull.h>

#include <algorithm>
#include <boost/geometry.hpp>
#include <boost/geometry/index/rtree.hpp>
#include <chrono>
#include <cmath>
#include <map>
#include <mutex>
#include <optional>
#include <set>

#include "semmap/core/label_policy.h"
#include "semmap/core/likelihood.h"

namespace semmap::bench {
namespace {

using PointT = pcl::PointXYZ;
using PclCloud = pcl::PointCloud<PointT>;
namespace bg = boost::geometry;
namespace bgi = boost::geometry::index;
using BgPoint = bg::model::point<double, 2, bg::cs::cartesian>;
using BgBox = bg::model::box<BgPoint>;
using RtreeEntry = std::pair<BgBox, std::uint64_t>;
using C = ReferenceConfig;

class LapTimer {
 public:
  double lapMs() {
    const auto now = std::chrono::steady_clock::now();
    const double ms = std::chrono::duration<double, std::milli>(now - last_).count();
    last_ = now;
    return ms;
  }

 private:
  std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
};

struct Shapes {
  Polygon2 footprint;
  OrientedBox2 obb;
  Point2 centroid;
};

double signedArea(const Polygon2& p) {
  double twice = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Point2& a = p[i];
    const Point2& b = p[(i + 1) % p.size()];
    twice += a.x * b.y - b.x * a.y;
  }
  return 0.5 * twice;
}

// The PCL convex hull tutorial's recipe: project onto the plane z = 0
// (pcl::ProjectInliers), then pcl::ConvexHull in 2D.
Polygon2 convexHull2d(const PclCloud::ConstPtr& points) {
  if (points->size() < 3) return {};
  auto ground = std::make_shared<pcl::ModelCoefficients>();
  ground->values = {0.0f, 0.0f, 1.0f, 0.0f};
  pcl::ProjectInliers<PointT> project;
  project.setModelType(pcl::SACMODEL_PLANE);
  project.setModelCoefficients(ground);
  project.setInputCloud(points);
  auto flat = std::make_shared<PclCloud>();
  project.filter(*flat);
  pcl::ConvexHull<PointT> hull;
  hull.setDimension(2);
  hull.setInputCloud(flat);
  PclCloud vertices;
  hull.reconstruct(vertices);  // empty (with a PCL error, silenced) for collinear input
  Polygon2 out;
  out.reserve(vertices.size());
  for (const PointT& v : vertices) out.push_back({v.x, v.y});
  if (signedArea(out) < 0.0) std::reverse(out.begin(), out.end());
  return out;
}

Shapes shapesOf(const PclCloud::ConstPtr& points) {
  Shapes s;
  s.footprint = convexHull2d(points);
  if (s.footprint.size() >= 3) {
    s.obb = minAreaRectangle(s.footprint);
    s.centroid = polygonCentroid(s.footprint);
  }
  return s;
}

BgBox envelopeOf(const Polygon2& polygon) {
  BgBox box;
  bg::assign_inverse(box);
  for (const Point2& p : polygon) bg::expand(box, BgPoint(p.x, p.y));
  return box;
}

PclCloud::Ptr voxelGrid(const PclCloud::ConstPtr& in) {
  auto out = std::make_shared<PclCloud>();
  if (in->empty()) return out;
  pcl::VoxelGrid<PointT> grid;
  const auto leaf = static_cast<float>(C::kVoxelLeafM);
  grid.setLeafSize(leaf, leaf, leaf);
  grid.setInputCloud(in);
  grid.filter(*out);
  return out;
}

std::vector<pcl::PointIndices> euclideanClusters(const PclCloud::ConstPtr& cloud) {
  std::vector<pcl::PointIndices> clusters;
  if (static_cast<int>(cloud->size()) < C::kClusterMinPoints) return clusters;
  auto tree = std::make_shared<pcl::search::KdTree<PointT>>();
  tree->setInputCloud(cloud);
  pcl::EuclideanClusterExtraction<PointT> extraction;
  extraction.setClusterTolerance(C::kClusterToleranceM);
  extraction.setMinClusterSize(C::kClusterMinPoints);
  extraction.setMaxClusterSize(C::kClusterMaxPoints);
  extraction.setSearchMethod(tree);
  extraction.setInputCloud(cloud);
  extraction.extract(clusters);  // largest first
  return clusters;
}

PclCloud::Ptr withoutIndices(const PclCloud::Ptr& cloud, const pcl::PointIndices::Ptr& indices) {
  pcl::ExtractIndices<PointT> extract;
  extract.setInputCloud(cloud);
  extract.setIndices(indices);
  extract.setNegative(true);
  auto rest = std::make_shared<PclCloud>();
  extract.filter(*rest);
  return rest;
}

// Repeatedly fits the dominant plane of one orientation (horizontal:
// perpendicular to z; vertical: parallel to z) and removes its inliers from
// `remaining`. Horizontal planes below the floor height are the floor; above
// it, planes of table size are moved to `tables`. Stops at the first plane
// too small to count: RANSAC returns the largest first, so none larger is left.
void removePlanes(PclCloud::Ptr& remaining, bool horizontal, PclCloud& tables) {
  pcl::SACSegmentation<PointT> seg;
  seg.setOptimizeCoefficients(true);
  seg.setModelType(horizontal ? pcl::SACMODEL_PERPENDICULAR_PLANE : pcl::SACMODEL_PARALLEL_PLANE);
  seg.setAxis(Eigen::Vector3f::UnitZ());
  seg.setEpsAngle(C::kPlaneAxisToleranceDeg * M_PI / 180.0);
  seg.setMethodType(pcl::SAC_RANSAC);
  seg.setDistanceThreshold(C::kPlaneDistanceM);
  seg.setMaxIterations(C::kPlaneMaxIterations);
  const int min_points = horizontal ? C::kMinFloorPoints : C::kMinWallPoints;
  for (int plane = 0; plane < C::kMaxPlanes; ++plane) {
    if (static_cast<int>(remaining->size()) < min_points) return;
    auto inliers = std::make_shared<pcl::PointIndices>();
    pcl::ModelCoefficients coefficients;
    seg.setInputCloud(remaining);
    seg.segment(*inliers, coefficients);
    if (static_cast<int>(inliers->indices.size()) < min_points) return;
    if (horizontal) {
      double z_sum = 0.0;
      for (int i : inliers->indices) z_sum += (*remaining)[i].z;
      const bool floor = z_sum / static_cast<double>(inliers->indices.size()) < C::kFloorMaxHeightM;
      if (!floor) {
        if (static_cast<int>(inliers->indices.size()) < C::kMinTablePoints) return;
        for (int i : inliers->indices) tables.push_back((*remaining)[i]);
      }
    }
    remaining = withoutIndices(remaining, inliers);
  }
}

struct RefMapObject {
  std::string label;
  PclCloud::Ptr cloud;  // voxel-filtered, map frame
  Shapes shapes;
  ExistenceHistory existence;
  double likelihood = 0.0;
  int merges = 0;
};

struct Observation {
  std::string label;
  PclCloud::Ptr points;
  Shapes shapes;
};

LikelihoodConfig likelihoodConfig() {
  LikelihoodConfig c;
  c.window_size = C::kLikelihoodWindow;
  c.scale = C::kLikelihoodScale;
  return c;
}

// The paper's deletion rule: L below the threshold after enough observations.
bool paperDeletes(const ExistenceHistory& h, double scale) {
  return h.observations() >= C::kDeleteMinObservations && h.likelihood(scale) < C::kDeleteBelow;
}

}  // namespace

struct ReferencePipeline::State {
  std::map<std::uint64_t, RefMapObject> objects;
  bgi::rtree<RtreeEntry, bgi::rstar<16>> index;  // footprint envelopes
  std::uint64_t next_id = 1;
  // Only to tell table detections (whose points come from the table planes)
  // from the rest; the paper keys the same decision on the label "Table".
  LabelPolicy labels = LabelPolicy::defaults();
  LikelihoodConfig likelihood = likelihoodConfig();

  void indexInsert(std::uint64_t id, const RefMapObject& o) {
    if (o.shapes.footprint.size() >= 3) index.insert({envelopeOf(o.shapes.footprint), id});
  }
  void indexRemove(std::uint64_t id, const RefMapObject& o) {
    if (o.shapes.footprint.size() >= 3) index.remove(RtreeEntry{envelopeOf(o.shapes.footprint), id});
  }

  std::vector<Observation> assign(const Frame& frame, const PclCloud::Ptr& objects,
                                  const std::vector<pcl::PointIndices>& object_clusters, const PclCloud::Ptr& tables,
                                  const std::vector<pcl::PointIndices>& table_clusters) const;
  std::set<std::uint64_t> associate(const std::vector<Observation>& observations);
  void updateLikelihoods(const Polygon2& visible_area, const std::set<std::uint64_t>& hit);
};

ReferencePipeline::ReferencePipeline() : state_(std::make_unique<State>()) {
  // Expected outcomes (no plane left, a collinear hull) are not worth PCL's
  // console lines; core silences PCL the same way.
  static std::once_flag quiet_pcl;
  std::call_once(quiet_pcl, [] { pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS); });
}
ReferencePipeline::~ReferencePipeline() = default;

std::vector<Observation> ReferencePipeline::State::assign(const Frame& frame, const PclCloud::Ptr& objects,
                                                          const std::vector<pcl::PointIndices>& object_clusters,
                                                          const PclCloud::Ptr& tables,
                                                          const std::vector<pcl::PointIndices>& table_clusters) const {
  const CameraProjection camera(frame);
  // Each candidate point's pixel, computed once per pool.
  auto project = [&](const PclCloud& cloud) {
    std::vector<std::optional<CameraProjection::Pixel>> px(cloud.size());
    for (std::size_t i = 0; i < cloud.size(); ++i) px[i] = camera.project(cloud[i].getVector3fMap());
    return px;
  };
  const auto object_px = project(*objects);
  const auto table_px = project(*tables);

  std::vector<Observation> out;
  for (const Detection& d : frame.detections) {
    const bool table = labels.isSupportClass(d.label);
    const PclCloud& pool = table ? *tables : *objects;
    const auto& px = table ? table_px : object_px;
    const auto& clusters = table ? table_clusters : object_clusters;
    // The paper's rule: the cluster with most points inside the box.
    std::vector<int> best_inside;
    for (const pcl::PointIndices& cluster : clusters) {
      std::vector<int> inside;
      for (int i : cluster.indices) {
        if (px[i] && detectionCovers(d, px[i]->u, px[i]->v, frame.intrinsics)) inside.push_back(i);
      }
      if (inside.size() > best_inside.size()) best_inside = std::move(inside);
    }
    if (static_cast<int>(best_inside.size()) < C::kMinObservationPoints) continue;
    Observation obs;
    obs.label = d.label;
    obs.points = std::make_shared<PclCloud>(pool, best_inside);
    obs.shapes = shapesOf(obs.points);
    if (obs.shapes.footprint.size() >= 3) out.push_back(std::move(obs));
  }
  return out;
}

std::set<std::uint64_t> ReferencePipeline::State::associate(const std::vector<Observation>& observations) {
  std::set<std::uint64_t> hit;
  for (const Observation& obs : observations) {
    std::vector<RtreeEntry> candidates;
    index.query(bgi::intersects(envelopeOf(obs.shapes.footprint)), std::back_inserter(candidates));
    std::vector<std::uint64_t> matches;
    for (const RtreeEntry& e : candidates) {
      const RefMapObject& o = objects.at(e.second);
      if (o.label == obs.label && polygonsIntersect(obs.shapes.footprint, o.shapes.footprint)) {
        matches.push_back(e.second);
      }
    }
    std::sort(matches.begin(), matches.end());
    if (matches.empty()) {
      RefMapObject o;
      o.label = obs.label;
      o.cloud = voxelGrid(obs.points);
      o.shapes = shapesOf(o.cloud);
      const std::uint64_t id = next_id++;
      indexInsert(id, o);
      objects.emplace(id, std::move(o));
      hit.insert(id);
      continue;
    }
    // Every overlapping object merges into the oldest with the observation.
    RefMapObject& target = objects.at(matches.front());
    indexRemove(matches.front(), target);
    auto merged = std::make_shared<PclCloud>(*target.cloud);
    *merged += *obs.points;
    for (std::size_t i = 1; i < matches.size(); ++i) {
      RefMapObject& other = objects.at(matches[i]);
      *merged += *other.cloud;
      indexRemove(matches[i], other);
      objects.erase(matches[i]);
      hit.erase(matches[i]);
    }
    target.cloud = voxelGrid(merged);
    if (++target.merges > C::kRefineAfterMerges) {
      // Refinement as the paper's reference code does it: re-cluster and
      // keep only the largest cluster (the rest is discarded).
      const std::vector<pcl::PointIndices> parts = euclideanClusters(target.cloud);
      if (!parts.empty()) target.cloud = std::make_shared<PclCloud>(*target.cloud, parts.front().indices);
      target.merges = 0;
    }
    target.shapes = shapesOf(target.cloud);
    indexInsert(matches.front(), target);
    hit.insert(matches.front());
  }
  return hit;
}

void ReferencePipeline::State::updateLikelihoods(const Polygon2& visible_area, const std::set<std::uint64_t>& hit) {
  std::set<std::uint64_t> visible;
  if (visible_area.size() >= 3) {
    std::vector<RtreeEntry> candidates;
    index.query(bgi::intersects(envelopeOf(visible_area)), std::back_inserter(candidates));
    for (const RtreeEntry& e : candidates) {
      if (polygonContains(visible_area, objects.at(e.second).shapes.centroid)) visible.insert(e.second);
    }
  }
  std::set<std::uint64_t> touched = hit;
  touched.insert(visible.begin(), visible.end());
  for (std::uint64_t id : touched) {
    auto it = objects.find(id);
    if (it == objects.end()) continue;
    RefMapObject& o = it->second;
    o.existence.record(hit.count(id) > 0, likelihood.window_size);
    o.likelihood = o.existence.likelihood(likelihood.scale);
    if (paperDeletes(o.existence, likelihood.scale)) {
      indexRemove(id, o);
      objects.erase(it);
    }
  }
}

ReferenceTimings ReferencePipeline::apply(const Frame& frame) {
  ReferenceTimings t;
  LapTimer total, lap;

  // Depth -> camera-frame cloud within the sensor range -> map frame.
  const PinholeIntrinsics& k = frame.intrinsics;
  const DepthView depth(frame);
  PclCloud camera_points;
  camera_points.reserve(static_cast<std::size_t>(k.width) * k.height);
  for (int v = 0; v < k.height; ++v) {
    for (int u = 0; u < k.width; ++u) {
      const float z = depth.depthAt(u, v);
      if (z < C::kMinRangeM || z > C::kMaxRangeM) continue;  // also drops 0 = no measurement
      camera_points.push_back(
          PointT(static_cast<float>((u - k.cx) * z / k.fx), static_cast<float>((v - k.cy) * z / k.fy), z));
    }
  }
  auto frame_points = std::make_shared<PclCloud>();
  pcl::transformPointCloud(camera_points, *frame_points, frame.T_map_camera.cast<float>());
  t.transform_ms = lap.lapMs();

  PclCloud::Ptr remaining = voxelGrid(frame_points);
  t.voxel_grid_ms = lap.lapMs();

  auto tables = std::make_shared<PclCloud>();
  removePlanes(remaining, /*horizontal=*/true, *tables);
  removePlanes(remaining, /*horizontal=*/false, *tables);
  t.planes_ms = lap.lapMs();

  auto objects = std::make_shared<PclCloud>();
  if (static_cast<int>(remaining->size()) > C::kOutlierMeanK) {
    pcl::StatisticalOutlierRemoval<PointT> sor;
    sor.setInputCloud(remaining);
    sor.setMeanK(C::kOutlierMeanK);
    sor.setStddevMulThresh(C::kOutlierStddevMul);
    sor.filter(*objects);
  } else {
    objects = remaining;
  }
  t.outliers_ms = lap.lapMs();
  t.preprocess_ms = t.voxel_grid_ms + t.planes_ms + t.outliers_ms;

  const std::vector<pcl::PointIndices> object_clusters = euclideanClusters(objects);
  const bool wants_tables = std::any_of(frame.detections.begin(), frame.detections.end(),
                                        [&](const Detection& d) { return state_->labels.isSupportClass(d.label); });
  const std::vector<pcl::PointIndices> table_clusters =
      wants_tables ? euclideanClusters(tables) : std::vector<pcl::PointIndices>{};
  t.segmentation_ms = lap.lapMs();

  const std::vector<Observation> observations = state_->assign(frame, objects, object_clusters, tables, table_clusters);
  t.assignment_ms = lap.lapMs();

  const std::set<std::uint64_t> hit = state_->associate(observations);
  t.association_ms = lap.lapMs();

  const Polygon2 visible_area = convexHull2d(frame_points);
  t.visible_area_ms = lap.lapMs();
  state_->updateLikelihoods(visible_area, hit);
  t.likelihood_ms = t.visible_area_ms + lap.lapMs();
  t.total_ms = total.lapMs();
  return t;
}

std::vector<ReferenceObject> ReferencePipeline::objects() const {
  std::vector<ReferenceObject> out;
  for (const auto& [id, o] : state_->objects) {
    out.push_back({id, o.label, o.shapes.footprint, o.shapes.obb, o.likelihood, o.cloud->size()});
  }
  return out;
}

}  // namespace semmap::bench
