#include "semmap/core/mapper.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <set>

#include "geometry_adapters.h"
#include "semmap/core/cloud_filters.h"
#include "semmap/core/evidence.h"
#include "semmap/core/shapes.h"
#include "stopwatch.h"
#include "support_planes.h"

namespace semmap {

Status AssociationConfig::validate() const {
  if (!(merge_voxel_leaf_m >= kMinCellSizeM)) {
    return Status::InvalidArgument("association: merge_voxel_leaf_m must be >= 0.001 m");
  }
  if (!(min_merge_cover > 0.0 && min_merge_cover <= 1.0)) {
    return Status::InvalidArgument("association: min_merge_cover must be in (0, 1]");
  }
  return Status::Ok();
}

Status FlatObjectConfig::validate() const {
  if (!(min_plane_fraction > 0.0 && min_plane_fraction <= 1.0)) {
    return Status::InvalidArgument("flat_objects: min_plane_fraction must be in (0, 1]");
  }
  if (!(max_height_m >= 0.0) || !std::isfinite(max_height_m)) {
    return Status::InvalidArgument("flat_objects: max_height_m must be >= 0");
  }
  return Status::Ok();
}

Status MapperConfig::validate() const {
  SEMMAP_RETURN_IF_ERROR(limits.validate());
  SEMMAP_RETURN_IF_ERROR(preprocess.validate());
  SEMMAP_RETURN_IF_ERROR(clustering.validate());
  SEMMAP_RETURN_IF_ERROR(assignment.validate());
  SEMMAP_RETURN_IF_ERROR(association.validate());
  SEMMAP_RETURN_IF_ERROR(flat_objects.validate());
  SEMMAP_RETURN_IF_ERROR(walls.validate());
  SEMMAP_RETURN_IF_ERROR(evidence.validate());
  SEMMAP_RETURN_IF_ERROR(refinement.validate());
  SEMMAP_RETURN_IF_ERROR(existence.validate());
  SEMMAP_RETURN_IF_ERROR(visibility.validate());
  return labels.validate();
}

namespace {

// A split-off part's share of its object's per-robot sightings: the part's
// observations divided among the robots in proportion to their counts, the
// largest remainders rounded up, so that the counts add up to the part's
// total (and keep adding up when it merges back) instead of drifting by a
// rounding with every split; at least one each, since the robot did see it
// (a part observed less often than the object has robots then counts more
// observations than the part's own estimate: the caller takes their sum).
std::map<std::string, Sighting> shareOfSightings(const std::map<std::string, Sighting>& whole,
                                                 std::uint64_t part_observations) {
  std::map<std::string, Sighting> part = whole;
  std::uint64_t whole_sum = 0;
  for (const auto& [robot, sighting] : whole) whole_sum += sighting.observations;
  if (whole_sum == 0) return part;
  std::vector<std::pair<double, Sighting*>> remainders;  // robot order: ties go to the first
  std::uint64_t assigned = 0;
  for (auto& [robot, sighting] : part) {
    const double exact =
        static_cast<double>(part_observations) * static_cast<double>(sighting.observations) / static_cast<double>(whole_sum);
    sighting.observations = static_cast<std::uint64_t>(std::floor(exact));
    assigned += sighting.observations;
    remainders.emplace_back(exact - std::floor(exact), &sighting);
  }
  std::stable_sort(remainders.begin(), remainders.end(),
                   [](const auto& a, const auto& b) { return a.first > b.first; });
  for (std::size_t i = 0; assigned < part_observations && i < remainders.size(); ++i, ++assigned) {
    ++remainders[i].second->observations;
  }
  for (auto& [robot, sighting] : part) sighting.observations = std::max<std::uint64_t>(1, sighting.observations);
  return part;
}

}  // namespace

StatusOr<Mapper> Mapper::create(MapperConfig config) {
  SEMMAP_RETURN_IF_ERROR(config.validate());
  return Mapper(std::move(config));
}

StatusOr<Mapper> Mapper::restore(MapperConfig config, ObjectMap objects, std::uint64_t map_version,
                                 std::uint64_t frames_applied, std::vector<RememberedWall> walls) {
  SEMMAP_ASSIGN_OR_RETURN(Mapper mapper, create(std::move(config)));
  mapper.map_ = std::move(objects);
  mapper.walls_.restore(std::move(walls));
  mapper.map_version_ = map_version;
  mapper.frames_applied_ = frames_applied;
  return mapper;
}

void Mapper::deferClouds(CloudSource source) {
  cloud_source_ = std::move(source);
  awaiting_cloud_.clear();
  awaiting_cloud_.reserve(map_.size());
  for (const auto& [id, o] : map_.objects()) awaiting_cloud_.insert(id.value);
}

bool Mapper::attachCloud(ObjectId id, EvidenceCloud cloud) {
  if (awaiting_cloud_.erase(id.value) == 0) return false;
  const MapObject* stored = map_.find(id);
  if (!stored) return false;
  if (stored->cloud.size() == 0 && cloud.size() == 0) return true;  // nothing to give: no copy of the object
  MapObject with_cloud = *stored;
  with_cloud.cloud = std::move(cloud);
  return map_.replace(std::move(with_cloud));
}

Status Mapper::readAwaitedClouds(const Box2& reach) {
  std::vector<ObjectId> wanted;
  for (ObjectId id : map_.envelopeIntersects(reach)) {
    if (awaiting_cloud_.count(id.value)) wanted.push_back(id);
  }
  if (wanted.empty()) return Status::Ok();
  if (!cloud_source_) return Status::Internal("the map awaits point clouds but has no store to read them from");
  SEMMAP_ASSIGN_OR_RETURN(StoredClouds clouds, cloud_source_(wanted));
  for (auto& [id, cloud] : clouds) attachCloud(id, std::move(cloud));
  for (ObjectId id : wanted) {
    if (awaiting_cloud_.count(id.value)) {
      return Status::DataLoss("object " + std::to_string(id.value) + " has no stored point cloud");
    }
  }
  return Status::Ok();
}

namespace {

// The square around the camera within which a frame can miss objects.
Box2 cameraRangeBox(const Frame& frame, double range_m) {
  const Point2 eye{frame.T_map_camera(0, 3), frame.T_map_camera(1, 3)};
  return {{eye.x - range_m, eye.y - range_m}, {eye.x + range_m, eye.y + range_m}};
}

// The xy box of `points` (inverted if none).
Box2 xyBox(const Cloud& points) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  Box2 box{{kInf, kInf}, {-kInf, -kInf}};
  for (const Eigen::Vector3f& p : points) {
    box.min.x = std::min(box.min.x, static_cast<double>(p.x()));
    box.min.y = std::min(box.min.y, static_cast<double>(p.y()));
    box.max.x = std::max(box.max.x, static_cast<double>(p.x()));
    box.max.y = std::max(box.max.y, static_cast<double>(p.y()));
  }
  return box;
}

// The xy box of the frame's object and support points (inverted if none).
Box2 pointsBox(const PreprocessedFrame& pre) {
  const Box2 a = xyBox(pre.object_points), b = xyBox(pre.support_points);
  return {{std::min(a.min.x, b.min.x), std::min(a.min.y, b.min.y)},
          {std::max(a.max.x, b.max.x), std::max(a.max.y, b.max.y)}};
}

// What a frame can change: the objects in its camera's range (hits, misses)
// and those its observations overlap (merges), whose envelopes meet the
// points' box.
Box2 reachOf(const Frame& frame, double range_m, const Box2& points_box) {
  Box2 box = cameraRangeBox(frame, range_m);
  box.min.x = std::min(box.min.x, points_box.min.x);
  box.min.y = std::min(box.min.y, points_box.min.y);
  box.max.x = std::max(box.max.x, points_box.max.x);
  box.max.y = std::max(box.max.y, points_box.max.y);
  return box;
}

// A cluster is a strip of a remembered wall when at least this share of its
// points lies on or just behind the wall: then it is more wall than anything.
constexpr double kMinStripShare = 0.5;

// Where the observation's clusters end (one cluster when it says none, or
// says what cannot be: PreparedFrame comes from the caller).
std::vector<std::size_t> clusterEnds(const Observation& obs) {
  const std::vector<std::size_t>& ends = obs.cluster_ends;
  const bool valid = !ends.empty() && ends.back() == obs.points.size() && std::is_sorted(ends.begin(), ends.end());
  return valid ? ends : std::vector<std::size_t>{obs.points.size()};
}

// The observation with the points `keep` marks, its clusters' ends moved
// along (a cluster left empty is dropped).
Observation keptPoints(const Observation& obs, const std::vector<bool>& keep) {
  Observation out = obs;
  out.points.clear();
  out.cluster_ends.clear();
  std::size_t begin = 0;
  for (const std::size_t end : clusterEnds(obs)) {
    const std::size_t kept_before = out.points.size();
    for (std::size_t i = begin; i < end; ++i) {
      if (keep[i]) out.points.push_back(obs.points[i]);
    }
    if (out.points.size() > kept_before) out.cluster_ends.push_back(out.points.size());
    begin = end;
  }
  return out;
}

}  // namespace

// The bookkeeping of one frame's changes to the map: which objects were
// created, touched or removed, and which were observed (hit).
class Mapper::FrameUpdate {
 public:
  // `map_version`: the map's version once this frame has changed it.
  FrameUpdate(ObjectMap& map, const MapperConfig& config, const WallMemory& walls, const Frame& frame,
              const std::vector<Observation>& observations, std::uint64_t map_version)
      : map_(map),
        config_(config),
        walls_(walls),
        frame_(frame),
        depth_(frame),
        time_s_(frame.timestamp_s),
        map_version_(map_version) {
    std::vector<bool> observed(frame.detections.size(), false);
    for (const Observation& obs : observations) observed[obs.detection_index] = true;
    for (std::size_t i = 0; i < observed.size(); ++i) {
      if (!observed[i]) pointless_detections_.push_back(i);
    }
  }

  void associate(const Observation& given) {
    const std::optional<Observation> trimmed = withoutRememberedStructure(given);
    const Observation& obs = trimmed ? *trimmed : given;
    if (liesFlatOnASupport(obs)) {
      if (const std::optional<Observation> flat = flatObservation(obs.detection_index)) {
        associate(*flat);
        return;
      }
    }
    const auto min_points = static_cast<std::size_t>(config_.assignment.min_observation_points);
    if (obs.points.size() < min_points) {
      pointless_detections_.push_back(obs.detection_index);
      if (given.points.size() >= min_points) stripped_detections_.insert(obs.detection_index);
      return;
    }
    ObjectShapes shapes = computeShapes(obs.points, kVoxelHullInsetPerLeaf * config_.preprocess.voxel_leaf_m);
    if (shapes.footprint.size() < 3 || tooLargeFor(obs.label, shapes)) {
      // A line or a point has no footprint to associate; an object larger
      // than its class can be is another's points under this label. Neither
      // is a miss, nor a flat object's box.
      pointless_detections_.push_back(obs.detection_index);
      refused_detections_.insert(obs.detection_index);
      return;
    }
    std::vector<ObjectId> matches = matchesOf(obs, shapes);
    // The merged object keeps the oldest id (planners hold ids).
    std::sort(matches.begin(), matches.end());
    if (matches.empty()) {
      MapObject o;
      o.label = obs.label;
      o.label_scores[obs.label] = obs.score;
      o.cloud = singleObservation(voxelDownsample(obs.points, config_.association.merge_voxel_leaf_m));
      o.shapes = std::move(shapes);
      o.belief = ExistenceBelief::born(config_.existence.forLabel(obs.label));
      o.version = 1;
      o.last_changed_map_version = map_version_;
      o.first_seen_s = o.last_seen_s = time_s_;
      const ObjectId id = map_.insert(std::move(o));
      created_.insert(id);
      hit_.insert(id);
      observed_by_.emplace(id, obs.detection_index);
      return;
    }
    // The best match and the pieces the observation covers become one.
    const double leaf = config_.association.merge_voxel_leaf_m;
    const Cloud observed = voxelDownsample(obs.points, leaf);
    const Detection& detection = frame_.detections[obs.detection_index];
    auto evidenceOf = [&](EvidenceCloud c) {
      recordContradictions(c, observed, leaf, frame_, detection, depth_, config_.evidence);
      if (obs.on_support_plane) recordOutsideDetection(c, frame_, detection, depth_, config_.evidence);
      return c;
    };
    MapObject merged = *map_.find(matches.front());
    // merged.cloud is replaced below: its evidence is taken, not copied.
    EvidenceCloud cloud = fuseEvidence(evidenceOf(std::move(merged.cloud)), singleObservation(observed), leaf);
    merged.label_scores[obs.label] += obs.score;
    for (std::size_t i = 1; i < matches.size(); ++i) {
      const MapObject& other = *map_.find(matches[i]);
      cloud = fuseEvidence(cloud, evidenceOf(other.cloud), leaf);
      absorbRecords(merged, other);
      erase(matches[i]);
    }
    merged.cloud = std::move(cloud);
    merged.shapes = shapesOf(merged.cloud);
    merged.label = bestLabel(merged.label_scores);
    merged.merges_since_refinement += 1;
    // Robots' frames arrive interleaved, not in timestamp order: first and
    // last seen are the extremes, not the latest frame's time.
    merged.first_seen_s = std::min(merged.first_seen_s, time_s_);
    merged.last_seen_s = std::max(merged.last_seen_s, time_s_);
    replace(std::move(merged));
    hit_.insert(matches.front());
    observed_by_.emplace(matches.front(), obs.detection_index);
  }

  // Everything but the cloud and shapes of `other` merging into `merged`.
  static void absorbRecords(MapObject& merged, const MapObject& other) {
    for (const auto& [label, score] : other.label_scores) merged.label_scores[label] += score;
    merged.belief.mergeWith(other.belief);
    merged.total_observations += other.total_observations;
    merged.first_seen_s = std::min(merged.first_seen_s, other.first_seen_s);
    merged.last_seen_s = std::max(merged.last_seen_s, other.last_seen_s);
    for (const auto& [robot, sighting] : other.seen_by) {
      auto [it, added] = merged.seen_by.emplace(robot, sighting);
      if (added) continue;
      it->second.first_seen_s = std::min(it->second.first_seen_s, sighting.first_seen_s);
      it->second.last_seen_s = std::max(it->second.last_seen_s, sighting.last_seen_s);
      it->second.observations += sighting.observations;
    }
    std::vector<ObjectId> apart;
    std::set_union(merged.seen_apart.begin(), merged.seen_apart.end(), other.seen_apart.begin(),
                   other.seen_apart.end(), std::back_inserter(apart));
    std::erase(apart, merged.id);
    std::erase(apart, other.id);
    merged.seen_apart = std::move(apart);
  }

  // Parts of one object seen in different frames (a chair's seat, the top
  // of its backrest) never overlap, so association never joins them. A box
  // does, in a frame that sees both: after the frame's observations, an
  // object a box observed takes the same-class objects that no box observed
  // in this frame, that are mostly inside its box where the frame sees them,
  // that no frame ever showed apart from it (two boxes in one frame), and
  // whose union with it still fits the class's size limit (classes without
  // one are never joined this way).
  void joinPieces() {
    recordSeenApart();
    const std::map<ObjectId, std::size_t> observed = observed_by_;  // join() changes observed_by_
    for (const auto& [id, detection_index] : observed) {
      const MapObject* whole = map_.find(id);
      const SizeLimit* limit = whole ? config_.labels.sizeLimit(whole->label) : nullptr;
      if (!limit) continue;
      ObjectId survivor = id;
      for (ObjectId piece : piecesOf(*whole, frame_.detections[detection_index], *limit)) {
        // What it has become so far must still fit with the next piece.
        const MapObject& current = *map_.find(survivor);
        const MapObject& next = *map_.find(piece);
        if (apart(current, next) || !fitsTogether(current, next, *limit)) continue;
        survivor = join(survivor, piece);
      }
    }
  }

  // The two objects as one, under the older id (planners hold ids); the
  // result counts as observed in this frame. Returns the surviving id.
  ObjectId join(ObjectId a, ObjectId b) {
    const ObjectId keep = std::min(a, b), gone = std::max(a, b);
    MapObject joined = *map_.find(keep);
    const MapObject& other = *map_.find(gone);
    joined.cloud = fuseEvidence(joined.cloud, other.cloud, config_.association.merge_voxel_leaf_m);
    absorbRecords(joined, other);
    joined.shapes = shapesOf(joined.cloud);
    joined.label = bestLabel(joined.label_scores);
    const auto observer = observed_by_.find(a);
    const std::size_t detection_index = observer->second;
    erase(gone);
    replace(std::move(joined));
    hit_.insert(keep);
    observed_by_[keep] = detection_index;
    return keep;
  }

  // Objects that two boxes of this frame stand for are two: each remembers
  // the other (associable ones within the class's size of each other). A
  // box stands for the object it observed, and a box whose points were all
  // remembered structure (a strip of a wall) for an object whose centre it
  // covers when the other box does not.
  void recordSeenApart() {
    const CameraProjection camera(frame_);
    const std::vector<std::pair<ObjectId, std::size_t>> seen = objectsOfTheBoxes(camera);
    const std::size_t observed = observed_by_.size();
    for (std::size_t i = 0; i < observed; ++i) {
      for (std::size_t j = i + 1; j < seen.size(); ++j) {
        if (seen[i].second == seen[j].second) continue;
        const MapObject* a = map_.find(seen[i].first);
        const MapObject* b = map_.find(seen[j].first);
        if (!a || !b || !config_.labels.canAssociate(a->label, b->label)) continue;
        if (j >= observed && (centreCovered(frame_.detections[seen[j].second], *a, camera) ||
                              centreCovered(frame_.detections[seen[i].second], *b, camera))) {
          continue;
        }
        const SizeLimit* la = config_.labels.sizeLimit(a->label);
        const SizeLimit* lb = config_.labels.sizeLimit(b->label);
        if (!la && !lb) continue;
        const double reach = std::max(la ? la->max_extent_m : 0.0, lb ? lb->max_extent_m : 0.0);
        if (polygonDistance(a->shapes.footprint, b->shapes.footprint) > reach) continue;
        markApart(*a, b->id);
        markApart(*map_.find(seen[j].first), seen[i].first);
      }
    }
  }

  // (object, detection) for the objects this frame's boxes stand for: the
  // observed ones first, then those of the stripped boxes.
  std::vector<std::pair<ObjectId, std::size_t>> objectsOfTheBoxes(const CameraProjection& camera) const {
    std::vector<std::pair<ObjectId, std::size_t>> seen(observed_by_.begin(), observed_by_.end());
    for (const std::size_t i : stripped_detections_) {
      for (const ObjectId id : centresCoveredBy(frame_.detections[i], camera)) {
        if (!observed_by_.count(id)) seen.emplace_back(id, i);
      }
    }
    return seen;
  }

  // The objects of the box's class whose centre it covers in the image.
  std::vector<ObjectId> centresCoveredBy(const Detection& d, const CameraProjection& camera) const {
    std::vector<ObjectId> out;
    for (ObjectId id : map_.envelopeIntersects(cameraRangeBox(frame_, config_.preprocess.max_range_m))) {
      const MapObject& o = *map_.find(id);
      if (config_.labels.canAssociate(d.label, o.label) && centreCovered(d, o, camera)) out.push_back(id);
    }
    return out;
  }

  static bool centreCovered(const Detection& d, const MapObject& o, const CameraProjection& camera) {
    const auto centre = camera.project(o.shapes.centroid_3d.cast<float>());
    return centre && detectionCovers(d, centre->u, centre->v, camera.intrinsics());
  }

  void markApart(const MapObject& current, ObjectId other) {
    const auto at = std::lower_bound(current.seen_apart.begin(), current.seen_apart.end(), other);
    if (at != current.seen_apart.end() && *at == other) return;
    MapObject o = current;
    o.seen_apart.insert(o.seen_apart.begin() + (at - current.seen_apart.begin()), other);
    replace(std::move(o));
  }

  static bool apart(const MapObject& a, const MapObject& b) {
    return std::binary_search(a.seen_apart.begin(), a.seen_apart.end(), b.id) ||
           std::binary_search(b.seen_apart.begin(), b.seen_apart.end(), a.id);
  }

  std::vector<ObjectId> piecesOf(const MapObject& whole, const Detection& d, const SizeLimit& limit) const {
    const geo::Box env = geo::envelope(whole.shapes.footprint);
    const double r = limit.max_extent_m;
    const CameraProjection camera(frame_);
    std::vector<ObjectId> out;
    for (ObjectId id : map_.envelopeIntersects({{env.min_corner().x - r, env.min_corner().y - r},
                                                {env.max_corner().x + r, env.max_corner().y + r}})) {
      if (id == whole.id || hit_.count(id)) continue;
      const MapObject& o = *map_.find(id);
      if (!config_.labels.canAssociate(whole.label, o.label) || apart(whole, o)) continue;
      if (!fitsTogether(whole, o, limit) || !boxHolds(d, o, camera)) continue;
      out.push_back(id);
    }
    return out;
  }

  static bool fitsTogether(const MapObject& a, const MapObject& b, const SizeLimit& limit) {
    return fitsTogether(a.shapes, b.shapes, limit);
  }

  static bool fitsTogether(const ObjectShapes& a, const ObjectShapes& b, const SizeLimit& limit) {
    std::vector<Point2> corners = a.footprint;
    corners.insert(corners.end(), b.footprint.begin(), b.footprint.end());
    const OrientedBox2 box = minAreaRectangle(convexHull(corners));
    const double z_min = std::min(a.z_min_m, b.z_min_m);
    const double z_max = std::max(a.z_max_m, b.z_max_m);
    return std::max(box.length_m, box.width_m) <= limit.max_extent_m && z_max - z_min <= limit.max_height_m;
  }

  // What the frame tells about `points` and the detection: not enough of
  // them seen (at least the points an observation needs), most of what it
  // sees inside the box, or outside it.
  enum class BoxSight { kUnseen, kInside, kOutside };
  BoxSight boxSight(const Detection& d, const Cloud& points, const CameraProjection& camera) const {
    const std::size_t n = points.size();
    const std::size_t stride = std::max<std::size_t>(1, n / static_cast<std::size_t>(config_.visibility.max_samples));
    std::size_t seen = 0, held = 0;
    for (std::size_t i = 0; i < n; i += stride) {
      const auto px = camera.project(points[i]);
      if (!px || !seesSurface(camera, points[i])) continue;
      ++seen;
      held += detectionCovers(d, px->u, px->v, frame_.intrinsics) ? 1 : 0;
    }
    if (seen < static_cast<std::size_t>(config_.assignment.min_observation_points)) return BoxSight::kUnseen;
    return static_cast<double>(held) >= config_.association.min_merge_cover * static_cast<double>(seen)
               ? BoxSight::kInside
               : BoxSight::kOutside;
  }
  bool boxHolds(const Detection& d, const MapObject& o, const CameraProjection& camera) const {
    return boxSight(d, o.cloud.points, camera) == BoxSight::kInside;
  }

  // Detections that yielded no points get an observation from their box's
  // rays on a mapped table top, where that explains them (FlatObjectConfig).
  void associateFlatObjects() {
    if (!config_.flat_objects.enabled) return;
    const std::vector<std::size_t> pointless = std::move(pointless_detections_);
    pointless_detections_.clear();
    for (std::size_t i : pointless) {
      const std::optional<Observation> flat =
          refused_detections_.count(i) ? std::nullopt : flatObservation(i);
      if (flat) {
        associate(*flat);
      } else {
        pointless_detections_.push_back(i);
      }
    }
  }

  // Hits for observed objects; misses for unobserved objects that the frame
  // should have seen; deletion of objects whose existence fell too low.
  void updateLikelihoods() {
    const Frame& frame = frame_;
    const CameraProjection camera(frame);
    // What preprocessing cannot observe can be no miss: same depth range.
    const SensorRange sensor{config_.preprocess.min_range_m, config_.preprocess.max_range_m};
    std::set<ObjectId> candidates(hit_.begin(), hit_.end());
    for (ObjectId id : map_.envelopeIntersects(cameraRangeBox(frame, sensor.max_m))) candidates.insert(id);
    for (ObjectId id : candidates) {
      const MapObject* current = map_.find(id);
      if (!current) continue;
      const bool hit = hit_.count(id) > 0;
      if (!hit && (visibleFraction(current->cloud.points, camera, depth_, sensor, config_.visibility) <
                       config_.visibility.min_visible_fraction ||
                   coveredByPointlessDetection(*current, camera))) {
        continue;  // not expected to be observed: the likelihood stays as it is
      }
      MapObject o = *current;
      const LikelihoodConfig& lc = config_.existence.forLabel(o.label);
      o.existence.record(hit, lc.window_size);
      o.likelihood = o.existence.likelihood(lc.scale);
      o.belief.update(hit, lc);
      if (hit) {
        o.total_observations += 1;
        auto sighting = o.seen_by.try_emplace(frame.robot_id, Sighting{time_s_, time_s_, 0}).first;
        sighting->second.first_seen_s = std::min(sighting->second.first_seen_s, time_s_);
        sighting->second.last_seen_s = std::max(sighting->second.last_seen_s, time_s_);
        sighting->second.observations += 1;
      }
      if (o.belief.shouldDelete(lc)) {
        erase(id);
      } else {
        replace(std::move(o));
      }
    }
  }

  void refine() {
    if (!config_.refinement.enabled) return;
    std::vector<ObjectId> due;
    for (ObjectId id : hit_) {
      const MapObject* o = map_.find(id);
      if (o && o->merges_since_refinement > config_.refinement.max_merges) due.push_back(id);
    }
    for (ObjectId id : due) {
      MapObject o = *map_.find(id);
      o.merges_since_refinement = 0;
      const std::vector<std::vector<int>> parts =
          splitByTheBox(separateParts(o.cloud.points, config_.refinement.clustering), o);
      if (parts.empty()) {  // nothing is large enough on its own: keep the object as it is
        replace(std::move(o));
        continue;
      }
      for (std::size_t i = 1; i < parts.size(); ++i) {
        MapObject split = o;
        split.cloud = o.cloud.subset(parts[i]);
        split.shapes = shapesOf(split.cloud);
        // A split-off part was observed at least as often as its best-observed
        // voxel; copying the whole object's count would inflate the sum every
        // time the part merges back.
        const std::uint64_t part_observations = split.cloud.mostObservations();
        split.seen_by = shareOfSightings(o.seen_by, part_observations);
        std::uint64_t robots_observations = 0;
        for (const auto& [robot, sighting] : split.seen_by) robots_observations += sighting.observations;
        split.total_observations = robots_observations > 0 ? robots_observations : part_observations;
        // A part was one object's until now: a new hypothesis, observed once.
        const LikelihoodConfig& lc = config_.existence.forLabel(split.label);
        split.belief = ExistenceBelief::born(lc);
        split.belief.update(true, lc);
        split.version = 1;
        split.last_changed_map_version = map_version_;
        const ObjectId new_id = map_.insert(std::move(split));
        created_.insert(new_id);
      }
      o.cloud = o.cloud.subset(parts.front());
      o.shapes = shapesOf(o.cloud);
      replace(std::move(o));
    }
  }

  // Of the parts of `o` (biggest first), those the frame shows apart: seen
  // outside the box that observed `o` in this frame. The others stay with
  // the biggest: a part the box holds is the same object to the detector
  // (a screen whose glossy middle has no depth), and one the frame does not
  // see gives no evidence. Biggest first.
  std::vector<std::vector<int>> splitByTheBox(std::vector<std::vector<int>> parts, const MapObject& o) const {
    const auto observer = observed_by_.find(o.id);
    if (parts.size() < 2 || observer == observed_by_.end()) return parts;
    const Detection& d = frame_.detections[observer->second];
    const CameraProjection camera(frame_);
    std::vector<std::vector<int>> out(1, std::move(parts.front()));
    for (std::size_t i = 1; i < parts.size(); ++i) {
      if (boxSight(d, o.cloud.subset(parts[i]).points, camera) == BoxSight::kOutside) {
        out.push_back(std::move(parts[i]));
      } else {
        out.front().insert(out.front().end(), parts[i].begin(), parts[i].end());
      }
    }
    std::sort(out.front().begin(), out.front().end());
    return out;
  }

  ChangeSet changes() const {
    ChangeSet c;
    for (ObjectId id : created_) c.created.push_back({id, map_.find(id)->version});
    for (ObjectId id : updated_) c.updated.push_back({id, map_.find(id)->version});
    for (const auto& [id, version] : removed_) c.removed.push_back({id, version});
    return c;
  }

 private:
  ObjectShapes shapesOf(const EvidenceCloud& cloud) const {
    return computeShapes(shapePoints(cloud, config_.evidence),
                         kVoxelHullInsetPerLeaf * config_.association.merge_voxel_leaf_m);
  }

  // The observation of a flat object under detection `index`: the plane
  // samples inside its box's quadrilateral on the table top that explains
  // the box best; nullopt if none does.
  std::optional<Observation> flatObservation(std::size_t index) const {
    const Detection& d = frame_.detections[index];
    if (config_.labels.isSupportClass(d.label)) return std::nullopt;
    std::optional<Observation> best;
    for (ObjectId id : map_.envelopeIntersects(cameraRangeBox(frame_, config_.preprocess.max_range_m))) {
      const MapObject& s = *map_.find(id);
      if (!s.belief.confirmed() || !config_.labels.isSupportClass(s.label)) continue;
      Cloud samples = planeSamples(d, s);
      if (samples.size() < static_cast<std::size_t>(config_.assignment.min_observation_points)) continue;
      if (best && best->points.size() >= samples.size()) continue;
      best = Observation{index, d.label, d.score, std::move(samples), true, {}};
    }
    return best;
  }

  // The box's corner rays on the support's top, sampled at the merge voxel
  // size inside the support's footprint; empty unless the depth agrees with
  // the plane at min_plane_fraction of the samples (those are kept).
  Cloud planeSamples(const Detection& d, const MapObject& support) const {
    const double top = support.shapes.centroid_3d.z();
    const std::optional<Polygon2> quad = support::boxOnPlane(frame_, d.box, top, config_.preprocess.max_range_m);
    if (!quad) return {};
    const CameraProjection camera(frame_);
    support::PlaneSamples samples =
        support::samplePlane(*quad, support.shapes.footprint, top, config_.association.merge_voxel_leaf_m,
                             [&](const Eigen::Vector3f& p) { return seesSurface(camera, p); });
    const double needed = config_.flat_objects.min_plane_fraction * static_cast<double>(samples.tested);
    return static_cast<double>(samples.accepted.size()) < needed ? Cloud{} : std::move(samples.accepted);
  }

  bool seesSurface(const CameraProjection& camera, const Eigen::Vector3f& p) const {
    return semmap::seesSurface(camera, depth_, p, config_.evidence.surface_tolerance_m);
  }

  // Structure memory: strips of remembered walls and the bands of
  // remembered table tops and walls are removed from the observation.
  // nullopt when nothing is removed.
  std::optional<Observation> withoutRememberedStructure(const Observation& obs) const {
    if (obs.on_support_plane) return std::nullopt;
    std::vector<bool> keep = offRememberedWalls(obs);
    keepOffRememberedSupports(obs, keep);
    if (std::all_of(keep.begin(), keep.end(), [](bool k) { return k; })) return std::nullopt;
    return keptPoints(obs, keep);
  }

  // A cluster with at least kMinStripShare of its points on or just behind
  // a remembered wall is a strip of it that this frame's RANSAC missed
  // (beside a television, over a sink): it goes whole, also the points a
  // wall's band leaves over. Of the other clusters, the points in a wall's
  // band go.
  std::vector<bool> offRememberedWalls(const Observation& obs) const {
    const std::vector<WallMemory::Contact> contact =
        walls_.contactOf(obs.points, frame_.T_map_camera.block<3, 1>(0, 3).cast<float>());
    std::vector<bool> keep(obs.points.size());
    std::size_t begin = 0;
    for (const std::size_t end : clusterEnds(obs)) {
      const auto first = contact.begin() + static_cast<std::ptrdiff_t>(begin);
      const auto last = contact.begin() + static_cast<std::ptrdiff_t>(end);
      const auto on = (last - first) - std::count(first, last, WallMemory::Contact::kNone);
      const bool strip = static_cast<double>(on) >= kMinStripShare * static_cast<double>(end - begin);
      for (std::size_t i = begin; i < end; ++i) keep[i] = !strip && contact[i] != WallMemory::Contact::kInBand;
      begin = end;
    }
    return keep;
  }

  // Structure memory for support surfaces: the mapped, confirmed support
  // objects (tables) are the surfaces earlier frames found, so the band of
  // a table's top is removed from other observations inside its footprint
  // also in frames whose RANSAC missed the plane (table points leaked into
  // mugs and books there). It follows the map: a table that moves or goes
  // takes its band along. Clears `keep` for those points.
  void keepOffRememberedSupports(const Observation& obs, std::vector<bool>& keep) const {
    if (config_.labels.isSupportClass(obs.label) || obs.points.empty()) return;
    const std::vector<const MapObject*> supports = confirmedSupportsUnder(xyBox(obs.points));
    if (supports.empty()) return;
    const double band = config_.preprocess.planes.distance_threshold_m;
    auto onASupport = [&](const Eigen::Vector3f& p) {
      return std::any_of(supports.begin(), supports.end(), [&](const MapObject* o) {
        return std::abs(p.z() - o->shapes.centroid_3d.z()) <= band &&
               polygonContains(o->shapes.footprint, {p.x(), p.y()});
      });
    };
    for (std::size_t i = 0; i < obs.points.size(); ++i) {
      if (keep[i] && onASupport(obs.points[i])) keep[i] = false;
    }
  }

  std::vector<const MapObject*> confirmedSupportsUnder(const Box2& box) const {
    std::vector<const MapObject*> supports;
    for (ObjectId id : map_.envelopeIntersects(box)) {
      const MapObject& o = *map_.find(id);
      if (o.belief.confirmed() && config_.labels.isSupportClass(o.label)) supports.push_back(&o);
    }
    return supports;
  }

  // Every point of the observation lies on a mapped table's top, at most
  // flat_objects.max_height_m above it: what depth shows of a flat object
  // there is its thickest parts, and its box on the plane is its footprint.
  bool liesFlatOnASupport(const Observation& obs) const {
    if (!config_.flat_objects.enabled || obs.on_support_plane || obs.points.empty() ||
        config_.labels.isSupportClass(obs.label)) {
      return false;
    }
    const std::vector<const MapObject*> supports = confirmedSupportsUnder(xyBox(obs.points));
    const double band = config_.preprocess.planes.distance_threshold_m;
    return !supports.empty() && std::all_of(obs.points.begin(), obs.points.end(), [&](const Eigen::Vector3f& p) {
      return std::any_of(supports.begin(), supports.end(), [&](const MapObject* o) {
        const double above = p.z() - o->shapes.centroid_3d.z();
        return above >= -band && above <= config_.flat_objects.max_height_m &&
               polygonContains(o->shapes.footprint, {p.x(), p.y()});
      });
    });
  }

  bool tooLargeFor(const std::string& label, const ObjectShapes& shapes) const {
    const SizeLimit* limit = config_.labels.sizeLimit(label);
    if (!limit) return false;
    return std::max(shapes.obb.length_m, shapes.obb.width_m) > limit->max_extent_m ||
           shapes.z_max_m - shapes.z_min_m > limit->max_height_m;
  }

  // The objects an observation updates: first the same-class object not yet
  // updated in this frame that its footprint overlaps most (ties: the
  // oldest), then the others it covers at least min_merge_cover of. An
  // object that together with the observation would be larger than its
  // class can be is another (a box over a television and the cabinet below
  // it overlaps the screen's footprint, not its height).
  std::vector<ObjectId> matchesOf(const Observation& obs, const ObjectShapes& shapes) const {
    const Polygon2& footprint = shapes.footprint;
    struct Candidate {
      ObjectId id;
      double overlap_m2 = 0.0, cover = 0.0;
    };
    std::vector<Candidate> candidates;
    const geo::Box env = geo::envelope(footprint);
    for (ObjectId id : map_.envelopeIntersects({env.min_corner(), env.max_corner()})) {
      const MapObject& o = *map_.find(id);
      if (hit_.count(id) || !config_.labels.canAssociate(obs.label, o.label)) continue;
      if (!polygonsIntersect(footprint, o.shapes.footprint)) continue;
      const SizeLimit* limit = config_.labels.sizeLimit(o.label);
      if (limit && !fitsTogether(shapes, o.shapes, *limit)) continue;
      const double overlap = intersectionArea(footprint, o.shapes.footprint);
      const double area = polygonArea(o.shapes.footprint);
      candidates.push_back({id, overlap, area > 0.0 ? overlap / area : 1.0});
    }
    if (candidates.empty()) return {};
    const auto best = std::max_element(candidates.begin(), candidates.end(), [](const auto& a, const auto& b) {
      return a.overlap_m2 != b.overlap_m2 ? a.overlap_m2 < b.overlap_m2 : b.id < a.id;
    });
    std::vector<ObjectId> out = {best->id};
    for (const Candidate& c : candidates) {
      if (c.id != best->id && c.cover >= config_.association.min_merge_cover) out.push_back(c.id);
    }
    return out;
  }

  // Whether a detection that the object's class may take covers the
  // object's centre but yielded no points: the detector saw the object and
  // the depth did not (too close, too dark, too flat), which is no miss.
  bool coveredByPointlessDetection(const MapObject& o, const CameraProjection& camera) const {
    if (pointless_detections_.empty()) return false;
    const auto centre = camera.project(o.shapes.centroid_3d.cast<float>());
    if (!centre) return false;
    for (std::size_t i : pointless_detections_) {
      const Detection& d = frame_.detections[i];
      if (config_.labels.canAssociate(d.label, o.label) &&
          detectionCovers(d, centre->u, centre->v, camera.intrinsics())) {
        return true;
      }
    }
    return false;
  }

  static std::string bestLabel(const std::map<std::string, double>& scores) {
    // Highest accumulated score; std::map order breaks ties deterministically.
    auto best = scores.begin();
    for (auto it = scores.begin(); it != scores.end(); ++it) {
      if (it->second > best->second) best = it;
    }
    return best == scores.end() ? std::string() : best->first;
  }

  void replace(MapObject o) {
    const ObjectId id = o.id;
    o.last_changed_map_version = map_version_;
    if (!created_.count(id)) {
      o.version += 1;
      if (!updated_.count(id)) updated_.insert(id);
    }
    map_.replace(std::move(o));
  }

  void erase(ObjectId id) {
    const MapObject* o = map_.find(id);
    if (!o) return;
    if (!created_.erase(id)) {
      updated_.erase(id);
      removed_[id] = o->version;
    }
    hit_.erase(id);
    observed_by_.erase(id);
    map_.erase(id);
  }

  ObjectMap& map_;
  const MapperConfig& config_;
  const WallMemory& walls_;
  const Frame& frame_;
  const DepthView depth_;
  double time_s_;
  const std::uint64_t map_version_;  // after this frame, if it changes the map
  std::set<ObjectId> created_, updated_, hit_;
  std::map<ObjectId, std::uint64_t> removed_;
  std::vector<std::size_t> pointless_detections_;  // indices of detections without an observation
  std::set<std::size_t> stripped_detections_;      // of those, the ones whose points were remembered structure
  std::map<ObjectId, std::size_t> observed_by_;     // object -> the detection that observed it in this frame
  std::set<std::size_t> refused_detections_;        // their points were no object of their class
};

StatusOr<FrameResult> Mapper::apply(const Frame& frame) {
  SEMMAP_ASSIGN_OR_RETURN(PreparedFrame prepared, prepare(frame));
  return apply(frame, std::move(prepared));
}

StatusOr<PreparedFrame> Mapper::prepare(const Frame& frame) const {
  SEMMAP_RETURN_IF_ERROR(validateFrame(frame, config_.limits));
  Stopwatch total, watch;
  PreparedFrame out;
  StageTimings& t = out.timings;

  StatusOr<PreprocessedFrame> pre = preprocess(frame, config_.preprocess);
  if (!pre.ok()) return pre.status();
  t.transform_ms = pre->timings.transform_ms;
  t.voxel_ms = pre->timings.voxel_ms;
  t.planes_ms = pre->timings.planes_ms;
  t.outliers_ms = pre->timings.outliers_ms;
  t.preprocess_ms = pre->timings.voxel_ms + pre->timings.planes_ms + pre->timings.outliers_ms;
  watch.lapMs();

  const Clusters object_clusters = findClusters(pre->object_points, config_.clustering);
  const bool wants_supports = std::any_of(frame.detections.begin(), frame.detections.end(),
                                          [&](const Detection& d) { return config_.labels.isSupportClass(d.label); });
  const Clusters support_clusters = wants_supports ? findClusters(pre->support_points, config_.clustering) : Clusters{};
  t.segmentation_ms = watch.lapMs();

  out.observations =
      assignDetections(frame, {&pre->object_points, &object_clusters}, {&pre->support_points, &support_clusters},
                       config_.labels, config_.assignment);
  out.walls = std::move(pre->walls);
  out.points_box = pointsBox(*pre);
  t.assignment_ms = watch.lapMs();
  t.total_ms = total.lapMs();
  return out;
}

StatusOr<FrameResult> Mapper::apply(const Frame& frame, PreparedFrame prepared) {
  Stopwatch total, watch;
  FrameResult result;
  result.timings = prepared.timings;
  result.observations = prepared.observations.size();
  // Before anything changes, so that a failed read leaves the map as it was
  // (its time counts as association's).
  if (!awaiting_cloud_.empty()) {
    SEMMAP_RETURN_IF_ERROR(readAwaitedClouds(reachOf(frame, config_.preprocess.max_range_m, prepared.points_box)));
  }
  walls_.update(prepared.walls, frame, frames_applied_ + 1);
  FrameUpdate update(map_, config_, walls_, frame, prepared.observations, map_version_ + 1);
  for (const Observation& obs : prepared.observations) update.associate(obs);
  update.associateFlatObjects();
  update.joinPieces();
  result.timings.association_ms = watch.lapMs();
  update.updateLikelihoods();
  result.timings.likelihood_ms = watch.lapMs();
  update.refine();
  result.timings.association_ms += watch.lapMs();

  result.changes = update.changes();
  ++frames_applied_;
  if (!result.changes.empty()) ++map_version_;
  result.map_version = map_version_;
  result.timings.total_ms = prepared.timings.total_ms + total.lapMs();
  return result;
}

}  // namespace semmap
