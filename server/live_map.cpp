#include "live_map.h"

#include <spdlog/spdlog.h>

#include <cmath>
#include <future>
#include <map>
#include <optional>
#include <set>
#include <string_view>
#include <thread>

#include "stored_events.h"

namespace semmap::server {
namespace {

using Clock = std::chrono::steady_clock;

// Clouds read per batch when a reloaded map reads them after it started
// serving: a few MB, so that a close is noticed within milliseconds and
// other maps' commits go between batches.
constexpr std::size_t kCloudBatchObjects = 256;

double msSince(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

double unixNowS() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

std::shared_ptr<const MapObject> withoutCloud(const MapObject& o) {
  auto copy = std::make_shared<MapObject>(o);
  copy->cloud = EvidenceCloud{};
  return copy;
}

storage::StoredChange toStored(const ChangeEvent& e) {
  storage::StoredChange c;
  c.kind = e.kind == ChangeEvent::Kind::kCreated   ? storage::StoredChange::Kind::kCreated
           : e.kind == ChangeEvent::Kind::kUpdated ? storage::StoredChange::Kind::kUpdated
                                                   : storage::StoredChange::Kind::kRemoved;
  c.map_version = e.map_version;
  c.object_id = e.object_id;
  c.object_version = e.object_version;
  c.robot_id = e.robot_id;
  c.timestamp_s = e.timestamp_s;
  c.recorded_unix_s = e.recorded_unix_s;
  if (e.object) c.object = *e.object;
  c.confirms = e.confirms;
  return c;
}

// step() on `frame` of map `map`, or INTERNAL if it throws: PCL and the
// standard library may (bad_alloc), and one frame must not take the server
// down.
template <typename Step>
auto guarded(const std::string& map, const Frame& frame, Step&& step) -> decltype(step()) {
  try {
    return step();
  } catch (const std::exception& e) {
    spdlog::error("map={} robot={} seq={}: the pipeline threw: {}", map, frame.robot_id, frame.sequence, e.what());
    return Status::Internal("frame " + std::to_string(frame.sequence) + ": the pipeline failed: " + e.what());
  }
}

storage::StoredTransition toStored(const SubscriptionTransition& t) {
  storage::StoredTransition out;
  out.kind = t.kind == SubscriptionTransition::Kind::kEnter ? storage::StoredTransition::Kind::kEnter
                                                            : storage::StoredTransition::Kind::kExit;
  out.subscription = t.subscription;
  out.map_version = t.map_version;
  out.subject_id = t.subject;
  out.reference_id = t.reference;
  if (t.subject_state) out.subject = *t.subject_state;
  if (t.reference_state) out.reference = *t.reference_state;
  out.robot_id = t.robot_id;
  out.timestamp_s = t.timestamp_s;
  out.recorded_unix_s = t.recorded_unix_s;
  return out;
}

// The stats of a map as stored.
MapStats storedStats(const storage::StoredMap& stored) {
  const storage::MapCounters& c = stored.counters;
  MapStats stats;
  stats.frames_applied = c.frames_applied;
  stats.frames_rejected = c.frames_rejected;
  stats.map_version = c.map_version;
  stats.last_frame_timestamp_s = c.last_frame_timestamp_s;
  stats.last_update_unix_s = c.last_update_unix_s;
  stats.robots = stored.robots;
  stats.georeference = stored.georeference;
  return stats;
}

// What a map serves before its writer applies a frame.
std::shared_ptr<MapSnapshot> firstSnapshot(const std::string& name, const Mapper& mapper, bool clouds_deferred) {
  auto snapshot = std::make_shared<MapSnapshot>();
  snapshot->objects = mapper.objects();
  snapshot->map_version = mapper.mapVersion();
  snapshot->clouds_in_store = clouds_deferred;
  if (clouds_deferred) {
    snapshot->point_clouds =
        Status::Unavailable("map '" + name +
                            "' is still reading its point clouds from the database (semmapd has just started); "
                            "every other representation is served already: retry in a few seconds");
  }
  return snapshot;
}

}  // namespace

ChangeEvent fromStored(storage::StoredChange c) {
  ChangeEvent e;
  e.kind = c.kind == storage::StoredChange::Kind::kCreated   ? ChangeEvent::Kind::kCreated
           : c.kind == storage::StoredChange::Kind::kUpdated ? ChangeEvent::Kind::kUpdated
                                                             : ChangeEvent::Kind::kRemoved;
  e.map_version = c.map_version;
  e.object_id = c.object_id;
  e.object_version = c.object_version;
  e.robot_id = std::move(c.robot_id);
  e.timestamp_s = c.timestamp_s;
  e.recorded_unix_s = c.recorded_unix_s;
  if (c.object) e.object = std::make_shared<const MapObject>(std::move(*c.object));
  e.confirms = c.confirms;
  return e;
}

SubscriptionTransition fromStored(storage::StoredTransition t) {
  SubscriptionTransition out;
  out.kind = t.kind == storage::StoredTransition::Kind::kEnter ? SubscriptionTransition::Kind::kEnter
                                                               : SubscriptionTransition::Kind::kExit;
  out.subscription = t.subscription;
  out.map_version = t.map_version;
  out.subject = t.subject_id;
  out.reference = t.reference_id;
  if (t.subject) out.subject_state = std::make_shared<const MapObject>(std::move(*t.subject));
  if (t.reference) out.reference_state = std::make_shared<const MapObject>(std::move(*t.reference));
  out.robot_id = std::move(t.robot_id);
  out.timestamp_s = t.timestamp_s;
  out.recorded_unix_s = t.recorded_unix_s;
  return out;
}

StatusOr<std::shared_ptr<LiveMap>> LiveMap::create(std::string name, const MapperConfig& config,
                                                   const LiveMapOptions& options,
                                                   std::shared_ptr<storage::MapStore> store,
                                                   std::optional<storage::StoredMap> stored,
                                                   std::optional<storage::Georeference> georeference) {
  return make(std::move(name), config, options, std::move(store), std::move(stored), std::move(georeference), false);
}

StatusOr<std::shared_ptr<LiveMap>> LiveMap::createFollower(std::string name, const MapperConfig& config,
                                                           const LiveMapOptions& options,
                                                           std::shared_ptr<storage::MapStore> store,
                                                           storage::StoredMap stored) {
  if (!store || !stored.clouds_deferred) {
    return Status::InvalidArgument("a follower needs its store and the map read without clouds");
  }
  return make(std::move(name), config, options, std::move(store), std::move(stored), std::nullopt, true);
}

StatusOr<std::shared_ptr<LiveMap>> LiveMap::make(std::string name, const MapperConfig& config,
                                                 const LiveMapOptions& options,
                                                 std::shared_ptr<storage::MapStore> store,
                                                 std::optional<storage::StoredMap> stored,
                                                 std::optional<storage::Georeference> georeference, bool follower) {
  if (options.queue_capacity == 0) return Status::InvalidArgument("queue capacity must be at least 1");
  if (options.commit_batch_frames == 0) return Status::InvalidArgument("commit batch must be at least 1 frame");
  std::optional<Mapper> mapper;
  MapStats stats;
  std::vector<ChangeEvent> history;
  std::vector<SubscriptionTransition> transitions;
  std::vector<storage::StoredSubscription> subscriptions;
  const bool clouds_deferred = stored && stored->clouds_deferred;
  if (clouds_deferred && !store) return Status::InvalidArgument("a map stored without clouds needs its store");
  if (stored) {
    const storage::MapCounters& c = stored->counters;
    SEMMAP_ASSIGN_OR_RETURN(Mapper restored, Mapper::restore(config, std::move(stored->objects), c.map_version,
                                                             c.frames_applied, std::move(stored->walls)));
    if (clouds_deferred && !follower) {
      // Frames go on meanwhile: each first reads the clouds it can reach.
      restored.deferClouds([store, map_name = name](const std::vector<ObjectId>& ids) {
        return store->loadCloudsOf(map_name, ids);
      });
    }
    mapper.emplace(std::move(restored));
    stats = storedStats(*stored);
    for (storage::StoredChange& change : stored->changes) history.push_back(fromStored(std::move(change)));
    for (storage::StoredTransition& t : stored->transitions) transitions.push_back(fromStored(std::move(t)));
    subscriptions = std::move(stored->subscriptions);
  } else {
    SEMMAP_ASSIGN_OR_RETURN(Mapper fresh, Mapper::create(config));
    mapper.emplace(std::move(fresh));
    if (georeference) SEMMAP_RETURN_IF_ERROR(georeference->validate());
    if (store) SEMMAP_RETURN_IF_ERROR(store->createMap(name, options.parameters, unixNowS(), georeference));
    stats.georeference = georeference;
  }
  std::shared_ptr<LiveMap> map(new LiveMap(std::move(name), config, options, std::move(store), std::move(*mapper)));
  map->writer_.assume();  // its thread starts below
  map->follower_ = follower;
  stats.object_count = map->mapper_.objects().size();
  stats.view_range_m = config.preprocess.max_range_m;
  {
    // No other thread knows the map yet; the locks are for the analysis.
    MutexLock stats_lock(map->stats_mutex_);
    map->stats_ = stats;
  }
  map->frames_rejected_ = stats.frames_rejected;
  map->robots_ = stats.robots;
  SEMMAP_RETURN_IF_ERROR(map->restoreSubscriptions(std::move(subscriptions)));
  {
    MutexLock snapshot_lock(map->snapshot_mutex_);
    map->clouds_loading_ = clouds_deferred && !follower;  // a follower reads each cloud when asked for it
    auto first = firstSnapshot(map->name_, map->mapper_, clouds_deferred);
    if (follower) first->point_clouds = Status::Ok();
    first->subscriptions = map->subscriptionTable();
    map->snapshot_ = std::move(first);
  }
  map->events_.restore(std::move(history), std::move(transitions), map->mapper_.mapVersion());
  map->writer_thread_ =
      std::thread([raw = map.get(), read_clouds = clouds_deferred && !follower] { raw->writerLoop(read_clouds); });
  return map;
}

LiveMap::LiveMap(std::string name, const MapperConfig& config, const LiveMapOptions& options,
                 std::shared_ptr<storage::MapStore> store, Mapper mapper)
    : name_(std::move(name)),
      config_(config),
      options_(options),
      store_(std::move(store)),
      mapper_(std::move(mapper)),
      events_(options.history_events) {}

LiveMap::~LiveMap() { close(Status::Unavailable("map '" + name_ + "' is closing"), /*drain=*/false); }

StatusOr<LiveMap::Admission> LiveMap::submit(FrameJob job, std::function<void()> on_queued) {
  if (follower_) return notItsWriter();
  MutexLock lock(queue_mutex_);
  if (closing_) return close_reason_;
  if (queue_.size() < options_.queue_capacity) {
    queue_.push_back({std::move(job), Clock::now()});
    queue_changed_.notify_one();
    return Admission::kQueued;
  }
  switch (options_.queue_full_policy) {
    case QueueFullPolicy::kBlock:
      parked_.push_back({std::move(job), std::move(on_queued)});
      return Admission::kParked;
    case QueueFullPolicy::kReject:
      ++frames_dropped_;
      return Status::ResourceExhausted(
          "frame " + std::to_string(job.frame.sequence) + " refused: map '" + name_ + "' has " +
          std::to_string(queue_.size()) + " frames waiting (server.queue_capacity) and server.queue_full_policy is "
          "reject; send fewer frames per second or raise the capacity");
    case QueueFullPolicy::kDropOldest:
      // Answered by the writer: the caller may hold locks its `done` takes.
      ++frames_dropped_;
      dropped_.push_back(std::move(queue_.front()));
      queue_.pop_front();
      queue_.push_back({std::move(job), Clock::now()});
      queue_changed_.notify_one();
      return Admission::kQueued;
  }
  return Status::Internal("unknown queue policy");
}

std::shared_ptr<const MapSnapshot> LiveMap::snapshot() const {
  MutexLock lock(snapshot_mutex_);
  return snapshot_;
}

StatusOr<EvidenceCloud> LiveMap::storedCloud(ObjectId id, std::uint64_t version) const {
  if (!store_) return Status::Internal("map '" + name_ + "' keeps no database to read clouds from");
  SEMMAP_ASSIGN_OR_RETURN(std::optional<storage::MapStore::VersionedCloud> stored, store_->loadCloudOf(name_, id));
  if (!stored) {
    return Status::NotFound("object " + std::to_string(id.value) + " of map '" + name_ + "' is no longer stored");
  }
  if (stored->object_version != version) {
    return Status::Unavailable("object " + std::to_string(id.value) + " of map '" + name_ +
                               "' changed while its point cloud was read; retry");
  }
  return std::move(stored->cloud);
}

std::shared_ptr<const MapSnapshot> LiveMap::snapshotWithPointClouds(std::chrono::milliseconds timeout) const {
  MutexLock lock(snapshot_mutex_);
  lock.waitFor(snapshot_published_, timeout, [&] {
    snapshot_mutex_.assertHeld();
    return !clouds_loading_;
  });
  return snapshot_;
}

void LiveMap::publish(std::shared_ptr<MapSnapshot> snapshot, bool clouds_settled) {
  {
    MutexLock lock(snapshot_mutex_);
    snapshot_ = std::move(snapshot);
    if (clouds_settled) clouds_loading_ = false;
  }
  snapshot_published_.notify_all();
}

struct LiveMap::CloudReading {
  std::chrono::steady_clock::time_point started;
  ObjectId after{0};  // the last object of the batches read
  std::size_t objects = 0, points = 0;
};

struct LiveMap::TakenBatch {
  std::vector<Queued> frames;
  std::vector<std::function<void()>> now_queued;  // parked frames moved into the freed slots: their streams read on
  std::optional<Status> refusal;                  // closing without draining: the frames' answer
  bool drained = false;                           // closing, and nothing is left: the writer ends
};

struct LiveMap::RefusalCounts {
  std::uint64_t frames_rejected = 0;
  // The robots the batch counted, as they were (nullopt: no entry yet).
  std::map<std::string, std::optional<storage::RobotCounters>> robots;
};

bool LiveMap::readStoredClouds(CloudReading& reading, bool closing) {
  Status failed;
  if (!closing) {
    StatusOr<storage::MapStore::CloudBatch> batch = store_->loadCloudBatch(name_, reading.after, kCloudBatchObjects);
    if (batch.ok()) {
      // An object a frame has read meanwhile keeps its cloud (attachCloud
      // refuses): the frame may have changed it since.
      for (auto& [id, cloud] : *batch) {
        const std::size_t points = cloud.size();
        if (mapper_.attachCloud(id, std::move(cloud))) {
          ++reading.objects;
          reading.points += points;
        }
      }
      if (batch->size() == kCloudBatchObjects) {
        reading.after = batch->back().first;
        return true;
      }
    } else {
      failed = batch.status();
    }
  }
  auto published = std::make_shared<MapSnapshot>();
  published->objects = mapper_.objects();
  published->map_version = mapper_.mapVersion();
  published->subscriptions = snapshot()->subscriptions;
  if (closing) {
    broken_ = Status::Unavailable("map '" + name_ + "' closed before it had read its point clouds");
  } else if (failed.ok() && mapper_.cloudsAwaited() == 0) {
    spdlog::info("map={} point clouds loaded objects={} points={} in {:.0f} ms", name_, reading.objects,
                 reading.points, msSince(reading.started));
  } else {
    const Status cause =
        failed.ok() ? Status::DataLoss(std::to_string(mapper_.cloudsAwaited()) + " objects have no stored cloud")
                    : failed;
    broken_ = Status(cause.code(), "map '" + name_ + "' takes no frames and serves no point clouds: reading its "
                                   "point clouds failed (" + cause.message() + "); restore the database from a "
                                   "backup (docs/OPERATIONS.md, Backup and restore), then restart semmapd");
    spdlog::error("{}", broken_.message());
  }
  published->point_clouds = broken_;
  publish(std::move(published), /*clouds_settled=*/true);
  return false;
}

Status LiveMap::setGeoreference(const std::optional<storage::Georeference>& georeference) {
  if (georeference) SEMMAP_RETURN_IF_ERROR(georeference->validate());
  MutexLock lock(georeference_mutex_);
  if (store_) SEMMAP_RETURN_IF_ERROR(store_->setGeoreference(name_, georeference));
  MutexLock stats_lock(stats_mutex_);
  stats_.georeference = georeference;
  return Status::Ok();
}

MapStats LiveMap::stats() const {
  MapStats s;
  {
    MutexLock lock(stats_mutex_);
    s = stats_;
  }
  {
    MutexLock lock(snapshot_mutex_);
    s.loading_point_clouds = clouds_loading_;
  }
  MutexLock lock(queue_mutex_);
  s.queue_depth = queue_.size() + parked_.size();
  s.frames_dropped = frames_dropped_;
  s.history_events = events_.size();
  return s;
}

void LiveMap::writerLoop(bool read_clouds_first) {
  writer_.assume();
  std::optional<CloudReading> reading;
  if (read_clouds_first) reading.emplace(CloudReading{Clock::now()});
  bool clouds_turn = false;  // a batch of frames was applied: a batch of clouds comes next
  for (;;) {
    std::vector<Queued> dropped;
    std::deque<std::function<void()>> tasks;
    bool frames_waiting = false, closing = false;
    {
      MutexLock lock(queue_mutex_);
      lock.wait(queue_changed_, [&] {
        queue_mutex_.assertHeld();
        return reading || !queue_.empty() || !dropped_.empty() || !tasks_.empty() || closing_;
      });
      dropped.swap(dropped_);
      tasks.swap(tasks_);
      frames_waiting = !queue_.empty();
      closing = closing_;
    }
    answerDropped(dropped);
    for (auto& task : tasks) task();
    // The stored clouds are read a batch at a time while no frame waits, and
    // after every batch of frames while frames keep coming (so that a busy
    // map still gets them all): a frame reads the clouds it reaches itself,
    // so it need not wait for all.
    if (reading && (!frames_waiting || clouds_turn)) {
      if (!readStoredClouds(*reading, closing)) reading.reset();
      clouds_turn = false;
      continue;
    }
    clouds_turn = reading.has_value();
    TakenBatch taken = takeBatch();
    if (taken.drained) return;
    for (auto& f : taken.now_queued) f();
    if (taken.refusal) {
      for (Queued& q : taken.frames) q.job.done(FrameOutcome{*taken.refusal, {}, msSince(q.queued_at), 0.0, false});
    } else if (!taken.frames.empty()) {
      applyBatch(taken.frames);
    }
  }
}

void LiveMap::answerDropped(std::vector<Queued>& dropped) {
  for (Queued& q : dropped) {
    q.job.done(FrameOutcome{
        Status::ResourceExhausted("frame " + std::to_string(q.job.frame.sequence) + " dropped unapplied: map '" +
                                  name_ + "' was full and server.queue_full_policy is drop_oldest"),
        {},
        msSince(q.queued_at),
        0.0,
        false});
  }
}

LiveMap::TakenBatch LiveMap::takeBatch() {
  TakenBatch taken;
  MutexLock lock(queue_mutex_);
  if (queue_.empty()) {
    taken.drained = closing_ && dropped_.empty() && tasks_.empty();
    return taken;
  }
  // What is already queued goes into one transaction.
  while (!queue_.empty() && taken.frames.size() < options_.commit_batch_frames) {
    taken.frames.push_back(std::move(queue_.front()));
    queue_.pop_front();
  }
  if (closing_ && !drain_) taken.refusal = close_reason_;
  // Slots are free: the oldest parked frames move in, and their streams may
  // read again.
  while (!parked_.empty() && queue_.size() < options_.queue_capacity) {
    queue_.push_back({std::move(parked_.front().job), Clock::now()});
    if (parked_.front().on_queued) taken.now_queued.push_back(std::move(parked_.front().on_queued));
    parked_.pop_front();
  }
  return taken;
}

// What applying a batch's frames gathered for its commit and publication.
struct LiveMap::BatchChanges {
  // The latest state of every object the batch touched, for the events of
  // later frames (a removal's last state) and for the commit.
  std::map<ObjectId, std::shared_ptr<const MapObject>> latest;
  std::vector<std::pair<std::uint64_t, std::vector<ChangeEvent>>> frame_events;  // by map version
  std::map<std::uint64_t, std::vector<SubscriptionTransition>> frame_transitions;  // by map version
  std::set<std::uint64_t> subscriptions_changed;                                   // ids with transitions
  std::set<ObjectId> upserted, removed;
  RefusalCounts before;     // its keys are the robots the batch counted
  std::size_t applied = 0;  // frames
  double last_applied_timestamp_s = 0.0;

  // The events of a frame the mapper applied; `before` is the state the
  // batch started from.
  void addFrame(const Frame& frame, const FrameResult& result, const ObjectMap& objects, const MapSnapshot& before,
                double now);
  // Object `id` as the last frame applied left it (removed: its last state),
  // without its cloud; null if it never existed.
  std::shared_ptr<const MapObject> stateOf(ObjectId id, const ObjectMap& objects, const MapSnapshot& before) const;
};

std::shared_ptr<const MapObject> LiveMap::BatchChanges::stateOf(ObjectId id, const ObjectMap& objects,
                                                                const MapSnapshot& before) const {
  if (auto it = latest.find(id); it != latest.end()) return it->second;  // changed by this batch
  if (const MapObject* o = objects.find(id)) return withoutCloud(*o);
  if (const MapObject* o = before.objects.find(id)) return withoutCloud(*o);
  return nullptr;
}

void LiveMap::BatchChanges::addFrame(const Frame& frame, const FrameResult& result, const ObjectMap& objects,
                                     const MapSnapshot& before, double now) {
  const ChangeSet& changes = result.changes;
  if (changes.empty()) return;
  std::vector<ChangeEvent> events;
  auto add = [&](ChangeEvent::Kind kind, const ObjectChange& c, std::shared_ptr<const MapObject> state) {
    ChangeEvent e;
    e.kind = kind;
    e.map_version = result.map_version;
    e.object_id = c.id;
    e.object_version = c.version;
    e.object = std::move(state);
    e.robot_id = frame.robot_id;
    e.timestamp_s = frame.timestamp_s;
    e.recorded_unix_s = now;
    events.push_back(std::move(e));
  };
  for (const auto* list : {&changes.created, &changes.updated}) {
    for (const ObjectChange& c : *list) {
      auto state = withoutCloud(*objects.find(c.id));
      const auto earlier = latest.find(c.id);
      const MapObject* previous = earlier != latest.end() ? earlier->second.get() : before.objects.find(c.id);
      latest[c.id] = state;
      upserted.insert(c.id);
      add(list == &changes.created ? ChangeEvent::Kind::kCreated : ChangeEvent::Kind::kUpdated, c, state);
      events.back().confirms = state->belief.confirmed() && !(previous && previous->belief.confirmed());
    }
  }
  for (const ObjectChange& c : changes.removed) {
    std::shared_ptr<const MapObject> last;
    if (auto it = latest.find(c.id); it != latest.end()) {
      last = it->second;
    } else if (const MapObject* o = before.objects.find(c.id)) {
      last = withoutCloud(*o);
    }
    upserted.erase(c.id);
    removed.insert(c.id);
    add(ChangeEvent::Kind::kRemoved, c, std::move(last));
  }
  frame_events.emplace_back(result.map_version, std::move(events));
}

void LiveMap::applyBatch(std::vector<Queued>& batch) {
  if (!broken_.ok()) {
    for (Queued& q : batch) q.job.done(FrameOutcome{broken_, {}, msSince(q.queued_at), 0.0, false});
    return;
  }
  std::vector<StatusOr<PreparedFrame>> prepared = prepareFrames(batch);
  const std::shared_ptr<const MapSnapshot> before = snapshot();
  const double now = unixNowS();
  std::vector<FrameOutcome> outcomes(batch.size());
  BatchChanges changes;
  changes.before.frames_rejected = frames_rejected_;
  for (std::size_t i = 0; i < batch.size(); ++i) {
    const Frame& frame = batch[i].job.frame;
    FrameOutcome& outcome = outcomes[i];
    outcome.queue_ms = msSince(batch[i].queued_at);
    StatusOr<FrameResult> applied = applyFrame(frame, batch[i].job.refused, prepared[i]);
    countForRobot(frame, applied.ok(), now, changes);
    if (!applied.ok()) {
      outcome.status = applied.status();
      outcome.result.map_version = mapper_.mapVersion();  // unchanged by it
      ++frames_rejected_;
      spdlog::debug("map={} robot={} seq={} rejected: {}", name_,
                    robots_.count(frame.robot_id) ? std::string_view(frame.robot_id) : std::string_view("(not kept)"),
                    frame.sequence, applied.status().toString());
      continue;
    }
    outcome.result = std::move(*applied);
    ++changes.applied;
    changes.last_applied_timestamp_s = frame.timestamp_s;
    changes.addFrame(frame, outcome.result, mapper_.objects(), *before, now);
    evaluateSubscriptions(frame, outcome.result, *before, now, changes);
  }
  if (store_) {
    double commit_ms = 0.0;
    const Status committed = commitBatch(changes, now, commit_ms);
    if (!committed.ok()) return commitFailed(batch, outcomes, committed, commit_ms, std::move(changes.before));
    for (FrameOutcome& o : outcomes) {
      o.commit_ms = commit_ms;
      o.durable = true;
    }
  }
  publishBatch(changes, *before, now);
  for (std::size_t i = 0; i < batch.size(); ++i) batch[i].job.done(std::move(outcomes[i]));
}

StatusOr<FrameResult> LiveMap::applyFrame(const Frame& frame, const Status& refused,
                                          StatusOr<PreparedFrame>& prepared) {
  if (!refused.ok()) return refused;
  if (robotLimitReachedBy(frame.robot_id)) {
    return Status::ResourceExhausted("frame " + std::to_string(frame.sequence) + ": map '" + name_ +
                                     "' already keeps " + std::to_string(robots_.size()) +
                                     " robots, its limit server.max_robots_per_map; frames from a new robot "
                                     "are not taken");
  }
  if (!prepared.ok()) return prepared.status();
  return guarded(name_, frame, [&] {
    writer_.assume();  // called right here
    return mapper_.apply(frame, std::move(*prepared));
  });
}

void LiveMap::countForRobot(const Frame& frame, bool applied, double now, BatchChanges& changes) {
  if (keepsNoEntryFor(frame.robot_id)) return;  // never applied
  const auto known = robots_.find(frame.robot_id);
  changes.before.robots.try_emplace(
      frame.robot_id, known != robots_.end() ? std::optional<storage::RobotCounters>(known->second) : std::nullopt);
  storage::RobotCounters& robot = robots_[frame.robot_id];
  if (!applied) {
    ++robot.frames_rejected;
    return;
  }
  ++robot.frames_applied;
  robot.last_frame_timestamp_s = frame.timestamp_s;
  robot.last_t_map_camera.resize(16);
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) robot.last_t_map_camera[static_cast<std::size_t>(4 * r + c)] = frame.T_map_camera(r, c);
  }
  robot.horizontal_fov_rad = 2.0 * std::atan(0.5 * frame.intrinsics.width / frame.intrinsics.fx);
  robot.last_frame_unix_s = now;
}

Status LiveMap::commitBatch(const BatchChanges& changes, double now, double& commit_ms) {
  const auto started = Clock::now();
  const ObjectMap& objects = mapper_.objects();
  storage::MapCommit commit;
  commit.counters = {mapper_.mapVersion(),
                     mapper_.framesApplied(),
                     frames_rejected_,
                     objects.nextId(),
                     changes.applied ? changes.last_applied_timestamp_s : stats().last_frame_timestamp_s,
                     changes.applied ? now : stats().last_update_unix_s};
  for (ObjectId id : changes.upserted) commit.upserts.push_back(objects.find(id));
  commit.removed.assign(changes.removed.begin(), changes.removed.end());
  for (const auto& [version, events] : changes.frame_events) {
    for (const ChangeEvent& e : events) commit.changes.push_back(toStored(e));
  }
  for (const auto& [version, transitions] : changes.frame_transitions) {
    for (const SubscriptionTransition& t : transitions) commit.transitions.push_back(toStored(t));
  }
  std::set<std::string> robots = unstored_robots_;
  for (const auto& [robot, counters] : changes.before.robots) robots.insert(robot);
  robots.insert(unstored_robots_.begin(), unstored_robots_.end());
  for (const std::string& robot : robots) commit.robots[robot] = robots_.at(robot);
  if (changes.applied && mapper_.config().walls.enabled) commit.walls = &mapper_.walls().remembered();
  const Status committed = store_->commit(name_, commit);
  commit_ms = msSince(started);
  if (committed.ok()) unstored_robots_.clear();
  return committed;
}

void LiveMap::publishBatch(BatchChanges& changes, const MapSnapshot& before, double now) {
  const ObjectMap& objects = mapper_.objects();
  if (!changes.frame_events.empty()) {
    auto next = std::make_shared<MapSnapshot>();
    next->objects = objects;
    next->map_version = mapper_.mapVersion();
    next->point_clouds = before.point_clouds;  // until the stored clouds are read, or could not be
    next->clouds_in_store = before.clouds_in_store;
    for (std::uint64_t id : changes.subscriptions_changed) {
      LiveSubscription& sub = subscriptions_.at(id);
      sub.matches = std::make_shared<const std::vector<Transition>>(sub.query.matches());
    }
    next->subscriptions = changes.subscriptions_changed.empty() ? before.subscriptions : subscriptionTable();
    publish(std::move(next), /*clouds_settled=*/false);
  }
  {
    MutexLock lock(stats_mutex_);
    stats_.frames_applied = mapper_.framesApplied();
    stats_.frames_rejected = frames_rejected_;
    stats_.robots = robots_;
    stats_.object_count = objects.size();
    stats_.map_version = mapper_.mapVersion();
    if (changes.applied) {
      stats_.last_frame_timestamp_s = changes.last_applied_timestamp_s;
      stats_.last_update_unix_s = now;
    }
  }
  for (auto& [version, events] : changes.frame_events) {
    auto transitions = changes.frame_transitions.extract(version);
    events_.append(version, std::move(events),
                   transitions ? std::move(transitions.mapped()) : std::vector<SubscriptionTransition>{});
  }
}

void LiveMap::commitFailed(std::vector<Queued>& batch, const std::vector<FrameOutcome>& outcomes,
                           const Status& committed, double commit_ms, RefusalCounts counted) {
  spdlog::error("map={}: commit of {} frames failed: {}", name_, batch.size(), committed.toString());
  Status rolled_back = rollBackToStored();
  // The counts as they were before the batch: the store's lag behind the
  // refusals since the last commit that succeeded.
  frames_rejected_ = counted.frames_rejected;
  for (auto& [robot, counters] : counted.robots) {
    if (counters) {
      robots_[robot] = std::move(*counters);
    } else {
      robots_.erase(robot);
    }
  }
  if (!rolled_back.ok()) {
    broken_ = Status::Unavailable("map '" + name_ + "' stopped taking frames: its database failed (" +
                                  committed.message() + ") and could not be read back (" + rolled_back.message() +
                                  "); restart semmapd");
    spdlog::critical("{}", broken_.message());
  } else if (batch.size() > 1) {
    // What failed may be one frame's (or a passing fault): it must not
    // refuse the others, so each is applied and committed again alone.
    spdlog::warn("map={}: committing the {} frames one at a time", name_, batch.size());
    for (Queued& q : batch) {
      std::vector<Queued> one;
      one.push_back(std::move(q));
      applyBatch(one);
    }
    return;
  }
  const Status refused(committed.code(), "frame not applied: the map could not be stored: " + committed.message());
  // Stored with the next commit that succeeds.
  frames_rejected_ += batch.size();
  for (const Queued& q : batch) {
    const std::string& robot = q.job.frame.robot_id;
    if (keepsNoEntryFor(robot)) continue;
    ++robots_[robot].frames_rejected;
    unstored_robots_.insert(robot);
  }
  {
    MutexLock lock(stats_mutex_);
    stats_.frames_rejected = frames_rejected_;
    stats_.robots = robots_;
  }
  for (std::size_t i = 0; i < batch.size(); ++i) {
    const Status& own = outcomes[i].status;
    batch[i].job.done(FrameOutcome{own.ok() ? refused : own, {}, outcomes[i].queue_ms, commit_ms, false});
  }
}

namespace {

}  // namespace

std::vector<StatusOr<PreparedFrame>> LiveMap::prepareFrames(const std::vector<Queued>& batch) const {
  std::vector<StatusOr<PreparedFrame>> prepared(batch.size(), Status::Internal("not prepared"));
  const Mapper& mapper = mapperForHelpers();
  const auto prepare = [&](std::size_t i) {
    const Frame& frame = batch[i].job.frame;
    if (batch[i].job.refused.ok()) prepared[i] = guarded(name_, frame, [&] { return mapper.prepare(frame); });
  };
  if (options_.prepare_pool) {
    options_.prepare_pool->forEach(batch.size(), prepare, "map=" + name_);
  } else {
    for (std::size_t i = 0; i < batch.size(); ++i) prepare(i);
  }
  return prepared;
}

bool LiveMap::robotLimitReachedBy(const std::string& robot) const {
  return robots_.count(robot) == 0 && robots_.size() >= options_.max_robots;
}

bool LiveMap::keepsNoEntryFor(const std::string& robot) const {
  return robotLimitReachedBy(robot) ||
         (robots_.count(robot) == 0 && robot.size() > mapper_.config().limits.max_label_length);
}

Status LiveMap::rollBackToStored() {
  SEMMAP_ASSIGN_OR_RETURN(storage::StoredMap stored, store_->loadMap(name_, 0));
  const storage::MapCounters& c = stored.counters;
  SEMMAP_ASSIGN_OR_RETURN(Mapper restored, Mapper::restore(config_, std::move(stored.objects), c.map_version,
                                                           c.frames_applied, std::move(stored.walls)));
  mapper_ = std::move(restored);
  // Back to what the last published snapshot (the stored state) satisfies.
  PairGeometry geometry;
  for (auto& [id, sub] : subscriptions_) sub.query.start(mapper_.objects(), &geometry);
  return Status::Ok();
}

void LiveMap::close(Status reason, bool drain) {
  MutexLock close_lock(close_mutex_);
  std::deque<Parked> refused;
  std::vector<std::function<void()>> now_queued;
  {
    MutexLock lock(queue_mutex_);
    if (!closing_) {
      closing_ = true;
      drain_ = drain;
      close_reason_ = reason;
      if (drain) {
        // Parked frames were accepted from their streams' point of view.
        for (Parked& p : parked_) {
          queue_.push_back({std::move(p.job), Clock::now()});
          if (p.on_queued) now_queued.push_back(std::move(p.on_queued));
        }
        parked_.clear();
      } else {
        refused.swap(parked_);
      }
      queue_changed_.notify_all();
    }
  }
  for (auto& f : now_queued) f();
  for (Parked& p : refused) p.job.done(FrameOutcome{reason, {}, 0.0, 0.0, false});
  if (writer_thread_.joinable()) writer_thread_.join();
  events_.close(std::move(reason));
}

Status LiveMap::onWriter(const std::function<Status()>& task) {
  std::promise<Status> done;
  std::future<Status> result = done.get_future();
  {
    MutexLock lock(queue_mutex_);
    if (closing_) return close_reason_;
    // The writer runs every task it was given before it ends: `task` and
    // `done` outlive it, the caller waits below. A task that throws
    // (bad_alloc) fails its call, not the writer.
    tasks_.push_back([&] {
      Status result;
      try {
        result = task();
      } catch (const std::exception& e) {
        result = Status::Internal(std::string("map '") + name_ + "': " + e.what());
      }
      done.set_value(std::move(result));
    });
    queue_changed_.notify_one();
  }
  return result.get();
}

Status LiveMap::restoreSubscriptions(std::vector<storage::StoredSubscription> stored) {
  PairGeometry geometry;
  for (storage::StoredSubscription& s : stored) {
    const auto context = [&](const Status& status) {
      return status.withContext("map '" + name_ + "', stored subscription '" + s.name + "'");
    };
    if (!options_.decode_subscription) return context(Status::Internal("no decoder for stored subscriptions"));
    StatusOr<Relation> relation = options_.decode_subscription(s.definition);
    if (!relation.ok()) return context(relation.status());
    StatusOr<StandingQuery> query = StandingQuery::create(*relation, config_.labels);
    if (!query.ok()) return context(query.status());
    query->start(mapper_.objects());
    auto spec = std::make_shared<const SubscriptionSpec>(SubscriptionSpec{s.id, std::move(s.name),
                                                                          std::move(s.definition), std::move(*relation),
                                                                          s.created_map_version, s.created_unix_s});
    auto matches = std::make_shared<const std::vector<Transition>>(query->matches());
    subscriptions_.emplace(s.id, LiveSubscription{std::move(spec), std::move(*query), std::move(matches)});
    next_subscription_id_ = std::max(next_subscription_id_, s.id + 1);
  }
  return Status::Ok();
}

std::shared_ptr<const SubscriptionTable> LiveMap::subscriptionTable() const {
  auto table = std::make_shared<SubscriptionTable>();
  for (const auto& [id, sub] : subscriptions_)
    table->emplace(sub.spec->name, PublishedSubscription{sub.spec, sub.matches});
  return table;
}

void LiveMap::publishSubscriptions() {
  auto next = std::make_shared<MapSnapshot>(*snapshot());
  next->subscriptions = subscriptionTable();
  publish(std::move(next), /*clouds_settled=*/false);
}

StatusOr<PublishedSubscription> LiveMap::addSubscription(std::string name, std::string definition, Relation relation) {
  PublishedSubscription added;
  const Status status = onWriter([&]() -> Status {
    writer_.assume();  // onWriter runs it on the writer thread
    if (!broken_.ok()) return broken_;  // its objects may not be what is stored
    for (const auto& [id, sub] : subscriptions_) {
      if (sub.spec->name != name) continue;
      if (sub.spec->definition != definition) {
        return Status::AlreadyExists("map '" + name_ + "' has a subscription '" + name +
                                     "' with another query; delete it first or choose another name");
      }
      added = {sub.spec, sub.matches};
      return Status::Ok();
    }
    if (subscriptions_.size() >= options_.max_subscriptions) {
      return Status::FailedPrecondition("map '" + name_ + "' has " + std::to_string(subscriptions_.size()) +
                                        " subscriptions, its limit server.max_subscriptions_per_map; delete some");
    }
    SEMMAP_ASSIGN_OR_RETURN(StandingQuery query, StandingQuery::create(relation, config_.labels));
    auto spec = std::make_shared<const SubscriptionSpec>(SubscriptionSpec{
        next_subscription_id_, name, std::move(definition), std::move(relation), mapper_.mapVersion(), unixNowS()});
    if (store_) {
      SEMMAP_RETURN_IF_ERROR(store_->addSubscription(
          name_, {spec->id, spec->name, spec->definition, spec->created_map_version, spec->created_unix_s}));
    }
    ++next_subscription_id_;
    query.start(mapper_.objects());
    auto matches = std::make_shared<const std::vector<Transition>>(query.matches());
    added = {spec, matches};
    subscriptions_.emplace(spec->id, LiveSubscription{spec, std::move(query), std::move(matches)});
    publishSubscriptions();
    return Status::Ok();
  });
  if (!status.ok()) return status;
  return added;
}

Status LiveMap::removeSubscription(const std::string& name) {
  return onWriter([&]() -> Status {
    writer_.assume();  // onWriter runs it on the writer thread
    auto it = std::find_if(subscriptions_.begin(), subscriptions_.end(),
                           [&](const auto& entry) { return entry.second.spec->name == name; });
    if (it == subscriptions_.end()) return Status::NotFound("map '" + name_ + "' has no subscription '" + name + "'");
    if (store_) SEMMAP_RETURN_IF_ERROR(store_->deleteSubscription(name_, it->first));
    const std::uint64_t id = it->first;
    subscriptions_.erase(it);
    publishSubscriptions();
    events_.endSubscription(id, name);
    return Status::Ok();
  });
}

void LiveMap::evaluateSubscriptions(const Frame& frame, const FrameResult& result, const MapSnapshot& before,
                                    double now, BatchChanges& changes) {
  const ChangeSet& cs = result.changes;
  if (subscriptions_.empty() || cs.empty()) return;
  std::vector<ObjectId> changed;
  for (const auto* list : {&cs.created, &cs.updated, &cs.removed}) {
    for (const ObjectChange& c : *list) changed.push_back(c.id);
  }
  const ObjectMap& objects = mapper_.objects();
  PairGeometry geometry;  // this map state's: the queries often ask about the same pairs
  std::vector<SubscriptionTransition> out;
  for (auto& [id, sub] : subscriptions_) {
    const std::vector<Transition> transitions = sub.query.apply(changed, objects, &geometry);
    if (transitions.empty()) continue;
    changes.subscriptions_changed.insert(id);
    for (const Transition& t : transitions) {
      SubscriptionTransition e;
      e.kind = t.kind == Transition::Kind::kEnter ? SubscriptionTransition::Kind::kEnter
                                                  : SubscriptionTransition::Kind::kExit;
      e.subscription = id;
      e.map_version = result.map_version;
      e.subject = t.a;
      e.reference = t.b;
      e.subject_state = changes.stateOf(t.a, objects, before);
      if (t.b) e.reference_state = changes.stateOf(*t.b, objects, before);
      e.robot_id = frame.robot_id;
      e.timestamp_s = frame.timestamp_s;
      e.recorded_unix_s = now;
      out.push_back(std::move(e));
    }
  }
  if (!out.empty()) changes.frame_transitions[result.map_version] = std::move(out);
}

}  // namespace semmap::server
