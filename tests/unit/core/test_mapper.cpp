// The whole pipeline on rendered frames with known answers: association
// keeps one object per physical object, misses count only when the object
// should have been seen, objects that disappear are deleted by the paper's
// rule, refinement undoes wrong merges, and bad frames change nothing.
#include <gtest/gtest.h>

#include <algorithm>
#include <iterator>
#include <map>
#include <set>

#include "semmap/core/mapper.h"
#include "synthetic_scene.h"

namespace semmap {
namespace {

namespace ts = test_support;

constexpr double kNearM = 0.03;
constexpr double kWallX = 3.5;

const Eigen::Vector3d kChairSize(0.4, 0.4, 0.8);

// Floor and a wall behind the objects; objects are added per test.
ts::SyntheticScene room() {
  ts::SyntheticScene s;
  s.setFloor({-4, -4}, {6, 4}).addWall({{kWallX, -4}, {kWallX, 4}, 2.5});
  return s;
}

// Slightly different viewpoints, all looking at `target`.
Eigen::Matrix4d viewFrom(int i, const Eigen::Vector3d& target = {2.0, 0.0, 0.3}) {
  const double y = -0.3 + 0.1 * (i % 7);
  return ts::lookAt({0.0, y, 1.3}, target);
}

Mapper makeMapper(const MapperConfig& config) {
  StatusOr<Mapper> m = Mapper::create(config);
  EXPECT_TRUE(m.ok()) << m.status();
  return std::move(m).value();
}

Mapper makeMapper() {
  const MapperConfig defaults;
  return makeMapper(defaults);
}

FrameResult applyOk(Mapper& mapper, const Frame& frame) {
  StatusOr<FrameResult> r = mapper.apply(frame);
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? std::move(r).value() : FrameResult{};
}

std::vector<ObjectId> idsOf(const std::vector<ObjectChange>& changes) {
  std::vector<ObjectId> ids;
  for (const ObjectChange& c : changes) ids.push_back(c.id);
  return ids;
}

bool allPointsOn(const MapObject& o, const ts::SceneBox& box) {
  return !o.cloud.points.empty() &&
         std::all_of(o.cloud.points.begin(), o.cloud.points.end(),
                     [&](const Eigen::Vector3f& p) { return ts::distanceToBox(box, p) <= kNearM; });
}

// The only object of the map, or nullptr.
const MapObject* onlyObject(const Mapper& m) {
  return m.objects().size() == 1 ? &m.objects().objects().begin()->second : nullptr;
}

// Maps `box` as `label` over `frames` frames; returns its id.
ObjectId mapObject(Mapper& mapper, const ts::SyntheticScene& scene, const ts::SceneBox& box, const std::string& label,
                   int frames) {
  for (int i = 0; i < frames; ++i) {
    const Eigen::Matrix4d T = viewFrom(i);
    applyOk(mapper, ts::makeFrame(scene, T, {ts::detectionOf(label, ts::defaultIntrinsics(), T, box)},
                                  mapper.framesApplied() + 1));
  }
  const MapObject* o = onlyObject(mapper);
  EXPECT_NE(o, nullptr) << "expected exactly one object, have " << mapper.objects().size();
  return o ? o->id : ObjectId{};
}

TEST(Mapper, OneObjectSeenFromSeveralPosesStaysOneObject) {
  ts::SyntheticScene scene = room();
  const ts::SceneBox chair = ts::boxOnFloor(2.0, 0.0, kChairSize);
  scene.addBox(chair);
  Mapper mapper = makeMapper();

  ObjectId id;
  std::uint64_t last_version = 0;
  for (int i = 0; i < 5; ++i) {
    const Eigen::Matrix4d T = viewFrom(i);
    const FrameResult r =
        applyOk(mapper, ts::makeFrame(scene, T, {ts::detectionOf("Chair", ts::defaultIntrinsics(), T, chair)}, i + 1));
    ASSERT_EQ(mapper.objects().size(), 1u) << "frame " << i;
    const MapObject& o = *onlyObject(mapper);
    EXPECT_EQ(r.observations, 1u);
    if (i == 0) {
      id = o.id;
      ASSERT_EQ(r.changes.created.size(), 1u);
      EXPECT_EQ(r.changes.created[0].id, id);
      EXPECT_EQ(r.changes.created[0].version, o.version);
      EXPECT_TRUE(r.changes.updated.empty());
    } else {
      EXPECT_EQ(o.id, id) << "the id is stable";
      EXPECT_TRUE(r.changes.created.empty());
      ASSERT_EQ(r.changes.updated.size(), 1u);
      EXPECT_EQ(r.changes.updated[0].id, id);
      EXPECT_EQ(r.changes.updated[0].version, o.version);
      EXPECT_GT(o.version, last_version) << "frame " << i;
    }
    EXPECT_TRUE(r.changes.removed.empty());
    last_version = o.version;
    EXPECT_EQ(o.label, "Chair");
    EXPECT_EQ(o.existence.hits(), i + 1);
    EXPECT_EQ(o.existence.misses(), 0);
    EXPECT_DOUBLE_EQ(o.likelihood, existenceLikelihood(i + 1, 0)) << "0.5, 0.8, 0.9, ... with every hit";
    EXPECT_EQ(o.total_observations, static_cast<std::uint64_t>(i + 1));
    EXPECT_TRUE(allPointsOn(o, chair)) << "frame " << i;
    EXPECT_EQ(r.map_version, static_cast<std::uint64_t>(i + 1));
  }
  const MapObject& o = *onlyObject(mapper);
  EXPECT_TRUE(polygonContains(o.shapes.footprint, {chair.center.x(), chair.center.y()}));
  EXPECT_NEAR(o.shapes.z_max_m, chair.size.z(), 0.02);
  EXPECT_EQ(mapper.framesApplied(), 5u);
  EXPECT_EQ(mapper.mapVersion(), 5u);
}

TEST(Mapper, TwoSameClassObjectsFarApartAreTwoObjects) {
  ts::SyntheticScene scene = room();
  const ts::SceneBox left = ts::boxOnFloor(2.0, 0.7, kChairSize), right = ts::boxOnFloor(2.0, -0.7, kChairSize);
  scene.addBox(left).addBox(right);
  Mapper mapper = makeMapper();
  const PinholeIntrinsics k = ts::defaultIntrinsics();
  for (int i = 0; i < 3; ++i) {
    const Eigen::Matrix4d T = viewFrom(i);
    const FrameResult r = applyOk(
        mapper,
        ts::makeFrame(scene, T, {ts::detectionOf("Chair", k, T, left), ts::detectionOf("Chair", k, T, right)}, i + 1));
    EXPECT_EQ(r.observations, 2u);
    if (i == 0) {
      ASSERT_EQ(r.changes.created.size(), 2u);
      EXPECT_LT(r.changes.created[0].id, r.changes.created[1].id) << "ascending by id";
    } else {
      EXPECT_EQ(r.changes.updated.size(), 2u);
    }
  }
  ASSERT_EQ(mapper.objects().size(), 2u);
  int on_left = 0, on_right = 0;
  for (const auto& [id, o] : mapper.objects().objects()) {
    EXPECT_EQ(o.label, "Chair");
    EXPECT_DOUBLE_EQ(o.likelihood, existenceLikelihood(3, 0));
    on_left += allPointsOn(o, left) ? 1 : 0;
    on_right += allPointsOn(o, right) ? 1 : 0;
  }
  EXPECT_EQ(on_left, 1);
  EXPECT_EQ(on_right, 1);
}

TEST(Mapper, OverlappingDetectionsOfNonAssociatingClassesStaySeparate) {
  // A television standing on a cabinet: one connected cluster, overlapping
  // boxes and footprints, but the labels may not merge.
  ts::SyntheticScene scene = room();
  const ts::SceneBox cabinet = ts::boxOnFloor(2.0, 0.0, {0.4, 0.6, 0.4});
  const ts::SceneBox tv{{2.05, 0.0, 0.55}, {0.1, 0.5, 0.3}, 0.0};
  scene.addBox(cabinet).addBox(tv);
  ASSERT_FALSE(LabelPolicy::defaults().canAssociate("Cabinet", "Television"));
  Mapper mapper = makeMapper();
  const PinholeIntrinsics k = ts::defaultIntrinsics();
  for (int i = 0; i < 3; ++i) {
    const Eigen::Matrix4d T = viewFrom(i);
    applyOk(mapper,
            ts::makeFrame(scene, T,
                          {ts::detectionOf("Cabinet", k, T, cabinet), ts::detectionOf("Television", k, T, tv)}, i + 1));
  }
  ASSERT_EQ(mapper.objects().size(), 2u);
  std::multiset<std::string> labels;
  std::vector<Polygon2> footprints;
  for (const auto& [id, o] : mapper.objects().objects()) {
    labels.insert(o.label);
    footprints.push_back(o.shapes.footprint);
    EXPECT_DOUBLE_EQ(o.likelihood, existenceLikelihood(3, 0)) << o.label << " was hit in every frame";
  }
  EXPECT_EQ(labels, (std::multiset<std::string>{"Cabinet", "Television"}));
  EXPECT_TRUE(polygonsIntersect(footprints[0], footprints[1])) << "the scenario needs overlapping footprints";
}

TEST(Mapper, NoMissForAnObjectOutOfView) {
  ts::SyntheticScene scene = room();
  const ts::SceneBox chair = ts::boxOnFloor(2.0, 0.0, kChairSize);
  scene.addBox(chair);
  Mapper mapper = makeMapper();
  const ObjectId id = mapObject(mapper, scene, chair, "Chair", 3);
  const MapObject before = *mapper.objects().find(id);
  const std::uint64_t map_version = mapper.mapVersion();

  for (int i = 0; i < 12; ++i) {
    // Turned around: looking at the floor behind the start position.
    const Eigen::Matrix4d away = viewFrom(i, {-2.0, 0.0, 0.3});
    const FrameResult r = applyOk(mapper, ts::makeFrame(scene, away, {}, mapper.framesApplied() + 1));
    EXPECT_TRUE(r.changes.empty()) << "frame " << i;
  }
  const MapObject* after = mapper.objects().find(id);
  ASSERT_NE(after, nullptr);
  EXPECT_EQ(after->existence.window(), before.existence.window());
  EXPECT_EQ(after->likelihood, before.likelihood);
  EXPECT_EQ(after->version, before.version);
  EXPECT_EQ(mapper.mapVersion(), map_version);
}

TEST(Mapper, NoMissForAnOccludedObject) {
  ts::SyntheticScene scene = room();
  const ts::SceneBox chair = ts::boxOnFloor(2.0, 0.0, kChairSize);
  scene.addBox(chair);
  Mapper mapper = makeMapper();
  const ObjectId id = mapObject(mapper, scene, chair, "Chair", 3);
  const MapObject before = *mapper.objects().find(id);

  // A tall screen between the camera and the chair hides it completely.
  ts::SyntheticScene occluded = scene;
  occluded.addBox(ts::boxOnFloor(1.0, 0.0, {0.2, 1.6, 1.3}));
  for (int i = 0; i < 12; ++i) {
    const Eigen::Matrix4d T = viewFrom(i);
    applyOk(mapper, ts::makeFrame(occluded, T, {}, mapper.framesApplied() + 1));
  }
  const MapObject* after = mapper.objects().find(id);
  ASSERT_NE(after, nullptr) << "an occluded object must not be deleted";
  EXPECT_EQ(after->existence.window(), before.existence.window());
  EXPECT_EQ(after->existence.misses(), 0);
  EXPECT_EQ(after->likelihood, before.likelihood);
}

TEST(Mapper, NoMissForAnObjectBeyondTheConfiguredSensorRange) {
  // The visibility test uses the preprocessing range: an object farther away
  // than max_range_m cannot be observed, so not observing it is no miss.
  ts::SyntheticScene scene = room();
  const ts::SceneBox chair = ts::boxOnFloor(2.0, 0.0, kChairSize);
  scene.addBox(chair);
  MapperConfig config;
  config.preprocess.max_range_m = 2.8;
  Mapper mapper = makeMapper(config);
  const ObjectId id = mapObject(mapper, scene, chair, "Chair", 3);
  const MapObject before = *mapper.objects().find(id);

  for (int i = 0; i < 12; ++i) {
    // Stepped back: the chair is ~3.5 m away, its detection still arrives.
    const Eigen::Matrix4d T = ts::lookAt({-1.5, -0.3 + 0.05 * i, 1.3}, {2.0, 0.0, 0.3});
    applyOk(mapper, ts::makeFrame(scene, T, {ts::detectionOf("Chair", ts::defaultIntrinsics(), T, chair)},
                                  mapper.framesApplied() + 1));
  }
  const MapObject* after = mapper.objects().find(id);
  ASSERT_NE(after, nullptr) << "an object beyond the sensor range must not be deleted";
  EXPECT_EQ(after->existence.window(), before.existence.window());
}

TEST(Mapper, ObjectThatDisappearedIsDeletedAfterEnoughInViewMisses) {
  ts::SyntheticScene scene = room();
  const ts::SceneBox chair = ts::boxOnFloor(2.0, 0.0, kChairSize);
  scene.addBox(chair);
  Mapper mapper = makeMapper();
  constexpr int kHits = 3;
  const ObjectId id = mapObject(mapper, scene, chair, "Chair", kHits);

  // The chair is gone: the camera sees the floor and wall where it stood.
  // With 3 hits the existence log-odds are logit(0.2) + 3 log(0.5 / 0.1) =
  // 3.44; each miss adds log(0.5 / 0.9) = -0.588, so they fall below
  // logit(0.1) = -2.197 on the 10th miss (-2.44; the 9th leaves -1.85).
  const ts::SyntheticScene empty = room();
  constexpr int kMissesToDelete = 10;
  for (int miss = 1; miss <= kMissesToDelete; ++miss) {
    const MapObject* current = mapper.objects().find(id);
    ASSERT_NE(current, nullptr) << "deleted too early, before miss " << miss;
    const std::uint64_t version_before = current->version;
    const Eigen::Matrix4d T = viewFrom(miss);
    const FrameResult r = applyOk(mapper, ts::makeFrame(empty, T, {}, mapper.framesApplied() + 1));
    if (miss < kMissesToDelete) {
      const MapObject* o = mapper.objects().find(id);
      ASSERT_NE(o, nullptr) << "deleted after only " << miss << " misses";
      EXPECT_EQ(o->existence.hits(), kHits);
      EXPECT_EQ(o->existence.misses(), miss);
      EXPECT_DOUBLE_EQ(o->likelihood, existenceLikelihood(kHits, miss));
      EXPECT_EQ(idsOf(r.changes.updated), std::vector<ObjectId>{id});
      EXPECT_TRUE(r.changes.removed.empty());
      EXPECT_EQ(o->last_changed_map_version, r.map_version) << "the map version of its last change";
    } else {
      EXPECT_EQ(mapper.objects().find(id), nullptr) << "existence 0.08 < 0.1 after 10 misses";
      ASSERT_EQ(r.changes.removed.size(), 1u);
      EXPECT_EQ(r.changes.removed[0].id, id);
      EXPECT_EQ(r.changes.removed[0].version, version_before) << "the last version the object had";
      EXPECT_TRUE(r.changes.updated.empty());
      EXPECT_TRUE(r.changes.created.empty());
    }
  }
  EXPECT_TRUE(mapper.objects().empty());
}

// Two chairs 6 cm apart. The frame-level clustering is set loose (10 cm) so
// that every frame sees them as one cluster, and one wide "Chair" detection
// covers both: the map holds one merged object. Refinement re-clusters with
// the default 3 cm once the object has been merged more than K = 5 times
// (the default), i.e. in frame 7, and splits off the part that frame shows
// apart: seen outside the box that observed the object. `apart` false: the
// 7th frame's box still holds both, the detector sees one object, and
// refinement leaves it whole (a screen whose middle has no depth is one).
void refineAPairOfChairs(bool apart) {
  ts::SyntheticScene scene = room();
  const ts::SceneBox left = ts::boxOnFloor(2.0, 0.23, kChairSize), right = ts::boxOnFloor(2.0, -0.23, kChairSize);
  scene.addBox(left).addBox(right);
  MapperConfig config;
  config.clustering.tolerance_m = 0.10;
  ASSERT_EQ(config.refinement.max_merges, 5);
  ASSERT_DOUBLE_EQ(config.refinement.clustering.tolerance_m, ClusterConfig::kDefaultToleranceM);
  Mapper mapper = makeMapper(config);
  const PinholeIntrinsics k = ts::defaultIntrinsics();

  auto bothChairs = [&](const Eigen::Matrix4d& T) {
    const PixelBox a = ts::detectionOf("Chair", k, T, left).box, b = ts::detectionOf("Chair", k, T, right).box;
    Detection d;
    d.label = "Chair";
    d.score = 0.9f;
    d.box = {std::min(a.u_min, b.u_min), std::min(a.v_min, b.v_min), std::max(a.u_max, b.u_max),
             std::max(a.v_max, b.v_max)};
    return d;
  };

  // Every frame from another robot, and the left chair arrives in the last
  // two frames: its part is observed less often than the merged object has
  // robots, so it cannot give each of them an observation of their own.
  ts::SyntheticScene right_only = room();
  right_only.addBox(right);
  auto frameOf = [&](int i) {
    const Eigen::Matrix4d T = viewFrom(i);
    const Detection seen = i < 5 || (i == 6 && apart) ? ts::detectionOf("Chair", k, T, right) : bothChairs(T);
    Frame f = ts::makeFrame(i < 5 ? right_only : scene, T, {seen}, i + 1);
    f.robot_id = "robot-" + std::to_string(i);
    return f;
  };
  ObjectId merged_id;
  for (int i = 0; i < 6; ++i) {
    applyOk(mapper, frameOf(i));
    const MapObject* o = onlyObject(mapper);
    ASSERT_NE(o, nullptr) << "frame " << i << ": expected one merged object, have " << mapper.objects().size();
    EXPECT_EQ(o->merges_since_refinement, i);
    merged_id = o->id;
  }
  const MapObject& merged = *onlyObject(mapper);
  EXPECT_FALSE(allPointsOn(merged, left));
  EXPECT_FALSE(allPointsOn(merged, right));

  const FrameResult r = applyOk(mapper, frameOf(6));
  if (!apart) {
    ASSERT_EQ(mapper.objects().size(), 1u) << "the box holds both parts: one object to the detector";
    EXPECT_EQ(onlyObject(mapper)->merges_since_refinement, 0) << "refined, and left whole";
    return;
  }
  ASSERT_EQ(mapper.objects().size(), 2u) << "refinement after the 6th merge splits the object";
  ASSERT_EQ(r.changes.created.size(), 1u);
  EXPECT_EQ(idsOf(r.changes.updated), std::vector<ObjectId>{merged_id}) << "the biggest part keeps the id";
  int on_left = 0, on_right = 0;
  for (const auto& [id, o] : mapper.objects().objects()) {
    EXPECT_EQ(o.label, "Chair");
    EXPECT_EQ(o.merges_since_refinement, 0);
    std::uint64_t robots_sum = 0;
    for (const auto& [robot, sighting] : o.seen_by) robots_sum += sighting.observations;
    EXPECT_EQ(robots_sum, o.total_observations) << "the robots' observations add up to the object's";
    on_left += allPointsOn(o, left) ? 1 : 0;
    on_right += allPointsOn(o, right) ? 1 : 0;
  }
  EXPECT_EQ(on_left, 1);
  EXPECT_EQ(on_right, 1);
}

TEST(Mapper, RefinementSplitsAWronglyMergedPairOfChairsThatAFrameShowsApart) { refineAPairOfChairs(true); }

TEST(Mapper, RefinementLeavesWholeTheChairsThatTheFramesBoxHoldsTogether) { refineAPairOfChairs(false); }

TEST(Mapper, BadFrameIsRejectedAndLeavesTheMapUnchanged) {
  ts::SyntheticScene scene = room();
  const ts::SceneBox chair = ts::boxOnFloor(2.0, 0.0, kChairSize);
  scene.addBox(chair);
  Mapper mapper = makeMapper();
  const ObjectId id = mapObject(mapper, scene, chair, "Chair", 2);
  const MapObject before = *mapper.objects().find(id);
  const std::uint64_t map_version = mapper.mapVersion(), frames = mapper.framesApplied();

  const Eigen::Matrix4d T = viewFrom(2);
  Frame nan_pose = ts::makeFrame(scene, T, {ts::detectionOf("Chair", ts::defaultIntrinsics(), T, chair)}, 42);
  nan_pose.T_map_camera(1, 3) = std::numeric_limits<double>::quiet_NaN();
  Frame box_outside = ts::makeFrame(scene, T, {ts::detectionOf("Chair", ts::defaultIntrinsics(), T, chair)}, 43);
  box_outside.detections[0].box.u_max = 1000.0;

  for (const Frame* bad : {&nan_pose, &box_outside}) {
    const StatusOr<FrameResult> r = mapper.apply(*bad);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find("frame " + std::to_string(bad->sequence)), std::string::npos) << r.status();
  }
  ASSERT_EQ(mapper.objects().size(), 1u);
  const MapObject* after = mapper.objects().find(id);
  ASSERT_NE(after, nullptr);
  EXPECT_EQ(after->version, before.version);
  EXPECT_EQ(after->existence.window(), before.existence.window());
  EXPECT_EQ(after->cloud.points.size(), before.cloud.points.size());
  EXPECT_EQ(mapper.mapVersion(), map_version);
  EXPECT_EQ(mapper.framesApplied(), frames);
}

TEST(Mapper, CreateRejectsAnInvalidConfig) {
  MapperConfig config;
  config.existence.defaults.window_size = 0;
  const StatusOr<Mapper> m = Mapper::create(config);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(m.status().message().find("window_size"), std::string::npos) << m.status();
}


TEST(Mapper, RecordsWhichRobotsSawAnObjectAndWhen) {
  Mapper mapper = makeMapper();
  const ts::SyntheticScene scene = room().addBox(ts::boxOnFloor(2.0, 0.0, kChairSize));
  const ts::SceneBox chair = ts::boxOnFloor(2.0, 0.0, kChairSize);
  for (int i = 0; i < 5; ++i) {
    const Eigen::Matrix4d T = viewFrom(i);
    Frame f = ts::makeFrame(scene, T, {ts::detectionOf("Chair", ts::defaultIntrinsics(), T, chair)}, i + 1);
    f.robot_id = i < 3 ? "robot-a" : "robot-b";
    f.timestamp_s = 10.0 + i;
    applyOk(mapper, f);
  }
  const MapObject* o = onlyObject(mapper);
  ASSERT_NE(o, nullptr);
  ASSERT_EQ(o->seen_by.size(), 2u);
  EXPECT_EQ(o->seen_by.at("robot-a"), (Sighting{10.0, 12.0, 3}));
  EXPECT_EQ(o->seen_by.at("robot-b"), (Sighting{13.0, 14.0, 2}));
}

// Frame i of a chair in the room, seen from pose i.
Frame chairFrameFrom(int i) {
  const ts::SceneBox chair = ts::boxOnFloor(2.0, 0.0, kChairSize);
  const Eigen::Matrix4d T = viewFrom(i);
  return ts::makeFrame(room().addBox(chair), T, {ts::detectionOf("Chair", ts::defaultIntrinsics(), T, chair)}, i + 1);
}

TEST(Mapper, ARestoredMapContinuesExactlyAsTheOriginal) {
  Mapper original = makeMapper();
  const auto frame = chairFrameFrom;
  for (int i = 0; i < 4; ++i) applyOk(original, frame(i));

  // What storage does: copy every object (ids included) and the next id.
  ObjectMap copy;
  ASSERT_TRUE(copy.setNextId(original.objects().nextId()));
  for (const auto& [id, o] : original.objects().objects()) ASSERT_TRUE(copy.restore(o));
  EXPECT_FALSE(copy.restore(original.objects().objects().begin()->second)) << "ids are unique";
  StatusOr<Mapper> restored = Mapper::restore(MapperConfig{}, std::move(copy), original.mapVersion(),
                                              original.framesApplied(), original.walls().remembered());
  ASSERT_TRUE(restored.ok());

  const FrameResult a = applyOk(original, frame(4)), b = applyOk(*restored, frame(4));
  EXPECT_EQ(a.map_version, b.map_version);
  EXPECT_EQ(idsOf(a.changes.updated), idsOf(b.changes.updated));
  ASSERT_EQ(original.objects().size(), restored->objects().size());
  const MapObject& x = original.objects().objects().begin()->second;
  const MapObject& y = restored->objects().objects().begin()->second;
  EXPECT_EQ(x.id, y.id);
  EXPECT_EQ(x.version, y.version);
  EXPECT_EQ(x.existence.window(), y.existence.window());
  EXPECT_EQ(x.shapes.footprint.size(), y.shapes.footprint.size());
  EXPECT_EQ(x.cloud.points, y.cloud.points);
  EXPECT_EQ(original.objects().nextId(), restored->objects().nextId());
}

// `mapper`'s objects without their clouds, as storage reads them first.
ObjectMap withoutClouds(const Mapper& mapper) {
  ObjectMap cloudless;
  EXPECT_TRUE(cloudless.setNextId(mapper.objects().nextId()));
  for (const auto& [id, o] : mapper.objects().objects()) {
    MapObject copy = o;
    copy.cloud = EvidenceCloud{};
    EXPECT_TRUE(cloudless.restore(std::move(copy)));
  }
  return cloudless;
}

TEST(Mapper, CloudsAttachedAfterARestoreWithoutThemContinueAsTheOriginal) {
  Mapper original = makeMapper();
  const auto frame = chairFrameFrom;
  for (int i = 0; i < 4; ++i) applyOk(original, frame(i));

  // What a server that reads clouds after it starts serving does.
  StatusOr<Mapper> restored = Mapper::restore(MapperConfig{}, withoutClouds(original), original.mapVersion(),
                                              original.framesApplied(), original.walls().remembered());
  ASSERT_TRUE(restored.ok());
  restored->deferClouds({});
  EXPECT_EQ(restored->cloudsAwaited(), original.objects().size());
  for (const auto& [id, o] : original.objects().objects()) {
    const MapObject before = *restored->objects().find(id);
    ASSERT_TRUE(restored->attachCloud(id, o.cloud));
    EXPECT_FALSE(restored->attachCloud(id, o.cloud)) << "it has its cloud already";
    const MapObject& after = *restored->objects().find(id);
    EXPECT_EQ(after.cloud.points, o.cloud.points);
    EXPECT_EQ(after.cloud.observations, o.cloud.observations);
    EXPECT_EQ(after.version, before.version) << "attaching a cloud is no change to the object";
  }
  EXPECT_EQ(restored->mapVersion(), original.mapVersion());
  EXPECT_EQ(restored->cloudsAwaited(), 0u);
  EXPECT_FALSE(restored->attachCloud(ObjectId{original.objects().nextId()}, {})) << "no such object";

  const FrameResult a = applyOk(original, frame(4)), b = applyOk(*restored, frame(4));
  EXPECT_EQ(a.map_version, b.map_version);
  EXPECT_EQ(idsOf(a.changes.updated), idsOf(b.changes.updated));
  for (const auto& [id, o] : original.objects().objects()) {
    const MapObject* r = restored->objects().find(id);
    ASSERT_NE(r, nullptr);
    EXPECT_EQ(r->cloud.points, o.cloud.points);
    EXPECT_EQ(r->version, o.version);
  }
}

// A chair in the room seen from pose i, and a second one 28 m away, seen
// from its own camera: a frame of one cannot reach the other.
const ts::SceneBox kFarChair = ts::boxOnFloor(30.0, 0.0, kChairSize);
Frame farChairFrame(int i) {
  ts::SyntheticScene scene;
  scene.setFloor({26, -4}, {34, 4}).addBox(kFarChair);
  const Eigen::Matrix4d T = ts::lookAt({28.0, -0.3 + 0.1 * i, 1.3}, {30.0, 0.0, 0.3});
  return ts::makeFrame(scene, T, {ts::detectionOf("Chair", ts::defaultIntrinsics(), T, kFarChair)}, 100 + i);
}

TEST(Mapper, AFrameOnAMapRestoredWithoutCloudsFirstReadsTheCloudsItReachesAndContinuesAsTheOriginal) {
  Mapper original = makeMapper();
  for (int i = 0; i < 4; ++i) applyOk(original, chairFrameFrom(i));
  for (int i = 0; i < 3; ++i) applyOk(original, farChairFrame(i));
  ASSERT_EQ(original.objects().size(), 2u);
  const ObjectId near_chair = original.objects().objects().begin()->first;
  const ObjectId far_chair = std::next(original.objects().objects().begin())->first;
  ASSERT_TRUE(allPointsOn(*original.objects().find(far_chair), kFarChair));
  std::map<ObjectId, EvidenceCloud> stored;
  for (const auto& [id, o] : original.objects().objects()) stored[id] = o.cloud;

  StatusOr<Mapper> deferred = Mapper::restore(MapperConfig{}, withoutClouds(original), original.mapVersion(),
                                              original.framesApplied(), original.walls().remembered());
  ASSERT_TRUE(deferred.ok());
  std::vector<std::vector<ObjectId>> asked;
  deferred->deferClouds([&](const std::vector<ObjectId>& ids) -> StatusOr<Mapper::StoredClouds> {
    asked.push_back(ids);
    Mapper::StoredClouds out;
    for (ObjectId id : ids) out.emplace_back(id, stored.at(id));
    return out;
  });
  EXPECT_EQ(deferred->cloudsAwaited(), 2u);

  const FrameResult a = applyOk(original, chairFrameFrom(4)), b = applyOk(*deferred, chairFrameFrom(4));
  EXPECT_EQ(asked, (std::vector<std::vector<ObjectId>>{{near_chair}})) << "only what the frame reaches, once";
  EXPECT_EQ(deferred->cloudsAwaited(), 1u);
  EXPECT_EQ(a.map_version, b.map_version);
  EXPECT_EQ(idsOf(a.changes.updated), idsOf(b.changes.updated));
  ASSERT_EQ(idsOf(b.changes.updated), std::vector<ObjectId>{near_chair});
  const MapObject& x = *original.objects().find(near_chair);
  const MapObject& y = *deferred->objects().find(near_chair);
  EXPECT_EQ(x.version, y.version);
  EXPECT_EQ(x.existence.window(), y.existence.window());
  EXPECT_EQ(x.cloud.points, y.cloud.points);
  EXPECT_EQ(x.cloud.observations, y.cloud.observations);
  EXPECT_EQ(x.cloud.contradictions, y.cloud.contradictions);
  EXPECT_EQ(deferred->objects().find(far_chair)->cloud.size(), 0u) << "not read: out of the frame's reach";

  // The background read catches up: what a frame read (and changed) stays.
  EXPECT_FALSE(deferred->attachCloud(near_chair, stored.at(near_chair)));
  EXPECT_EQ(deferred->objects().find(near_chair)->cloud.points, x.cloud.points);
  EXPECT_TRUE(deferred->attachCloud(far_chair, stored.at(far_chair)));
  EXPECT_EQ(deferred->cloudsAwaited(), 0u);
  const FrameResult c = applyOk(original, farChairFrame(3)), d = applyOk(*deferred, farChairFrame(3));
  EXPECT_EQ(asked.size(), 1u) << "nothing left to read";
  EXPECT_EQ(idsOf(c.changes.updated), idsOf(d.changes.updated));
  EXPECT_EQ(original.objects().find(far_chair)->cloud.points, deferred->objects().find(far_chair)->cloud.points);
}

TEST(Mapper, AFrameWhoseCloudsCannotBeReadIsRefusedAndChangesNothing) {
  Mapper original = makeMapper();
  for (int i = 0; i < 4; ++i) applyOk(original, chairFrameFrom(i));
  const ObjectId chair = original.objects().objects().begin()->first;
  struct Case {
    const char* what;
    Mapper::CloudSource source;
    const char* message;
  };
  const std::vector<Case> cases = {
      {"the store fails", [](const std::vector<ObjectId>&) -> StatusOr<Mapper::StoredClouds> {
         return Status::DataLoss("damaged point cloud blob");
       }, "damaged point cloud blob"},
      {"the store has no cloud for it", [](const std::vector<ObjectId>&) -> StatusOr<Mapper::StoredClouds> {
         return Mapper::StoredClouds{};
       }, "has no stored point cloud"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    StatusOr<Mapper> deferred = Mapper::restore(MapperConfig{}, withoutClouds(original), original.mapVersion(),
                                                original.framesApplied(), original.walls().remembered());
    ASSERT_TRUE(deferred.ok());
    deferred->deferClouds(c.source);
    const StatusOr<FrameResult> r = deferred->apply(chairFrameFrom(4));
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kDataLoss);
    EXPECT_NE(r.status().message().find(c.message), std::string::npos) << r.status().message();
    EXPECT_EQ(deferred->mapVersion(), original.mapVersion());
    EXPECT_EQ(deferred->framesApplied(), original.framesApplied());
    EXPECT_EQ(deferred->objects().find(chair)->version, original.objects().find(chair)->version);
    EXPECT_EQ(deferred->cloudsAwaited(), 1u);
  }
}

}  // namespace
}  // namespace semmap

namespace semmap {
namespace {

// A table with a magazine lying on it (1 cm thick: inside the table plane's
// band, so its points go with the plane) and a box standing on it.
struct TableScene {
  static constexpr double kTopZ = 0.75;
  ts::SceneTable table = ts::tableAt(1.9, 0.0, 1.2, 0.8, kTopZ);
  ts::SceneBox table_bounds{{1.9, 0.0, 0.5 * kTopZ}, {1.2, 0.8, kTopZ}, 0.0};
  ts::SceneBox magazine{{1.8, -0.1, kTopZ + 0.005}, {0.3, 0.22, 0.01}, 0.0};
  PinholeIntrinsics k = ts::defaultIntrinsics();

  ts::SyntheticScene scene(bool with_table) const {
    ts::SyntheticScene s;
    s.setFloor({-4, -4}, {6, 4});
    if (with_table) s.addTable(table).addBox(magazine);
    return s;
  }
  Eigen::Matrix4d view(int i) const { return ts::lookAt({0.2, -0.4 + 0.1 * (i % 9), 1.6}, {1.9, 0.0, kTopZ}); }
  Frame frame(int i, bool with_table, std::uint64_t sequence) const {
    const Eigen::Matrix4d T = view(i);
    std::vector<Detection> d;
    if (with_table) d = {ts::detectionOf("Table", k, T, table_bounds), ts::detectionOf("Book", k, T, magazine)};
    return ts::makeFrame(scene(with_table), T, std::move(d), sequence);
  }
};

const MapObject* onlyObjectLabelled(const Mapper& mapper, const std::string& label) {
  const MapObject* found = nullptr;
  for (const auto& [id, o] : mapper.objects().objects()) {
    if (o.label != label) continue;
    EXPECT_EQ(found, nullptr) << "two objects labelled " << label;
    found = &o;
  }
  return found;
}

Polygon2 footprintOf(const ts::SceneBox& b) {
  const Eigen::Vector3d c = b.center, h = b.size / 2;
  return {{c.x() - h.x(), c.y() - h.y()}, {c.x() + h.x(), c.y() - h.y()}, {c.x() + h.x(), c.y() + h.y()},
          {c.x() - h.x(), c.y() + h.y()}};
}

TEST(Mapper, AFlatObjectOnAMappedTableTakesItsFootprintFromItsBoxOnThePlane) {
  const TableScene s;
  Mapper mapper = makeMapper();
  for (int i = 0; i < 10; ++i) applyOk(mapper, s.frame(i, true, mapper.framesApplied() + 1));
  const MapObject* table = onlyObjectLabelled(mapper, "Table");
  ASSERT_NE(table, nullptr);
  EXPECT_TRUE(table->belief.confirmed());
  const MapObject* magazine = onlyObjectLabelled(mapper, "Book");
  ASSERT_NE(magazine, nullptr) << "its points are the table's: only its box on the plane shows it";
  EXPECT_TRUE(magazine->belief.confirmed());
  EXPECT_NEAR(magazine->shapes.centroid_3d.z(), TableScene::kTopZ, 0.03);
  // The box on the plane circumscribes the magazine, and views from one side
  // of the table vote away little of the excess: about twice its area (0.51
  // IoU when this was written), but where it lies, not a table patch.
  const double area = polygonArea(magazine->shapes.footprint);
  EXPECT_GE(intersectionOverUnion(magazine->shapes.footprint, footprintOf(s.magazine)), 0.45) << "area " << area;
  EXPECT_LT(area, 2.5 * polygonArea(footprintOf(s.magazine)));
  EXPECT_TRUE(polygonContains(magazine->shapes.footprint, {s.magazine.center.x(), s.magazine.center.y()}));
}

TEST(Mapper, AMagazineWhoseLeafletsShowAboveTheTableTakesItsFootprintFromItsBoxOnThePlane) {
  // The 1 cm magazine with a fan of leaflets along one edge, 3 cm high: the
  // leaflets' top lies above the plane's band, so depth shows a strip of the
  // magazine and nothing else (redkitchen's book_1). The strip is no
  // footprint; the box on the plane is.
  const TableScene s;
  const ts::SceneBox leaflets{
      {s.magazine.center.x(), s.magazine.center.y() - 0.085, TableScene::kTopZ + 0.015}, {0.3, 0.05, 0.03}, 0.0};
  ts::SyntheticScene scene = s.scene(true);
  scene.addBox(leaflets);
  Mapper mapper = makeMapper();
  for (int i = 0; i < 10; ++i) {
    const Eigen::Matrix4d T = s.view(i);
    applyOk(mapper, ts::makeFrame(
                        scene, T,
                        {ts::detectionOf("Table", s.k, T, s.table_bounds), ts::detectionOf("Book", s.k, T, s.magazine)},
                        mapper.framesApplied() + 1));
  }
  const MapObject* magazine = onlyObjectLabelled(mapper, "Book");
  ASSERT_NE(magazine, nullptr);
  EXPECT_NEAR(magazine->shapes.centroid_3d.z(), TableScene::kTopZ, 0.01) << "its points are the plane's samples";
  EXPECT_GE(intersectionOverUnion(magazine->shapes.footprint, footprintOf(s.magazine)), 0.45);
}

TEST(Mapper, AStackTallerThanFlatKeepsItsOwnPoints) {
  TableScene s;
  s.magazine.size.z() = 0.10;
  s.magazine.center.z() = TableScene::kTopZ + 0.05;
  Mapper mapper = makeMapper();
  for (int i = 0; i < 10; ++i) applyOk(mapper, s.frame(i, true, mapper.framesApplied() + 1));
  const MapObject* stack = onlyObjectLabelled(mapper, "Book");
  ASSERT_NE(stack, nullptr);
  EXPECT_GT(stack->shapes.z_max_m, TableScene::kTopZ + 0.07) << "its measured top, not the plane";
}

TEST(Mapper, ATableThatGoesTakesItsRememberedPlaneAlong) {
  const TableScene s;
  Mapper mapper = makeMapper();
  for (int i = 0; i < 10; ++i) applyOk(mapper, s.frame(i, true, mapper.framesApplied() + 1));
  ASSERT_NE(onlyObjectLabelled(mapper, "Table"), nullptr);
  // The table is carried away: the camera sees the floor where it stood.
  for (int i = 0; i < 40 && onlyObjectLabelled(mapper, "Table"); ++i) {
    applyOk(mapper, s.frame(i, false, mapper.framesApplied() + 1));
  }
  EXPECT_EQ(onlyObjectLabelled(mapper, "Table"), nullptr) << "in view and missed for 40 frames";
  // A box whose top is at the old table's height, where the table stood:
  // no remembered plane cuts its top off.
  const ts::SceneBox box = ts::boxOnFloor(1.9, 0.0, {0.3, 0.3, TableScene::kTopZ});
  ts::SyntheticScene scene = s.scene(false);
  scene.addBox(box);
  for (int i = 0; i < 3; ++i) {
    const Eigen::Matrix4d T = s.view(i);
    applyOk(mapper, ts::makeFrame(scene, T, {ts::detectionOf("Box", s.k, T, box)}, mapper.framesApplied() + 1));
  }
  const MapObject* found = onlyObjectLabelled(mapper, "Box");
  ASSERT_NE(found, nullptr);
  EXPECT_GT(found->shapes.z_max_m, TableScene::kTopZ - 0.02);
}

}  // namespace
}  // namespace semmap

namespace semmap {
namespace {

TEST(Mapper, AnObservationLargerThanItsClassCanBeMakesNoObject) {
  // A 1 m cabinet under a "Mug" box (a hallucination, or a wrong label) is
  // not a mug; the same box labelled Box makes an object (Box has no limit).
  const ts::SceneBox cabinet = ts::boxOnFloor(2.0, 0.0, {1.0, 0.6, 0.5});
  ts::SyntheticScene scene = room();
  scene.addBox(cabinet);
  const PinholeIntrinsics k = ts::defaultIntrinsics();
  for (const char* label : {"Mug", "Box"}) {
    Mapper mapper = makeMapper();
    for (int i = 0; i < 3; ++i) {
      const Eigen::Matrix4d T = viewFrom(i);
      applyOk(mapper, ts::makeFrame(scene, T, {ts::detectionOf(label, k, T, cabinet)}, mapper.framesApplied() + 1));
    }
    EXPECT_EQ(mapper.objects().size(), std::string(label) == "Mug" ? 0u : 1u) << label;
  }
}

TEST(Mapper, AnObservationThatWouldMakeAnObjectLargerThanItsClassIsAnotherObject) {
  // A wall-mounted screen above a cabinet: a "Television" box over the
  // cabinet overlaps the screen's footprint, but screen and cabinet together
  // are taller than a screen can be, so the screen keeps its shape.
  const ts::SceneBox screen{{2.9, 0.0, 1.55}, {0.08, 1.0, 0.5}, 0.0};
  const ts::SceneBox cabinet = ts::boxOnFloor(2.8, 0.0, {0.3, 0.5, 0.8});  // too small to be a wall or a table
  ts::SyntheticScene scene = room();
  scene.addBox(screen).addBox(cabinet);
  const PinholeIntrinsics k = ts::defaultIntrinsics();
  Mapper mapper = makeMapper();
  for (int i = 0; i < 6; ++i) {
    const Eigen::Matrix4d T = viewFrom(i, {2.8, 0.0, 1.0});
    const ts::SceneBox& boxed = i < 3 ? screen : cabinet;
    applyOk(mapper, ts::makeFrame(scene, T, {ts::detectionOf("Television", k, T, boxed)}, mapper.framesApplied() + 1));
  }
  ASSERT_EQ(mapper.objects().size(), 2u);
  const MapObject& first = mapper.objects().objects().begin()->second;
  EXPECT_GT(first.shapes.z_min_m, 1.2) << "the screen took none of the cabinet";
  EXPECT_LT(first.shapes.z_max_m - first.shapes.z_min_m, 0.6);
}

}  // namespace
}  // namespace semmap

namespace semmap {
namespace {

// Two chairs 10 cm apart in the room.
struct TwoChairs {
  ts::SceneBox left = ts::boxOnFloor(2.0, -0.25, kChairSize), right = ts::boxOnFloor(2.0, 0.25, kChairSize);
  ts::SyntheticScene scene = room();
  TwoChairs() { scene.addBox(left).addBox(right); }
};

// A frame from viewFrom(i) with a "Chair" box over each of `boxes`.
Frame chairFrame(const Mapper& mapper, const ts::SyntheticScene& scene, int i,
                 const std::vector<const ts::SceneBox*>& boxes) {
  const Eigen::Matrix4d T = viewFrom(i);
  std::vector<Detection> detections;
  for (const ts::SceneBox* b : boxes) detections.push_back(ts::detectionOf("Chair", ts::defaultIntrinsics(), T, *b));
  return ts::makeFrame(scene, T, std::move(detections), mapper.framesApplied() + 1);
}

// The map holds two objects, and each remembers the other as seen apart.
void expectTwoSeenApart(const Mapper& mapper) {
  ASSERT_EQ(mapper.objects().size(), 2u);
  const ObjectId a = mapper.objects().objects().begin()->first;
  const ObjectId b = std::next(mapper.objects().objects().begin())->first;
  EXPECT_EQ(mapper.objects().find(a)->seen_apart, std::vector<ObjectId>{b});
  EXPECT_EQ(mapper.objects().find(b)->seen_apart, std::vector<ObjectId>{a});
}

TEST(Mapper, ObjectsSeenInTwoBoxesOfOneFrameRememberThatTheyAreTwo) {
  // Each chair in its own box: never to be joined as pieces of one chair
  // later (joinPieces), though together they would still fit a chair's
  // size limit.
  const TwoChairs chairs;
  Mapper mapper = makeMapper();
  for (int i = 0; i < 4; ++i) applyOk(mapper, chairFrame(mapper, chairs.scene, i, {&chairs.left, &chairs.right}));
  expectTwoSeenApart(mapper);
}

// A box whose points were a strip of a remembered wall (what one of the two
// televisions' boxes yielded in some frames) still says that there is an
// object of its own: two objects that two boxes of a frame stand for are
// two, also when one box's observation went with the wall.
TEST(Mapper, ABoxWhosePointsWereAWallStripStillShowsItsObjectApartFromTheOtherBoxes) {
  const TwoChairs chairs;
  Mapper mapper = makeMapper();
  for (int i = 0; i < 8; ++i) applyOk(mapper, chairFrame(mapper, chairs.scene, i, {&chairs.left}));
  for (int i = 0; i < 4; ++i) applyOk(mapper, chairFrame(mapper, chairs.scene, i, {&chairs.right}));
  ASSERT_EQ(mapper.objects().size(), 2u);
  ASSERT_TRUE(mapper.objects().objects().begin()->second.seen_apart.empty()) << "never in two boxes of one frame yet";

  // The right box's points are a strip of the wall behind, which this
  // frame's RANSAC missed.
  const Frame last = chairFrame(mapper, chairs.scene, 0, {&chairs.left, &chairs.right});
  StatusOr<PreparedFrame> prepared = mapper.prepare(last);
  ASSERT_TRUE(prepared.ok()) << prepared.status();
  std::erase_if(prepared->observations, [](const Observation& o) { return o.detection_index == 1; });
  Observation strip;
  strip.detection_index = 1;
  strip.label = "Chair";
  strip.score = 0.9f;
  for (double y = 0.2; y <= 0.4; y += 0.02) {
    for (double z = 0.85; z <= 1.0; z += 0.02) strip.points.emplace_back(kWallX + 0.005f, y, z);
  }
  prepared->observations.push_back(strip);
  prepared->walls.clear();
  ASSERT_TRUE(mapper.apply(last, std::move(*prepared)).ok());
  expectTwoSeenApart(mapper);
}

// A frame whose RANSAC misses a remembered wall leaves strips of it in the
// observations, some of their points a little behind the wall (depth
// noise): a cluster that is mostly such a strip goes whole, while the
// observation's other cluster stays as it is.
TEST(Mapper, AClusterThatIsAStripOfARememberedWallGoesWhole) {
  const ts::SceneBox cabinet = ts::boxOnFloor(2.0, 0.0, {0.4, 0.4, 0.6});
  ts::SyntheticScene scene = room();
  scene.addBox(cabinet);
  const Eigen::Matrix4d T = viewFrom(0);
  Cloud face, strip;  // the cabinet's front and top; a strip of the wall at x = kWallX
  for (double y = -0.15; y <= 0.15; y += 0.02) {
    for (double z = 0.1; z <= 0.6; z += 0.02) face.emplace_back(1.8f, static_cast<float>(y), static_cast<float>(z));
    for (double x = 1.82; x <= 2.2; x += 0.02) face.emplace_back(static_cast<float>(x), static_cast<float>(y), 0.6f);
  }
  for (double y = 0.3; y <= 0.5; y += 0.02) {
    for (double z = 0.9; z <= 1.1; z += 0.02) {
      for (const double behind : {0.005, 0.03}) {  // in the band; 1.5 bands behind the wall
        strip.emplace_back(static_cast<float>(kWallX + behind), static_cast<float>(y), static_cast<float>(z));
      }
    }
  }
  auto mapWithClusters = [&](bool say_clusters) {
    Mapper mapper = makeMapper();
    applyOk(mapper, ts::makeFrame(scene, T, {}, 1));  // the wall is found and remembered
    EXPECT_GE(mapper.walls().size(), 1u);
    const Frame frame = ts::makeFrame(scene, T, {ts::detectionOf("Cabinet", ts::defaultIntrinsics(), T, cabinet)}, 2);
    StatusOr<PreparedFrame> prepared = mapper.prepare(frame);
    EXPECT_TRUE(prepared.ok()) << prepared.status();
    Observation obs;
    obs.label = "Cabinet";
    obs.score = 0.9f;
    obs.points = face;
    obs.points.insert(obs.points.end(), strip.begin(), strip.end());
    if (say_clusters) obs.cluster_ends = {face.size(), face.size() + strip.size()};
    prepared->observations = {obs};
    prepared->walls.clear();  // this frame's RANSAC missed the wall
    EXPECT_TRUE(mapper.apply(frame, std::move(*prepared)).ok());
    const MapObject* o = onlyObject(mapper);
    EXPECT_NE(o, nullptr) << mapper.objects().size() << " objects";
    return o ? o->shapes.z_max_m : 0.0;
  };
  EXPECT_LT(mapWithClusters(true), 0.65) << "the strip went whole";
  EXPECT_GT(mapWithClusters(false), 1.0) << "as one cluster with the face, the strip's points behind the band stay";
}

}  // namespace
}  // namespace semmap
