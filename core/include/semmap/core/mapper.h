// The mapping engine: applies frames to one map and holds it.
//
//   frame -> validate -> preprocess -> segment -> assign boxes -> associate /
//   update -> likelihood -> refine -> change set
//
// Threading: a Mapper is not thread-safe, but for prepare(). It has exactly
// one writer; callers that query concurrently must serialize with apply()
// (the server copies snapshots). Ownership: the Mapper owns its ObjectMap;
// references returned by objects() are valid until the next apply().
#pragma once

#include <cstdint>
#include <functional>
#include <unordered_set>
#include <utility>
#include <vector>

#include "semmap/core/assignment.h"
#include "semmap/core/evidence.h"
#include "semmap/core/frame.h"
#include "semmap/core/label_policy.h"
#include "semmap/core/likelihood.h"
#include "semmap/core/object_map.h"
#include "semmap/core/preprocess.h"
#include "semmap/core/refinement.h"
#include "semmap/core/segmentation.h"
#include "semmap/core/status.h"
#include "semmap/core/visibility.h"
#include "semmap/core/wall_memory.h"

namespace semmap {

// An observation updates the same-class object its footprint overlaps most
// (one not yet updated in this frame: two boxes in one frame are two
// objects). Another overlapping object merges in only when the observation
// covers most of it, i.e. it is a piece of what the box sees: the paper
// merges every overlapping object, so two touching screens became one.
struct AssociationConfig {
  static constexpr double kDefaultMergeVoxelLeafM = 0.02;  // paper: merged clouds are voxel-filtered (as the input)
  static constexpr double kDefaultMinMergeCover = 0.5;     // "most of it": over half its footprint area
  double merge_voxel_leaf_m = kDefaultMergeVoxelLeafM;
  double min_merge_cover = kDefaultMinMergeCover;
  Status validate() const;
};

// Flat objects on a support (books, magazines): their depth lies inside the
// table's plane band, so they yield no points of their own, or only their
// thickest parts (a fan of leaflets) just above it. When a detection yields
// none, or only points that lie on a mapped table's top no higher than
// max_height_m, its box's corner rays are intersected with that table's
// top; where the box sees that plane almost everywhere (nothing stands in
// it), the plane inside the quadrilateral, clipped to the table, is the
// observation. Views vote: a voxel seen outside a later box of the object
// is contradicted (recordOutsideDetection).
struct FlatObjectConfig {
  // Share of the quadrilateral's samples whose depth agrees with the plane;
  // an upright object leaves holes (its own surface, or no depth at all).
  static constexpr double kDefaultMinPlaneFraction = 0.8;
  // Twice the support band (mapper.preprocess.planes.distance_threshold_m,
  // 0.02): what depth shows of a magazine above the band is within depth
  // noise of the plane, a cup's rim is not.
  static constexpr double kDefaultMaxHeightM = 0.04;
  bool enabled = true;
  double min_plane_fraction = kDefaultMinPlaneFraction;
  double max_height_m = kDefaultMaxHeightM;
  Status validate() const;
};

struct MapperConfig {
  FrameLimits limits;
  PreprocessConfig preprocess;
  ClusterConfig clustering;
  AssignmentConfig assignment;
  AssociationConfig association;
  FlatObjectConfig flat_objects;
  WallMemoryConfig walls;
  EvidenceConfig evidence;
  RefinementConfig refinement;
  ExistenceConfig existence;
  VisibilityConfig visibility;
  LabelPolicy labels = LabelPolicy::defaults();

  Status validate() const;
};

struct ObjectChange {
  ObjectId id;
  std::uint64_t version = 0;  // the object's version after this frame (last version for removals)
};

struct ChangeSet {
  std::vector<ObjectChange> created, updated, removed;  // each ascending by id
  bool empty() const { return created.empty() && updated.empty() && removed.empty(); }
};

// Wall-clock milliseconds per stage of one frame.
struct StageTimings {
  double transform_ms = 0.0;     // back-projection into the map frame
  double preprocess_ms = 0.0;    // voxel grid, planes, outliers: the sum of the three parts below
  double voxel_ms = 0.0;         //   part of preprocess_ms: voxel grid
  double planes_ms = 0.0;        //   part of preprocess_ms: floor, table and wall planes
  double outliers_ms = 0.0;      //   part of preprocess_ms: statistical outlier removal
  double segmentation_ms = 0.0;  // Euclidean clustering
  double assignment_ms = 0.0;    // box-cluster assignment and shapes
  double association_ms = 0.0;   // R-tree association, merges, refinement
  double likelihood_ms = 0.0;    // hits, misses, deletions
  double total_ms = 0.0;
};

// A frame's work that does not read the map (Mapper::prepare): what its
// detections observed, the xy box its points span, and the stage times so
// far (total_ms: of this part).
struct PreparedFrame {
  std::vector<Observation> observations;
  std::vector<WallPlane> walls;  // the walls its preprocessing removed
  Box2 points_box;
  StageTimings timings;
};

struct FrameResult {
  ChangeSet changes;
  StageTimings timings;
  std::size_t observations = 0;   // detections that produced an object cloud
  std::uint64_t map_version = 0;  // after this frame
};

class Mapper {
 public:
  // Fails with INVALID_ARGUMENT naming the bad field.
  static StatusOr<Mapper> create(MapperConfig config);
  // Continues a stored map: its objects (ids and next id included),
  // counters and remembered walls, as the last applied frame left them.
  static StatusOr<Mapper> restore(MapperConfig config, ObjectMap objects, std::uint64_t map_version,
                                  std::uint64_t frames_applied, std::vector<RememberedWall> walls = {});

  // The stored clouds of the objects asked for (any order; an object left
  // out has none stored), from the store a map was restored from.
  using StoredClouds = std::vector<std::pair<ObjectId, EvidenceCloud>>;
  using CloudSource = std::function<StatusOr<StoredClouds>(const std::vector<ObjectId>& ids)>;
  // For a map restored without its objects' clouds (a server answers
  // queries and takes frames before it has read them all): every object now
  // awaits its cloud. attachCloud gives one; a frame first takes from
  // `source` the clouds of the objects it can reach (those whose envelope
  // meets its camera's range or its points) and fails, changing nothing,
  // if that read fails or misses one.
  void deferClouds(CloudSource source);
  // Gives an object that awaits its cloud the stored one: neither the
  // object's version nor the map's changes. False if no object with that id
  // awaits one (none has it, or a frame has already read the object's cloud
  // and may have changed it since).
  bool attachCloud(ObjectId id, EvidenceCloud cloud);
  // Objects that still await their cloud.
  std::size_t cloudsAwaited() const { return awaiting_cloud_.size(); }

  // Validates the frame, then runs the whole pipeline. On error the map is
  // unchanged. The same as apply(frame, prepare(frame)).
  StatusOr<FrameResult> apply(const Frame& frame);
  // The part of the pipeline that does not read the map: validation,
  // preprocessing, segmentation and box assignment, most of a frame's time.
  // Reads only the configuration, so it is safe to call from several
  // threads at once, also while apply() runs: a server prepares the frames
  // waiting for a map in parallel, then applies them in order.
  StatusOr<PreparedFrame> prepare(const Frame& frame) const;
  // The rest, on the map: association, likelihood, refinement. `prepared`
  // is prepare(frame) of a mapper with this configuration.
  StatusOr<FrameResult> apply(const Frame& frame, PreparedFrame prepared);

  const ObjectMap& objects() const { return map_; }
  const MapperConfig& config() const { return config_; }
  const WallMemory& walls() const { return walls_; }
  // Increases by one with every frame that changed the map.
  std::uint64_t mapVersion() const { return map_version_; }
  std::uint64_t framesApplied() const { return frames_applied_; }

 private:
  explicit Mapper(MapperConfig config)
      : config_(std::move(config)),
        walls_(config_.walls, config_.preprocess.planes.distance_threshold_m,
               config_.preprocess.planes.axis_tolerance_deg) {}
  class FrameUpdate;
  // Reads the awaited clouds of the objects whose envelope meets `reach`.
  Status readAwaitedClouds(const Box2& reach);

  MapperConfig config_;
  WallMemory walls_;
  ObjectMap map_;
  std::unordered_set<std::uint64_t> awaiting_cloud_;  // ObjectId values
  CloudSource cloud_source_;
  std::uint64_t map_version_ = 0;
  std::uint64_t frames_applied_ = 0;
};

}  // namespace semmap
