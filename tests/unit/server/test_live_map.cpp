// One served map: frames are applied in order by one writer, a full queue
// parks the next frame (backpressure), snapshots are whole frames, events
// follow every change, and closing drains or refuses what is queued.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <condition_variable>
#include <filesystem>
#include <future>
#include <map>
#include <mutex>
#include <thread>
#include <tuple>

#include "fault_vfs.h"
#include "live_map.h"
#include "map_registry.h"
#include "semmap/storage/sql.h"
#include "synthetic_scene.h"

namespace semmap::server {
namespace {

namespace ts = test_support;
using ::testing::HasSubstr;

const ts::SceneBox kChair = ts::boxOnFloor(2.0, 0.0, {0.4, 0.4, 0.8});

Frame chairFrame(std::uint64_t sequence) {
  ts::SyntheticScene scene;
  scene.setFloor({-4, -4}, {6, 4}).addWall({{3.5, -4}, {3.5, 4}, 2.5}).addBox(kChair);
  const Eigen::Matrix4d T = ts::lookAt({0.0, -0.3 + 0.1 * static_cast<double>(sequence % 7), 1.3}, {2.0, 0.0, 0.3});
  return ts::makeFrame(scene, T, {ts::detectionOf("Chair", ts::defaultIntrinsics(), T, kChair)}, sequence);
}

// A map in memory only.
std::shared_ptr<LiveMap> makeMap(const LiveMapOptions& options) {
  auto map = LiveMap::create("test", MapperConfig{}, options, nullptr);
  EXPECT_TRUE(map.ok()) << map.status();
  return map.ok() ? *map : nullptr;
}

std::shared_ptr<LiveMap> makeMap(std::size_t queue_capacity) { return makeMap(LiveMapOptions{queue_capacity, 1000}); }

// Collects outcomes in the order the writer produced them.
struct Outcomes {
  std::mutex mutex;
  std::condition_variable changed;
  std::vector<std::pair<std::uint64_t, FrameOutcome>> done;

  FrameJob job(Frame frame) {
    const std::uint64_t seq = frame.sequence;
    return FrameJob{std::move(frame), [this, seq](FrameOutcome o) {
                      std::lock_guard lock(mutex);
                      done.emplace_back(seq, std::move(o));
                      changed.notify_all();
                    }};
  }
  void waitFor(std::size_t n) {
    std::unique_lock lock(mutex);
    changed.wait(lock, [&] { return done.size() >= n; });
  }
};

TEST(LiveMap, AppliesFramesInSubmissionOrderAndPublishesSnapshotsAndEvents) {
  auto map = makeMap(8);
  Outcomes outcomes;
  for (std::uint64_t i = 1; i <= 4; ++i) {
    auto admitted = map->submit(outcomes.job(chairFrame(i)), nullptr);
    ASSERT_TRUE(admitted.ok());
    EXPECT_EQ(*admitted, LiveMap::Admission::kQueued);
  }
  outcomes.waitFor(4);
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(outcomes.done[i].first, i + 1);
    EXPECT_TRUE(outcomes.done[i].second.status.ok());
    EXPECT_EQ(outcomes.done[i].second.result.map_version, i + 1);
  }
  const auto snapshot = map->snapshot();
  EXPECT_EQ(snapshot->map_version, 4u);
  ASSERT_EQ(snapshot->objects.size(), 1u);
  EXPECT_EQ(snapshot->objects.objects().begin()->second.existence.hits(), 4);

  auto events = map->events().readAfter(0, 100);
  ASSERT_TRUE(events.ok());
  ASSERT_EQ(events->size(), 4u);
  EXPECT_EQ(events->front().kind, ChangeEvent::Kind::kCreated);
  EXPECT_EQ(events->back().kind, ChangeEvent::Kind::kUpdated);
  EXPECT_TRUE(events->back().object->cloud.points.empty()) << "events do not carry clouds";
  EXPECT_GT(events->back().object->shapes.point_count, 0u);

  const MapStats stats = map->stats();
  EXPECT_EQ(stats.frames_applied, 4u);
  EXPECT_EQ(stats.object_count, 1u);
}

TEST(LiveMap, ARejectedFrameIsAnsweredAndChangesNothing) {
  auto map = makeMap(4);
  Outcomes outcomes;
  Frame bad = chairFrame(1);
  bad.intrinsics.fx = -1.0;
  ASSERT_TRUE(map->submit(outcomes.job(std::move(bad)), nullptr).ok());
  ASSERT_TRUE(map->submit(outcomes.job(chairFrame(2)), nullptr).ok());
  outcomes.waitFor(2);
  EXPECT_EQ(outcomes.done[0].second.status.code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(outcomes.done[1].second.status.ok());
  EXPECT_EQ(map->stats().frames_rejected, 1u);
  EXPECT_EQ(map->snapshot()->map_version, 1u);
}

// Clients choose robot ids: the map keeps counters for at most max_robots
// of them and none for ids too long to store, whatever the frames carry. A
// refused frame reports the map's version, which it left unchanged.
TEST(LiveMap, RobotCountersAreBoundedWhateverClientsSend) {
  LiveMapOptions options{4, 1000};
  options.max_robots = 2;
  const std::shared_ptr<LiveMap> map = makeMap(options);
  ASSERT_TRUE(map);
  Outcomes outcomes;
  auto from = [](std::string robot, std::uint64_t sequence) {
    Frame f = chairFrame(sequence);
    f.robot_id = std::move(robot);
    return f;
  };
  ASSERT_TRUE(map->submit(outcomes.job(from(std::string(200, 'x'), 1)), nullptr).ok());  // > max_label_length
  ASSERT_TRUE(map->submit(outcomes.job(from("a", 2)), nullptr).ok());
  ASSERT_TRUE(map->submit(outcomes.job(from("b", 3)), nullptr).ok());
  ASSERT_TRUE(map->submit(outcomes.job(from("c", 4)), nullptr).ok());  // one robot too many
  FrameJob undecodable = outcomes.job(from("d", 5));                   // as the services pass a decode error
  undecodable.refused = Status::InvalidArgument("frame 5: depth is not a PNG");
  ASSERT_TRUE(map->submit(std::move(undecodable), nullptr).ok());
  ASSERT_TRUE(map->submit(outcomes.job(from("a", 6)), nullptr).ok());  // known robots still go on
  outcomes.waitFor(6);
  const auto& done = outcomes.done;
  EXPECT_EQ(done[0].second.status.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(done[0].second.status.message(), HasSubstr("robot_id is longer than"));
  EXPECT_TRUE(done[1].second.status.ok() && done[2].second.status.ok());
  EXPECT_EQ(done[3].second.status.code(), StatusCode::kResourceExhausted);
  EXPECT_THAT(done[3].second.status.message(), HasSubstr("server.max_robots_per_map"));
  EXPECT_EQ(done[3].second.result.map_version, 2u) << "the map's version, unchanged by the refused frame";
  EXPECT_EQ(done[4].second.status.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(done[4].second.status.message(), "frame 5: depth is not a PNG");
  EXPECT_TRUE(done[5].second.status.ok());
  EXPECT_EQ(done[5].second.result.map_version, 3u);

  const MapStats stats = map->stats();
  ASSERT_EQ(stats.robots.size(), 2u);
  EXPECT_EQ(stats.robots.at("a").frames_applied, 2u);
  EXPECT_EQ(stats.robots.at("b").frames_applied, 1u);
  EXPECT_EQ(stats.frames_rejected, 3u);
  EXPECT_EQ(stats.frames_applied, 3u);
}

// Holds the writer thread inside frame 1's `done` until released, so the
// tests know exactly what is queued.
struct WriterGate {
  std::promise<void> entered, release;
  FrameJob job(Frame frame) {
    return FrameJob{std::move(frame), [this](FrameOutcome) {
                      entered.set_value();
                      release.get_future().wait();
                    }};
  }
};

TEST(LiveMap, AFullQueueParksTheNextFrameUntilASlotFrees) {
  auto map = makeMap(1);
  WriterGate gate;
  Outcomes outcomes;
  ASSERT_TRUE(map->submit(gate.job(chairFrame(1)), nullptr).ok());
  gate.entered.get_future().wait();  // the writer holds frame 1; the queue is empty
  auto second = map->submit(outcomes.job(chairFrame(2)), nullptr);
  std::promise<void> queued;
  auto third = map->submit(outcomes.job(chairFrame(3)), [&] { queued.set_value(); });
  ASSERT_TRUE(second.ok() && third.ok());
  EXPECT_EQ(*second, LiveMap::Admission::kQueued);
  EXPECT_EQ(*third, LiveMap::Admission::kParked) << "the one slot is taken";
  EXPECT_EQ(map->stats().queue_depth, 2u);
  gate.release.set_value();
  queued.get_future().wait();  // moved into the queue once the writer took frame 2
  outcomes.waitFor(2);
  EXPECT_EQ(outcomes.done[0].first, 2u);
  EXPECT_EQ(outcomes.done[1].first, 3u) << "parking keeps the order";
}

std::shared_ptr<LiveMap> makeMap(std::size_t queue_capacity, QueueFullPolicy policy) {
  LiveMapOptions options{queue_capacity, 1000};
  options.queue_full_policy = policy;
  return makeMap(options);
}

TEST(LiveMap, RejectPolicyRefusesTheNewFrameWhenTheQueueIsFull) {
  auto map = makeMap(1, QueueFullPolicy::kReject);
  WriterGate gate;
  Outcomes outcomes;
  ASSERT_TRUE(map->submit(gate.job(chairFrame(1)), nullptr).ok());
  gate.entered.get_future().wait();
  ASSERT_TRUE(map->submit(outcomes.job(chairFrame(2)), nullptr).ok());
  auto third = map->submit(outcomes.job(chairFrame(3)), nullptr);
  EXPECT_EQ(third.status().code(), StatusCode::kResourceExhausted);
  EXPECT_THAT(third.status().message(), HasSubstr("frame 3 refused: map 'test' has 1 frames waiting"));
  EXPECT_EQ(map->stats().frames_dropped, 1u);
  gate.release.set_value();
  outcomes.waitFor(1);
  EXPECT_EQ(outcomes.done[0].first, 2u);
  EXPECT_TRUE(outcomes.done[0].second.status.ok());
}

TEST(LiveMap, DropOldestPolicyAnswersTheOldestWaitingFrameAndQueuesTheNew) {
  auto map = makeMap(2, QueueFullPolicy::kDropOldest);
  WriterGate gate;
  Outcomes outcomes;
  ASSERT_TRUE(map->submit(gate.job(chairFrame(1)), nullptr).ok());
  gate.entered.get_future().wait();
  for (std::uint64_t seq = 2; seq <= 4; ++seq) {
    auto admitted = map->submit(outcomes.job(chairFrame(seq)), nullptr);
    ASSERT_TRUE(admitted.ok());
    EXPECT_EQ(*admitted, LiveMap::Admission::kQueued) << "never blocks";
  }
  EXPECT_EQ(map->stats().frames_dropped, 1u);
  gate.release.set_value();
  outcomes.waitFor(3);
  std::map<std::uint64_t, Status> by_seq;
  for (const auto& [seq, o] : outcomes.done) by_seq[seq] = o.status;
  EXPECT_EQ(by_seq.at(2).code(), StatusCode::kResourceExhausted) << "the oldest waiting frame went";
  EXPECT_THAT(by_seq.at(2).message(), HasSubstr("frame 2 dropped unapplied"));
  EXPECT_TRUE(by_seq.at(3).ok());
  EXPECT_TRUE(by_seq.at(4).ok());
  EXPECT_EQ(map->stats().frames_applied, 3u);
}

TEST(LiveMap, FramesOfABatchArePreparedInParallelAndAppliedInOrderAsOneAtATime) {
  LiveMapOptions options{16, 1000};
  options.prepare_pool = std::make_shared<PreparePool>(3);
  const std::shared_ptr<LiveMap> map = makeMap(options);
  ASSERT_TRUE(map);
  std::vector<Frame> frames;
  for (std::uint64_t i = 1; i <= 7; ++i) frames.push_back(chairFrame(i));
  frames[3].intrinsics.fx = -1.0;  // frame 4: validation refuses it
  WriterGate gate;
  Outcomes outcomes;
  ASSERT_TRUE(map->submit(gate.job(frames[0]), nullptr).ok());
  gate.entered.get_future().wait();  // the writer holds frame 1: frames 2 to 7 queue up as one batch
  for (std::size_t i = 1; i < frames.size(); ++i) ASSERT_TRUE(map->submit(outcomes.job(frames[i]), nullptr).ok());
  gate.release.set_value();
  outcomes.waitFor(frames.size() - 1);

  // The same frames one at a time, without a server.
  StatusOr<Mapper> alone = Mapper::create(MapperConfig{});
  ASSERT_TRUE(alone.ok());
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const StatusOr<FrameResult> expected = alone->apply(frames[i]);
    if (i == 0) continue;
    const auto& [sequence, outcome] = outcomes.done[i - 1];
    EXPECT_EQ(sequence, frames[i].sequence) << "answered in submission order";
    ASSERT_EQ(outcome.status.code(), expected.status().code()) << "frame " << sequence << ": " << outcome.status;
    if (!expected.ok()) continue;
    EXPECT_EQ(outcome.result.map_version, expected->map_version);
    EXPECT_EQ(outcome.result.observations, expected->observations);
  }
  EXPECT_EQ(outcomes.done[2].second.status.code(), StatusCode::kInvalidArgument);
  const auto snapshot = map->snapshot();
  ASSERT_EQ(snapshot->objects.size(), alone->objects().size());
  for (const auto& [id, o] : alone->objects().objects()) {
    const MapObject* served = snapshot->objects.find(id);
    ASSERT_NE(served, nullptr);
    EXPECT_EQ(served->version, o.version);
    EXPECT_EQ(served->existence.window(), o.existence.window());
    EXPECT_EQ(served->cloud.points, o.cloud.points);
  }
}

TEST(LiveMap, ClosingWithoutDrainRefusesQueuedFramesWithTheReason) {
  auto map = makeMap(16);
  WriterGate gate;
  Outcomes outcomes;
  ASSERT_TRUE(map->submit(gate.job(chairFrame(1)), nullptr).ok());
  gate.entered.get_future().wait();
  for (std::uint64_t i = 2; i <= 6; ++i) ASSERT_TRUE(map->submit(outcomes.job(chairFrame(i)), nullptr).ok());
  std::thread closer([&] { map->close(Status::NotFound("map 'test' was deleted"), /*drain=*/false); });
  // Once close() has begun, submissions fail; only then may the writer go on.
  while (map->submit(outcomes.job(chairFrame(99)), nullptr).ok()) std::this_thread::yield();
  gate.release.set_value();
  closer.join();
  for (const auto& [seq, o] : outcomes.done) {
    EXPECT_EQ(o.status.code(), StatusCode::kNotFound) << "frame " << seq;
    EXPECT_THAT(o.status.message(), HasSubstr("was deleted"));
  }
  EXPECT_GE(outcomes.done.size(), 5u);
  EXPECT_EQ(map->snapshot()->map_version, 1u) << "only the frame on the writer was applied";
  auto after = map->submit(outcomes.job(chairFrame(7)), nullptr);
  EXPECT_EQ(after.status().code(), StatusCode::kNotFound);
}

TEST(LiveMap, ClosingWithDrainAppliesEverythingQueued) {
  auto map = makeMap(16);
  Outcomes outcomes;
  for (std::uint64_t i = 1; i <= 5; ++i) ASSERT_TRUE(map->submit(outcomes.job(chairFrame(i)), nullptr).ok());
  map->close(Status::Unavailable("shutting down"), /*drain=*/true);
  ASSERT_EQ(outcomes.done.size(), 5u) << "close() returns after the writer finished";
  for (const auto& [seq, o] : outcomes.done) EXPECT_TRUE(o.status.ok());
  EXPECT_EQ(map->snapshot()->map_version, 5u);
}

std::string tempDb(const std::string& name) {
  const std::filesystem::path dir = std::filesystem::path(::testing::TempDir()) / "semmap-live-map";
  std::filesystem::create_directories(dir);
  const std::string path = (dir / name).string();
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(path + suffix);
  return path;
}

std::shared_ptr<storage::MapStore> openStore(const std::string& path) {
  auto store = storage::MapStore::open(path);
  EXPECT_TRUE(store.ok()) << store.status();
  return store.ok() ? std::shared_ptr<storage::MapStore>(std::move(store).value()) : nullptr;
}

TEST(LiveMap, WithADatabaseFramesAreAcknowledgedDurableAndTheMapReloadsExactly) {
  const std::string path = tempDb("reload.db");
  std::shared_ptr<storage::MapStore> store = openStore(path);
  LiveMapOptions options{8, 1000, 4, "# test"};
  std::vector<ChangeEvent> events_before;
  std::shared_ptr<const MapSnapshot> before;
  {
    auto map = LiveMap::create("kitchen", MapperConfig{}, options, store);
    ASSERT_TRUE(map.ok()) << map.status();
    Outcomes outcomes;
    for (std::uint64_t i = 1; i <= 5; ++i) ASSERT_TRUE((*map)->submit(outcomes.job(chairFrame(i)), nullptr).ok());
    outcomes.waitFor(5);
    for (const auto& [seq, o] : outcomes.done) {
      EXPECT_TRUE(o.status.ok());
      EXPECT_TRUE(o.durable) << "frame " << seq;
    }
    before = (*map)->snapshot();
    events_before = *(*map)->events().readAfter(0, 100);
    (*map)->close(Status::Unavailable("test"), true);
  }
  store.reset();
  store = openStore(path);
  auto stored = store->loadMap("kitchen", 1000);
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->parameters, "# test");
  auto reloaded = LiveMap::create("kitchen", MapperConfig{}, options, store, std::move(*stored));
  ASSERT_TRUE(reloaded.ok()) << reloaded.status();
  const auto after = (*reloaded)->snapshot();
  EXPECT_EQ(after->map_version, before->map_version);
  ASSERT_EQ(after->objects.size(), before->objects.size());
  const MapObject& a = before->objects.objects().begin()->second;
  const MapObject& b = after->objects.objects().begin()->second;
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.shapes.footprint, b.shapes.footprint);
  EXPECT_EQ(a.cloud.points, b.cloud.points);
  EXPECT_EQ(a.existence.window(), b.existence.window());
  EXPECT_EQ(a.seen_by, b.seen_by);
  EXPECT_EQ((*reloaded)->stats().frames_applied, 5u);
  auto events_after = (*reloaded)->events().readAfter(0, 100);
  ASSERT_TRUE(events_after.ok()) << "the change history is reloaded";
  ASSERT_EQ(events_after->size(), events_before.size());
  EXPECT_EQ(events_after->back().map_version, events_before.back().map_version);

  // The reloaded map continues: same object, window one longer.
  Outcomes more;
  ASSERT_TRUE((*reloaded)->submit(more.job(chairFrame(6)), nullptr).ok());
  more.waitFor(1);
  ASSERT_TRUE(more.done[0].second.status.ok());
  ASSERT_EQ((*reloaded)->snapshot()->objects.size(), 1u);
  EXPECT_EQ((*reloaded)->snapshot()->objects.objects().begin()->second.existence.observations(), 6);
}

TEST(LiveMap, WhenItsDatabaseFailsTheFrameIsRefusedAndTheMapStaysAsStored) {
  const std::string path = tempDb("broken.db");
  std::shared_ptr<storage::MapStore> store = openStore(path);
  auto map = LiveMap::create("m", MapperConfig{}, LiveMapOptions{8, 1000, 1, ""}, store);
  ASSERT_TRUE(map.ok());
  Outcomes outcomes;
  ASSERT_TRUE((*map)->submit(outcomes.job(chairFrame(1)), nullptr).ok());
  outcomes.waitFor(1);
  ASSERT_TRUE(outcomes.done[0].second.durable);
  // Someone removes the map's row behind the server's back: the next commit
  // fails, and so does reading the map back.
  {
    auto db = storage::Database::open(path);
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE(db->exec("PRAGMA foreign_keys = ON; DELETE FROM maps WHERE name = 'm'").ok());
  }
  ASSERT_TRUE((*map)->submit(outcomes.job(chairFrame(2)), nullptr).ok());
  ASSERT_TRUE((*map)->submit(outcomes.job(chairFrame(3)), nullptr).ok());
  outcomes.waitFor(3);
  EXPECT_FALSE(outcomes.done[1].second.status.ok());
  EXPECT_THAT(outcomes.done[1].second.status.message(), HasSubstr("could not be stored"));
  EXPECT_FALSE(outcomes.done[1].second.durable);
  EXPECT_EQ(outcomes.done[2].second.status.code(), StatusCode::kUnavailable);
  EXPECT_THAT(outcomes.done[2].second.status.message(), HasSubstr("restart semmapd"));
  EXPECT_EQ((*map)->snapshot()->map_version, 1u) << "queries keep the last stored state";
}

// Map "m" in a store at `path` opened through the fault VFS (the map owns
// the store: resetting it after close() closes the file).
std::shared_ptr<LiveMap> faultyMap(const std::string& path, const LiveMapOptions& options) {
  storage::StoreOptions store_options;
  store_options.vfs = storage::registerFaultVfs();
  auto store = storage::MapStore::open(path, store_options);
  EXPECT_TRUE(store.ok()) << store.status();
  if (!store.ok()) return nullptr;
  auto map = LiveMap::create("m", MapperConfig{}, options, std::shared_ptr<storage::MapStore>(std::move(store).value()));
  EXPECT_TRUE(map.ok()) << map.status();
  return map.ok() ? *map : nullptr;
}

// Reopened with the default VFS, the file at `path` is intact and holds
// exactly `durable` frames of map "m".
void expectStoredExactly(const std::string& path, std::uint64_t durable) {
  auto reopened = storage::MapStore::open(path);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  auto stored = (*reopened)->loadMap("m", 0);
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->counters.frames_applied, durable) << "exactly the frames acknowledged durable";
  EXPECT_EQ(stored->counters.map_version, durable);
  auto db = storage::Database::open(path, storage::Database::Mode::kReadOnly);
  ASSERT_TRUE(db.ok());
  auto check = db->integrityCheck();
  ASSERT_TRUE(check.ok());
  EXPECT_EQ(*check, "ok");
}

// Storage faults as a failing disk gives them, at every write and every
// sync of a commit in turn (SQLite's fault-injection tests walk them the
// same way): the frame is refused naming the database, counted, queries
// keep the stored state, ingest resumes by itself once the disk heals, and
// the file holds exactly the frames acknowledged durable.
TEST(LiveMap, EveryFailedWriteOrSyncOfACommitRefusesItsFrameAndIngestResumesAfterwards) {
  const std::string path = tempDb("faults.db");
  std::shared_ptr<LiveMap> map = faultyMap(path, LiveMapOptions{8, 1000, 1, ""});
  ASSERT_TRUE(map);
  Outcomes outcomes;
  std::uint64_t sequence = 0;
  auto apply = [&] {
    EXPECT_TRUE(map->submit(outcomes.job(chairFrame(++sequence)), nullptr).ok());
    outcomes.waitFor(sequence);
    return outcomes.done.back().second;
  };
  ASSERT_TRUE(apply().durable);
  const long writes_before = storage::faultVfsOperations(storage::FaultOp::kWrite);
  const long syncs_before = storage::faultVfsOperations(storage::FaultOp::kSync);
  ASSERT_TRUE(apply().durable);
  const long writes = storage::faultVfsOperations(storage::FaultOp::kWrite) - writes_before;
  const long syncs = storage::faultVfsOperations(storage::FaultOp::kSync) - syncs_before;
  ASSERT_GT(writes, 0);
  ASSERT_GT(syncs, 0);
  std::uint64_t durable = 2, refused = 0;
  for (const auto& [op, count, error] : {std::tuple{storage::FaultOp::kWrite, writes, SQLITE_FULL},
                                         std::tuple{storage::FaultOp::kSync, syncs, SQLITE_IOERR_FSYNC}}) {
    for (long k = 0; k < count; ++k) {
      storage::injectFault(op, k, error);  // the disk fails from the k-th operation of the commit on
      const FrameOutcome failed = apply();
      storage::clearFaults();
      SCOPED_TRACE(std::string(op == storage::FaultOp::kWrite ? "write " : "sync ") + std::to_string(k));
      if (failed.status.ok()) {  // the fault came after the commit's last write of this kind
        EXPECT_TRUE(failed.durable);
        ++durable;
      } else {
        EXPECT_EQ(failed.status.code(), StatusCode::kResourceExhausted) << failed.status;
        EXPECT_THAT(failed.status.message(), HasSubstr(path));
        EXPECT_FALSE(failed.durable);
        ++refused;
      }
      EXPECT_EQ(map->snapshot()->map_version, durable) << "queries answer the stored state";
      const FrameOutcome healed = apply();
      EXPECT_TRUE(healed.status.ok() && healed.durable) << "ingest resumes by itself: " << healed.status;
      ++durable;
    }
  }
  std::printf("a commit: %ld writes, %ld syncs; a fault at %llu of them refused the frame\n", writes, syncs,
              static_cast<unsigned long long>(refused));
  EXPECT_GT(refused, 0u);
  const std::string robot = chairFrame(1).robot_id;
  EXPECT_EQ(map->stats().frames_rejected, refused) << "refused frames are counted";
  EXPECT_EQ(map->stats().robots.at(robot).frames_rejected, refused) << "and counted for their robot";
  // A disk that stays full: refusals in a row are all counted.
  storage::injectFault(storage::FaultOp::kWrite, 0, SQLITE_FULL);
  for (int i = 0; i < 3; ++i) EXPECT_FALSE(apply().status.ok());
  storage::clearFaults();
  EXPECT_EQ(map->stats().frames_rejected, refused + 3);
  EXPECT_EQ(map->stats().robots.at(robot).frames_rejected, refused + 3);
  ASSERT_TRUE(apply().durable);
  ++durable;
  map->close(Status::Unavailable("test"), true);
  map.reset();
  expectStoredExactly(path, durable);
  auto reopened = storage::MapStore::open(path);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  auto stored = (*reopened)->loadMap("m", 0);
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->counters.frames_rejected, refused + 3) << "the refusals are stored with the next commit";
  EXPECT_EQ(stored->robots.at(robot).frames_rejected, refused + 3);
  EXPECT_EQ(stored->robots.at(robot).frames_applied, durable);
}

// A power cut at a sync point (the first, second and third sync from now):
// what was written but not synced is lost. Reopened, the file holds exactly
// the frames acknowledged durable before the cut.
TEST(LiveMap, AfterAPowerCutAtASyncTheFileHoldsExactlyTheDurableFrames) {
  for (long cut_at = 0; cut_at < 3; ++cut_at) {
    SCOPED_TRACE("power cut at sync " + std::to_string(cut_at));
    const std::string path = tempDb("power-cut.db");
    std::shared_ptr<LiveMap> map = faultyMap(path, LiveMapOptions{8, 1000, 1, ""});
    ASSERT_TRUE(map);
    Outcomes outcomes;
    std::uint64_t durable = 0;
    for (std::uint64_t i = 1; i <= 6; ++i) {
      if (i == 3) storage::injectPowerCut(cut_at);
      ASSERT_TRUE(map->submit(outcomes.job(chairFrame(i)), nullptr).ok());
      outcomes.waitFor(i);
      durable += outcomes.done.back().second.durable ? 1 : 0;
    }
    EXPECT_EQ(durable, 2u + static_cast<std::uint64_t>(cut_at)) << "the frames before the cut, none after";
    map->close(Status::Unavailable("test"), false);
    map.reset();  // closing the file writes nothing: the disk is gone
    storage::clearFaults();
    expectStoredExactly(path, durable);
  }
}

// Subscriptions in these tests: the definition is the label of a MATCHES query.
LiveMapOptions withSubscriptions(LiveMapOptions options) {
  options.decode_subscription = [](const std::string& label) -> StatusOr<Relation> {
    Relation r;
    r.subject.labels = {label};
    return r;
  };
  options.max_subscriptions = 2;
  return options;
}

Relation matching(const std::string& label) { return *withSubscriptions({}).decode_subscription(label); }

std::vector<std::pair<SubscriptionTransition::Kind, std::uint64_t>> transitionsOf(LiveMap& map, std::uint64_t id) {
  auto read = map.events().readTransitionsAfter(id, 0, 1000);
  EXPECT_TRUE(read.ok()) << read.status();
  std::vector<std::pair<SubscriptionTransition::Kind, std::uint64_t>> out;
  if (read.ok()) {
    for (const SubscriptionTransition& t : read->transitions) out.emplace_back(t.kind, t.map_version);
  }
  return out;
}

TEST(LiveMap, SubscriptionsAreNamedLimitedAndDeleted) {
  auto map = makeMap(withSubscriptions(LiveMapOptions{8, 1000}));
  auto chairs = map->addSubscription("chairs", "Chair", matching("Chair"));
  ASSERT_TRUE(chairs.ok()) << chairs.status();
  auto again = map->addSubscription("chairs", "Chair", matching("Chair"));
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->spec, chairs->spec) << "the same name and definition is the same subscription";
  EXPECT_EQ(map->addSubscription("chairs", "Table", matching("Table")).status().code(), StatusCode::kAlreadyExists);
  ASSERT_TRUE(map->addSubscription("tables", "Table", matching("Table")).ok());
  auto third = map->addSubscription("mugs", "Mug", matching("Mug"));
  EXPECT_EQ(third.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(third.status().message(), HasSubstr("server.max_subscriptions_per_map"));
  EXPECT_EQ(map->snapshot()->subscriptions->size(), 2u) << "published with the snapshot";
  ASSERT_TRUE(map->removeSubscription("tables").ok());
  EXPECT_EQ(map->removeSubscription("tables").code(), StatusCode::kNotFound);
  auto reused = map->addSubscription("tables", "Table", matching("Table"));
  ASSERT_TRUE(reused.ok());
  EXPECT_GT(reused->spec->id, chairs->spec->id) << "a name reused after a delete is a new subscription";
  map->close(Status::Unavailable("closed"), true);
  EXPECT_EQ(map->addSubscription("x", "Mug", matching("Mug")).status().code(), StatusCode::kUnavailable);
}

// The frame that confirms the chair fails to commit: the map goes back to
// what is stored, and so does the subscription, so that the chair enters
// once, with the frame that does commit, and the transition is stored.
TEST(LiveMap, AFailedCommitLeavesNoTransitionBehindAndTransitionsReload) {
  // Which frame confirms the chair, on a map that commits everything.
  std::uint64_t confirming = 0;
  {
    auto probe = makeMap(withSubscriptions(LiveMapOptions{8, 1000}));
    const auto id = probe->addSubscription("chairs", "Chair", matching("Chair"))->spec->id;
    Outcomes outcomes;
    for (std::uint64_t seq = 1; confirming == 0 && seq <= 10; ++seq) {
      ASSERT_TRUE(probe->submit(outcomes.job(chairFrame(seq)), nullptr).ok());
      outcomes.waitFor(seq);
      if (!transitionsOf(*probe, id).empty()) confirming = seq;
    }
    ASSERT_GT(confirming, 1u) << "the chair should be tentative at first";
  }
  const std::string path = tempDb("subscription-faults.db");
  std::shared_ptr<LiveMap> map = faultyMap(path, withSubscriptions(LiveMapOptions{8, 1000, 1, ""}));
  ASSERT_TRUE(map);
  const auto id = map->addSubscription("chairs", "Chair", matching("Chair"))->spec->id;
  Outcomes outcomes;
  for (std::uint64_t seq = 1; seq <= confirming + 2; ++seq) {
    if (seq == confirming) storage::injectFault(storage::FaultOp::kWrite, 0, SQLITE_FULL);
    ASSERT_TRUE(map->submit(outcomes.job(chairFrame(seq)), nullptr).ok());
    outcomes.waitFor(seq);
    storage::clearFaults();
    EXPECT_EQ(outcomes.done.back().second.status.ok(), seq != confirming) << "frame " << seq;
  }
  using Kind = SubscriptionTransition::Kind;
  const std::vector<std::pair<Kind, std::uint64_t>> expected = {{Kind::kEnter, confirming}};
  EXPECT_EQ(transitionsOf(*map, id), expected) << "one ENTER, at the version of the frame that committed";
  EXPECT_EQ(map->snapshot()->subscriptions->at("chairs").matches->size(), 1u);
  map->close(Status::Unavailable("test"), true);
  map.reset();

  auto store = storage::MapStore::open(path);
  ASSERT_TRUE(store.ok());
  auto stored = (*store)->loadMap("m", 1000);
  ASSERT_TRUE(stored.ok()) << stored.status();
  auto reloaded = LiveMap::create("m", MapperConfig{}, withSubscriptions(LiveMapOptions{8, 1000, 1, ""}),
                                  std::shared_ptr<storage::MapStore>(std::move(*store)), std::move(*stored));
  ASSERT_TRUE(reloaded.ok()) << reloaded.status();
  EXPECT_EQ(transitionsOf(**reloaded, id), expected) << "the transition was stored with its frame";
  const auto published = (*reloaded)->snapshot()->subscriptions->at("chairs");
  EXPECT_EQ(published.matches->size(), 1u) << "and the reloaded map matches what it did";
  EXPECT_EQ(published.spec->created_map_version, 0u);
}

// A commit of several frames that fails (here a write that fails once) is
// retried a frame at a time: no frame is refused for another's trouble.
TEST(LiveMap, AFailedCommitOfABatchRefusesNoFrameThatCommitsAlone) {
  std::shared_ptr<LiveMap> map = faultyMap(tempDb("batch-fault.db"), LiveMapOptions{16, 1000, 8, ""});
  ASSERT_TRUE(map);
  WriterGate gate;
  Outcomes outcomes;
  ASSERT_TRUE(map->submit(gate.job(chairFrame(1)), nullptr).ok());
  gate.entered.get_future().wait();  // the writer holds frame 1: frames 2 to 5 queue up as one batch
  for (std::uint64_t i = 2; i <= 5; ++i) ASSERT_TRUE(map->submit(outcomes.job(chairFrame(i)), nullptr).ok());
  // Frame 1 is committed (its answer holds the writer): the batch's first write fails, once.
  storage::injectFault(storage::FaultOp::kWrite, 0, SQLITE_IOERR_WRITE, /*count=*/1);
  const long failures_before = storage::faultVfsFailures();
  gate.release.set_value();
  outcomes.waitFor(4);
  storage::clearFaults();
  EXPECT_EQ(storage::faultVfsFailures(), failures_before + 1) << "the batch's commit met the fault";
  for (const auto& [seq, o] : outcomes.done) {
    EXPECT_TRUE(o.status.ok() && o.durable) << "frame " << seq << ": " << o.status;
  }
  EXPECT_EQ(map->stats().frames_applied, 5u);
  EXPECT_EQ(map->stats().frames_rejected, 0u);
}

// A map of one chair seen in `frames` frames, stored in `store`; returns
// what it served last.
std::shared_ptr<const MapSnapshot> storeChairMap(const std::shared_ptr<storage::MapStore>& store, int frames) {
  auto map = LiveMap::create("kitchen", MapperConfig{}, LiveMapOptions{8, 1000, 4, ""}, store);
  EXPECT_TRUE(map.ok()) << map.status();
  if (!map.ok()) return nullptr;
  Outcomes outcomes;
  for (int i = 1; i <= frames; ++i) EXPECT_TRUE((*map)->submit(outcomes.job(chairFrame(i)), nullptr).ok());
  outcomes.waitFor(static_cast<std::size_t>(frames));
  for (const auto& [seq, o] : outcomes.done) EXPECT_TRUE(o.durable) << "frame " << seq;
  auto served = (*map)->snapshot();
  (*map)->close(Status::Unavailable("test"), true);
  return served;
}

TEST(LiveMap, AMapReloadedWithoutItsCloudsAppliesFramesWhileItReadsThemAndLosesNone) {
  const std::string path = tempDb("clouds-later.db");
  std::shared_ptr<storage::MapStore> store = openStore(path);
  const auto before = storeChairMap(store, 4);
  ASSERT_TRUE(before && before->objects.size() == 1u);
  const MapObject& chair_before = before->objects.objects().begin()->second;
  ASSERT_GT(chair_before.cloud.size(), 0u);
  // Copies of the chair far from the camera, so that the clouds take several
  // batches to read; the chair itself moves to the last batch, which a frame
  // sent at once comes before (whichever comes first, nothing may be lost).
  std::vector<MapObject> far;
  MapObject chair = chair_before;
  {
    auto full = store->loadMap("kitchen", 0);
    ASSERT_TRUE(full.ok()) << full.status();
    storage::MapCommit more;
    more.counters = full->counters;
    for (int i = 0; i < 700; ++i) {
      MapObject o = chair_before;
      o.id = ObjectId{more.counters.next_object_id++};
      const float dx = 50.0f + static_cast<float>(i);
      for (Eigen::Vector3f& p : o.cloud.points) p.x() += dx;
      for (Point2& p : o.shapes.footprint) p.x += dx;
      o.shapes.obb.center.x += dx;
      o.shapes.centroid_2d.x += dx;
      o.shapes.centroid_3d.x() += dx;
      far.push_back(std::move(o));
    }
    for (const MapObject& o : far) more.upserts.push_back(&o);
    chair.id = ObjectId{more.counters.next_object_id++};
    more.upserts.push_back(&chair);
    more.removed.push_back(chair_before.id);
    ASSERT_TRUE(store->commit("kitchen", more).ok());
  }

  auto stored = store->loadMap("kitchen", 1000, storage::CloudLoading::kLater);
  ASSERT_TRUE(stored.ok()) << stored.status();
  auto map = LiveMap::create("kitchen", MapperConfig{}, LiveMapOptions{8, 1000, 4, ""}, store, std::move(*stored));
  ASSERT_TRUE(map.ok()) << map.status();
  // Queued at once: it reads the chair's cloud first, or it would store the
  // chair with only this frame's points.
  Outcomes outcomes;
  ASSERT_TRUE((*map)->submit(outcomes.job(chairFrame(5)), nullptr).ok());
  EXPECT_EQ((*map)->snapshot()->objects.size(), 1u + far.size()) << "the objects are served from the start";
  // What a point-cloud query reads for an object whose cloud is not read yet.
  auto cloud = (*map)->storedCloud(far[3].id, far[3].version);
  ASSERT_TRUE(cloud.ok()) << cloud.status();
  EXPECT_EQ(cloud->points, far[3].cloud.points);
  EXPECT_EQ((*map)->storedCloud(far[3].id, far[3].version + 1).status().code(), StatusCode::kUnavailable)
      << "the object changed since the query's snapshot";
  EXPECT_EQ((*map)->storedCloud(chair_before.id, chair_before.version).status().code(), StatusCode::kNotFound);
  outcomes.waitFor(1);
  ASSERT_TRUE(outcomes.done[0].second.status.ok()) << outcomes.done[0].second.status;
  EXPECT_TRUE(outcomes.done[0].second.durable);

  const auto with_clouds = (*map)->snapshotWithPointClouds(std::chrono::seconds(60));
  ASSERT_TRUE(with_clouds->point_clouds.ok()) << with_clouds->point_clouds;
  EXPECT_FALSE((*map)->stats().loading_point_clouds);
  const MapObject& updated = *with_clouds->objects.find(chair.id);
  EXPECT_EQ(updated.existence.observations(), 5) << "the frame updated the stored chair";
  EXPECT_GE(updated.cloud.size(), chair_before.cloud.size()) << "its points were fused into the stored cloud";
  for (const MapObject& o : far) {
    const MapObject* served = with_clouds->objects.find(o.id);
    ASSERT_NE(served, nullptr);
    ASSERT_EQ(served->cloud.points, o.cloud.points) << "object " << o.id.value;
    EXPECT_EQ(served->version, o.version);
  }
  (*map)->close(Status::Unavailable("test"), true);

  auto reread = store->loadMap("kitchen", 0);
  ASSERT_TRUE(reread.ok());
  EXPECT_EQ(reread->objects.find(chair.id)->cloud.points, updated.cloud.points) << "and stored with it";
  for (const MapObject& o : far) {
    ASSERT_EQ(reread->objects.find(o.id)->cloud.points, o.cloud.points) << "object " << o.id.value << " kept its cloud";
  }
}

TEST(LiveMap, AMapWhoseCloudsCannotBeReadRefusesFramesAndPointCloudsButAnswersTheRest) {
  const std::string path = tempDb("clouds-damaged.db");
  std::shared_ptr<storage::MapStore> store = openStore(path);
  ASSERT_TRUE(storeChairMap(store, 2));
  {
    auto db = storage::Database::open(path);
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE(db->exec("UPDATE object_clouds SET cloud = x'0500000001'").ok());
  }
  auto stored = store->loadMap("kitchen", 1000, storage::CloudLoading::kLater);
  ASSERT_TRUE(stored.ok()) << stored.status();
  auto map = LiveMap::create("kitchen", MapperConfig{}, LiveMapOptions{8, 1000, 4, ""}, store, std::move(*stored));
  ASSERT_TRUE(map.ok()) << map.status();

  const auto served = (*map)->snapshotWithPointClouds(std::chrono::seconds(60));
  EXPECT_EQ(served->point_clouds.code(), StatusCode::kDataLoss);
  EXPECT_THAT(served->point_clouds.message(), HasSubstr("damaged point cloud blob"));
  EXPECT_THAT(served->point_clouds.message(), HasSubstr("restore the database"));
  EXPECT_EQ(served->objects.size(), 1u) << "queries without clouds are still answered";
  EXPECT_FALSE((*map)->stats().loading_point_clouds);

  Outcomes outcomes;
  ASSERT_TRUE((*map)->submit(outcomes.job(chairFrame(3)), nullptr).ok());
  outcomes.waitFor(1);
  EXPECT_EQ(outcomes.done[0].second.status.code(), StatusCode::kDataLoss);
  EXPECT_FALSE(outcomes.done[0].second.durable);
  EXPECT_EQ((*map)->stats().map_version, 2u) << "nothing was applied or stored";
}

TEST(MapRegistry, CreatesFindsListsAndRemovesMapsByValidatedName) {
  MapRegistry maps(MapperConfig{}, LiveMapOptions{});
  ASSERT_TRUE(maps.create("lab").ok());
  EXPECT_EQ(maps.create("lab").status().code(), StatusCode::kAlreadyExists);
  ASSERT_TRUE(maps.getOrCreateForIngest("kitchen-2").ok());
  EXPECT_EQ(maps.get("attic").status().code(), StatusCode::kNotFound);
  EXPECT_THAT(maps.get("attic").status().message(), HasSubstr("(maps: kitchen-2, lab)"));
  EXPECT_EQ(maps.create("").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(maps.create(std::string(65, 'a')).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(maps.create("a/b").status().code(), StatusCode::kInvalidArgument);
  ASSERT_EQ(maps.list().size(), 2u);
  EXPECT_EQ(maps.list().front()->name(), "kitchen-2");
  ASSERT_TRUE(maps.remove("lab").ok());
  EXPECT_EQ(maps.remove("lab").code(), StatusCode::kNotFound);
  EXPECT_EQ(maps.list().size(), 1u);
}

TEST(MapRegistry, LimitsTheNumberOfMapsAndMayRefuseUnknownMapsOnIngest) {
  MapRegistry maps(MapperConfig{}, LiveMapOptions{}, nullptr, {.max_maps = 2, .create_maps_on_ingest = false});
  ASSERT_TRUE(maps.create("lab").ok());
  const auto unknown = maps.getOrCreateForIngest("labb");
  EXPECT_EQ(unknown.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(unknown.status().message(), HasSubstr("map 'labb' does not exist (maps: lab)"));
  EXPECT_THAT(unknown.status().message(), HasSubstr("semmapctl create-map labb"));
  EXPECT_EQ(maps.getOrCreateForIngest("a/b").status().code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(maps.getOrCreateForIngest("lab").ok());
  ASSERT_TRUE(maps.create("kitchen").ok());
  const auto third = maps.create("attic");
  EXPECT_EQ(third.status().code(), StatusCode::kResourceExhausted);
  EXPECT_THAT(third.status().message(), HasSubstr("server.max_maps"));
  ASSERT_TRUE(maps.remove("kitchen").ok());
  EXPECT_TRUE(maps.create("attic").ok()) << "deleting a map makes room";
  EXPECT_EQ(maps.list().size(), 2u);
}

}  // namespace
}  // namespace semmap::server
