// One map as the server serves it: its Mapper driven by a single writer
// thread through a bounded frame queue, an immutable snapshot that queries
// read, the map's change events, and (when the server has a database) its
// durable copy.
//
// Threading: submit(), snapshot(), stats() and close() may be called from
// any thread. Frames are applied one at a time in submission order. The
// writer takes the frames already queued (at most commit_batch_frames),
// applies them, commits them in one transaction, then publishes one snapshot,
// appends their events and answers them: a frame is acknowledged only once
// it is durable, a query never sees half a frame, and a watcher that sees an
// event can query a state at least that new. Readers never wait for the
// pipeline.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>

#include "event_log.h"
#include "prepare_pool.h"
#include "semmap/core/mapper.h"
#include "semmap/core/mutex.h"
#include "semmap/core/standing_query.h"
#include "semmap/storage/map_store.h"

namespace semmap::server {

// What happens to a frame that finds its map's queue full.
enum class QueueFullPolicy {
  kBlock,       // the stream stops being read until there is room (backpressure)
  kDropOldest,  // the oldest waiting frame is answered RESOURCE_EXHAUSTED and the new one queued
  kReject,      // the new frame is answered RESOURCE_EXHAUSTED
};

// A map's standing query (the API's Subscription) as the server keeps it.
struct SubscriptionSpec {
  std::uint64_t id = 0;  // unique within the map: a name may be reused after a delete
  std::string name;
  std::string definition;  // the API's encoding: stored, and compared when it is created again
  Relation relation;
  std::uint64_t created_map_version = 0;
  double created_unix_s = 0.0;
};

// A subscription as a snapshot serves it: what satisfies it at the
// snapshot's version, ascending by (a, b).
struct PublishedSubscription {
  std::shared_ptr<const SubscriptionSpec> spec;
  std::shared_ptr<const std::vector<Transition>> matches;
};
using SubscriptionTable = std::map<std::string, PublishedSubscription>;  // by name

struct LiveMapOptions {
  std::size_t queue_capacity = 16;       // frames waiting to be applied
  std::size_t history_events = 100'000;  // change events held for Watch
  std::size_t commit_batch_frames = 8;   // most frames per transaction
  std::string parameters;                // the configuration, stored with a new map
  QueueFullPolicy queue_full_policy = QueueFullPolicy::kBlock;
  // Robots the map keeps counters for (stored with it); a frame from one
  // more is RESOURCE_EXHAUSTED, so that made-up robot ids cannot grow the
  // map's tables without bound.
  std::size_t max_robots = 1024;
  // Where the frames of a batch are prepared in parallel (Mapper::prepare;
  // the map update then runs frame after frame, in order), shared by the
  // maps of a registry; null: on the writer thread alone.
  std::shared_ptr<PreparePool> prepare_pool;
  // Subscriptions a map keeps at most (each is evaluated after every frame).
  std::size_t max_subscriptions = 1000;  // server.max_subscriptions_per_map
  // Decodes a stored subscription's definition; needed to reload a map
  // that has any.
  std::function<StatusOr<Relation>(const std::string& definition)> decode_subscription;
};

// The state queries read: a consistent copy, never half a frame. Publishing
// one after a batch copies the ObjectMap, which shares the (immutable)
// objects with the writer's map: pointers and the index are copied, clouds
// are not.
struct MapSnapshot {
  ObjectMap objects;
  std::uint64_t map_version = 0;
  // OK when the objects hold their clouds. A map reloaded at start is served
  // before its clouds are read: until then UNAVAILABLE with clouds_in_store
  // set, or why reading them failed.
  Status point_clouds;
  std::shared_ptr<const SubscriptionTable> subscriptions = std::make_shared<const SubscriptionTable>();
  // The writer is still reading the stored clouds: an object without a cloud
  // here has its cloud in the database (LiveMap::storedCloud).
  bool clouds_in_store = false;
};

struct FrameOutcome {
  Status status;          // OK, or why the frame was not applied
  FrameResult result;     // when OK; a refused frame has only map_version (the map's, unchanged)
  double queue_ms = 0.0;  // time waiting in the queue
  double commit_ms = 0.0;  // the transaction it was part of
  bool durable = false;   // committed to the database
};

struct FrameJob {
  Frame frame;
  // Runs on the writer thread once the frame was applied or refused; must
  // not block.
  std::function<void(FrameOutcome)> done;
  // Set when the frame could not be decoded: it is not applied but goes
  // through the queue so that its robot's rejected count is kept in order
  // and stored like every other counter.
  Status refused;
};

struct MapStats {
  std::uint64_t object_count = 0;
  std::uint64_t frames_applied = 0;
  std::uint64_t frames_rejected = 0;
  std::uint64_t map_version = 0;
  double last_frame_timestamp_s = 0.0;
  double last_update_unix_s = 0.0;
  std::size_t queue_depth = 0;
  std::uint64_t frames_dropped = 0;  // refused because the queue was full (since start; not stored)
  std::size_t history_events = 0;    // change events held for Watch (server.watch_history_events)
  std::map<std::string, storage::RobotCounters> robots;  // by robot id
  double view_range_m = 0.0;  // how far the map's frames are used (preprocess.max_range_m)
  bool loading_point_clouds = false;  // reloaded, its clouds still being read (frames read what they reach)
  std::optional<storage::Georeference> georeference;  // unset: a local map
};

class LiveMap {
 public:
  // A new map (stored in `store` first, when there is one), or with `stored`
  // the map as the database holds it. Starts the writer thread. A map stored
  // without its clouds (CloudLoading::kLater) is served at once: its writer
  // reads the clouds in batches while no frame waits, and a frame first reads
  // those of the objects it can reach (Mapper::deferClouds).
  // A new map starts with `georeference` (a stored one with its own).
  static StatusOr<std::shared_ptr<LiveMap>> create(std::string name, const MapperConfig& config,
                                                   const LiveMapOptions& options,
                                                   std::shared_ptr<storage::MapStore> store,
                                                   std::optional<storage::StoredMap> stored = std::nullopt,
                                                   std::optional<storage::Georeference> georeference = std::nullopt);
  // A follower copy (server.fleet_address): the map as `stored` (read with
  // CloudLoading::kLater), kept current by follow() from what the map's
  // writer, another semmapd, commits. Frames are refused with
  // FAILED_PRECONDITION naming the writer; point clouds are read from the
  // database when asked for.
  static StatusOr<std::shared_ptr<LiveMap>> createFollower(std::string name, const MapperConfig& config,
                                                           const LiveMapOptions& options,
                                                           std::shared_ptr<storage::MapStore> store,
                                                           storage::StoredMap stored);
  ~LiveMap();  // close()s with UNAVAILABLE and joins the writer
  LiveMap(const LiveMap&) = delete;
  LiveMap& operator=(const LiveMap&) = delete;

  enum class Admission { kQueued, kParked };
  // Queues the frame. When the queue is full, the policy decides: kBlock
  // parks the job and runs `on_queued` (on the writer thread) once it has
  // moved into the queue, so a stream stops reading until then; kDropOldest
  // queues it and answers the oldest waiting job (from the writer thread);
  // kReject returns RESOURCE_EXHAUSTED. (A parked job that is refused because
  // the map closes gets only `done`.) UNAVAILABLE / NOT_FOUND once the map is
  // closed.
  StatusOr<Admission> submit(FrameJob job, std::function<void()> on_queued);

  std::shared_ptr<const MapSnapshot> snapshot() const;

  bool isFollower() const { return follower_; }
  // A follower's: applies the writer's commits after this copy's version
  // (changes, transitions, counters) and publishes them like a writer's
  // frames; runs on the writer thread.
  Status follow(storage::StoredTail tail);
  // A follower's: where the map's writer answers (host:port; empty: no
  // instance writes it now).
  std::string writerAddress() const;
  void setWriterAddress(std::string address);
  // A follower's answer to a frame: FAILED_PRECONDITION naming the writer.
  Status notItsWriter() const;

  // Subscription `name` of `relation` (encoded as `definition`), stored when
  // the map has a database, followed from the next frame on; the one that
  // exists if it has the same definition, else ALREADY_EXISTS;
  // FAILED_PRECONDITION beyond max_subscriptions. Runs on the writer thread
  // between batches; returns once the snapshot that has it is published.
  StatusOr<PublishedSubscription> addSubscription(std::string name, std::string definition, Relation relation);
  // Deletes it and its transitions; its streams end with NOT_FOUND.
  Status removeSubscription(const std::string& name);
  // The newest snapshot once its point clouds are there (or could not be
  // read), waiting at most `timeout` for the writer to read them.
  std::shared_ptr<const MapSnapshot> snapshotWithPointClouds(std::chrono::milliseconds timeout) const;
  // Object `id`'s cloud as stored with its version `version`, for a
  // point-cloud query on a snapshot with clouds_in_store. UNAVAILABLE if the
  // object has changed since that snapshot (a newer one has its cloud),
  // NOT_FOUND if it is no longer stored.
  StatusOr<EvidenceCloud> storedCloud(ObjectId id, std::uint64_t version) const;
  EventLog& events() { return events_; }
  const std::string& name() const { return name_; }
  const MapperConfig& config() const { return config_; }
  MapStats stats() const;
  // Stores (nullopt: removes) the map's georeference, then serves it. Call
  // it through MapRegistry::setGeoreference (which keeps it from a map
  // deleted meanwhile).
  Status setGeoreference(const std::optional<storage::Georeference>& georeference);

  // Stops taking frames. With `drain`, frames already queued or parked are
  // still applied; otherwise they are answered with `reason`. Watchers end
  // with `reason` once they have read every event. Returns after the writer
  // thread has finished. Idempotent.
  void close(Status reason, bool drain);

 private:
  LiveMap(std::string name, const MapperConfig& config, const LiveMapOptions& options,
          std::shared_ptr<storage::MapStore> store, Mapper mapper);
  struct Queued {
    FrameJob job;
    std::chrono::steady_clock::time_point queued_at;
  };
  struct Parked {
    FrameJob job;
    std::function<void()> on_queued;
  };
  static StatusOr<std::shared_ptr<LiveMap>> make(std::string name, const MapperConfig& config,
                                                 const LiveMapOptions& options,
                                                 std::shared_ptr<storage::MapStore> store,
                                                 std::optional<storage::StoredMap> stored,
                                                 std::optional<storage::Georeference> georeference, bool follower);
  void writerLoop(bool read_clouds_first);
  void applyTail(storage::StoredTail& tail) SEMMAP_REQUIRES(writer_);
  // Runs `task` on the writer thread between batches and waits for it; the
  // close reason if the map closes first.
  Status onWriter(const std::function<Status()>& task);
  // A subscription the writer follows.
  struct LiveSubscription {
    std::shared_ptr<const SubscriptionSpec> spec;
    StandingQuery query;
    std::shared_ptr<const std::vector<Transition>> matches;  // as last published
  };
  // The reloaded map's stored subscriptions, started on its objects, and
  // their transitions for its event log.
  Status restoreSubscriptions(std::vector<storage::StoredSubscription> stored) SEMMAP_REQUIRES(writer_);
  std::shared_ptr<const SubscriptionTable> subscriptionTable() const SEMMAP_REQUIRES(writer_);
  // Publishes the current snapshot again with the current subscriptions.
  void publishSubscriptions() SEMMAP_REQUIRES(writer_);
  // Answers frames that kDropOldest pushed out.
  void answerDropped(std::vector<Queued>& dropped);
  // The next queued frames (at most commit_batch_frames), as one batch.
  struct TakenBatch;
  TakenBatch takeBatch();
  // How far a map reloaded without its clouds has read them.
  struct CloudReading;
  // Reads the next batch of stored clouds into the mapper; true if more
  // follow. After the last (or when `closing`), publishes a snapshot that
  // has them all; if reading fails, one missed, or the map closes first,
  // the map takes no frames and serves no clouds (broken_).
  bool readStoredClouds(CloudReading& reading, bool closing) SEMMAP_REQUIRES(writer_);
  // `clouds_settled`: the stored clouds are read (or will not be).
  void publish(std::shared_ptr<MapSnapshot> snapshot, bool clouds_settled);
  // Prepares, applies, commits (or rolls back) and publishes a batch, then
  // answers its frames.
  void applyBatch(std::vector<Queued>& batch) SEMMAP_REQUIRES(writer_);
  struct BatchChanges;
  // One frame of a batch: refused as it came, by the robot limit or by its
  // preparation, or applied by the mapper.
  StatusOr<FrameResult> applyFrame(const Frame& frame, const Status& refused, StatusOr<PreparedFrame>& prepared)
      SEMMAP_REQUIRES(writer_);
  // The subscriptions' transitions that the frame's changes cause.
  void evaluateSubscriptions(const Frame& frame, const FrameResult& result, const MapSnapshot& before, double now,
                             BatchChanges& changes) SEMMAP_REQUIRES(writer_);
  // The frame's robot counts it, applied or refused, unless it keeps no entry.
  void countForRobot(const Frame& frame, bool applied, double now, BatchChanges& changes) SEMMAP_REQUIRES(writer_);
  // Stores what the batch changed; its duration in commit_ms.
  Status commitBatch(const BatchChanges& changes, double now, double& commit_ms) SEMMAP_REQUIRES(writer_);
  // Serves the batch: a snapshot if objects changed, the stats, the events.
  void publishBatch(BatchChanges& changes, const MapSnapshot& before, double now) SEMMAP_REQUIRES(writer_);
  // Mapper::prepare of every frame of `batch` not refused already, on the
  // prepare pool.
  std::vector<StatusOr<PreparedFrame>> prepareFrames(const std::vector<Queued>& batch) const SEMMAP_REQUIRES(writer_);
  // Mapper::prepare is const and thread-safe: prepareFrames' helpers share
  // the mapper while the writer waits for them.
  const Mapper& mapperForHelpers() const SEMMAP_REQUIRES(writer_) { return mapper_; }
  // Whether frames from `robot` get no counter entry: one robot too many,
  // or an id too long to keep (validation refuses it), so that what clients
  // send cannot grow the table without bound.
  bool robotLimitReachedBy(const std::string& robot) const SEMMAP_REQUIRES(writer_);
  bool keepsNoEntryFor(const std::string& robot) const SEMMAP_REQUIRES(writer_);
  // After a failed commit: the mapper goes back to what the database holds.
  Status rollBackToStored() SEMMAP_REQUIRES(writer_);
  // The counts before a batch (which the store may lag behind), to go back
  // to when its commit fails.
  struct RefusalCounts;
  // A batch whose commit failed: rolled back, then each frame again alone
  // (a batch of several), or refused and counted (one frame, or a map that
  // could not be read back).
  void commitFailed(std::vector<Queued>& batch, const std::vector<FrameOutcome>& outcomes, const Status& committed,
                    double commit_ms, RefusalCounts counted) SEMMAP_REQUIRES(writer_);

  const std::string name_;
  const MapperConfig config_;
  const LiveMapOptions options_;
  const std::shared_ptr<storage::MapStore> store_;  // null: memory only
  // The writer thread's role: what only it touches (create() acts for it
  // before it starts).
  ThreadRole writer_;
  Mapper mapper_ SEMMAP_GUARDED_BY(writer_);
  std::uint64_t frames_rejected_ SEMMAP_GUARDED_BY(writer_) = 0;
  std::map<std::string, storage::RobotCounters> robots_ SEMMAP_GUARDED_BY(writer_);
  std::set<std::string> unstored_robots_ SEMMAP_GUARDED_BY(writer_);  // refusals not in the store yet
  Status broken_ SEMMAP_GUARDED_BY(writer_);                          // set when the database can no longer be trusted
  std::map<std::uint64_t, LiveSubscription> subscriptions_ SEMMAP_GUARDED_BY(writer_);  // by id
  std::uint64_t next_subscription_id_ SEMMAP_GUARDED_BY(writer_) = 1;
  EventLog events_;

  mutable Mutex queue_mutex_;
  std::condition_variable queue_changed_;
  std::deque<Queued> queue_ SEMMAP_GUARDED_BY(queue_mutex_);
  std::deque<Parked> parked_ SEMMAP_GUARDED_BY(queue_mutex_);
  std::vector<Queued> dropped_ SEMMAP_GUARDED_BY(queue_mutex_);  // pushed out by kDropOldest, answered by the writer
  std::deque<std::function<void()>> tasks_ SEMMAP_GUARDED_BY(queue_mutex_);  // onWriter's
  std::uint64_t frames_dropped_ SEMMAP_GUARDED_BY(queue_mutex_) = 0;
  bool closing_ SEMMAP_GUARDED_BY(queue_mutex_) = false;
  bool drain_ SEMMAP_GUARDED_BY(queue_mutex_) = true;
  Status close_reason_ SEMMAP_GUARDED_BY(queue_mutex_);

  mutable Mutex snapshot_mutex_;
  mutable std::condition_variable snapshot_published_;
  // The pointer is guarded; the snapshot is immutable.
  std::shared_ptr<const MapSnapshot> snapshot_ SEMMAP_GUARDED_BY(snapshot_mutex_);
  bool clouds_loading_ SEMMAP_GUARDED_BY(snapshot_mutex_) = false;  // snapshot_ still waits for its clouds

  Mutex georeference_mutex_;  // serializes setGeoreference: the store's and stats_'s stay one
  mutable Mutex stats_mutex_;
  MapStats stats_ SEMMAP_GUARDED_BY(stats_mutex_);

  Mutex close_mutex_;  // serializes close()
  bool follower_ = false;  // set before the writer thread starts
  mutable Mutex writer_address_mutex_;
  std::string writer_address_ SEMMAP_GUARDED_BY(writer_address_mutex_);
  std::thread writer_thread_;
};

}  // namespace semmap::server
