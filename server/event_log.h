// The change events of one map, held in a bounded history so that a watcher
// that reconnects with the last map version it saw resumes without gaps.
//
// Events are appended by the map's single writer, one frame's events at a
// time (they share that frame's map version and are never split). Readers
// and subscribers may be on any thread. Wake-ups run on the writer's thread
// and must not block.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "semmap/core/mutex.h"
#include "semmap/core/object_map.h"
#include "semmap/core/status.h"

namespace semmap::server {

struct ChangeEvent {
  enum class Kind { kCreated, kUpdated, kRemoved };
  Kind kind = Kind::kCreated;
  std::uint64_t map_version = 0;
  ObjectId object_id;
  std::uint64_t object_version = 0;
  // The object after the change (removals: its last state), without its
  // point cloud: events are many and a cloud is the bulk of an object.
  std::shared_ptr<const MapObject> object;
  // The change confirmed the object: it is confirmed now and was new or
  // tentative before. A confirmed-only stream shows it as the creation.
  bool confirms = false;
  std::string robot_id;  // whose frame caused it
  double timestamp_s = 0.0;      // that frame's
  double recorded_unix_s = 0.0;  // server wall clock when it was committed
};

// An object (reference unset) or pair starting (kEnter) or ceasing (kExit)
// to satisfy a subscription, at a frame's map version.
struct SubscriptionTransition {
  enum class Kind { kEnter, kExit };
  Kind kind = Kind::kEnter;
  std::uint64_t subscription = 0;  // its id within the map (names may be reused)
  std::uint64_t map_version = 0;
  ObjectId subject;
  std::optional<ObjectId> reference;
  // Their states at that version (a removal: the last), without clouds.
  std::shared_ptr<const MapObject> subject_state, reference_state;
  std::string robot_id;
  double timestamp_s = 0.0;
  double recorded_unix_s = 0.0;
};

// A callback that can be switched off: the owner disarms it before it goes
// away, and a wake-up in progress finishes first.
class Waker {
 public:
  explicit Waker(std::function<void()> wake) : wake_(std::move(wake)) {}
  void wake();
  void disarm();

 private:
  Mutex mutex_;  // held while wake_ runs
  std::function<void()> wake_ SEMMAP_GUARDED_BY(mutex_);
};

class EventLog {
 public:
  // Holds at least `capacity` events (whole frames are evicted).
  explicit EventLog(std::size_t capacity);

  // Appends one frame's events and the subscription transitions they caused
  // (all with `map_version`, which must exceed every version before) and
  // wakes every subscriber.
  void append(std::uint64_t map_version, std::vector<ChangeEvent> events,
              std::vector<SubscriptionTransition> transitions = {});

  // Events of the versions after `after_version`, oldest first: whole frames,
  // at least one frame and about `max_events` when there are more. An empty
  // result means "nothing yet". OUT_OF_RANGE when events after that version
  // are no longer held, or when the version lies in the future.
  StatusOr<std::vector<ChangeEvent>> readAfter(std::uint64_t after_version, std::size_t max_events) const;

  // Subscription `id`'s transitions of the versions after `after_version`,
  // whole versions, about `max_events` when there are more, and the version
  // they were read through (every transition of `id` up to it is in them:
  // where the next read starts, also when there is none). A version the log
  // has not reached yet is not an error here (the caller checked the
  // client's version against a snapshot, which may be published a moment
  // before its events). OUT_OF_RANGE when a transition of `id` after that
  // version is no longer held (or, for versions before a reload, may not
  // be); NOT_FOUND once the subscription is deleted; the close reason once
  // closed and read to the end.
  struct TransitionsRead {
    std::vector<SubscriptionTransition> transitions;
    std::uint64_t through = 0;
  };
  StatusOr<TransitionsRead> readTransitionsAfter(std::uint64_t id, std::uint64_t after_version,
                                                 std::size_t max_events) const;
  // Subscription `id` was deleted: its readers end, woken now.
  void endSubscription(std::uint64_t id, std::string name);

  std::uint64_t lastVersion() const;
  // Events held now (up to about the capacity: whole frames are evicted).
  std::size_t size() const;

  // Events recorded at or after `unix_s` (server wall clock), whole frames,
  // oldest first, at most about `max_events` (0 = all). OUT_OF_RANGE when
  // events that old may already be gone.
  StatusOr<std::vector<ChangeEvent>> readSince(double unix_s, std::size_t max_events) const;

  // A reloaded map: the events and transitions held in its database
  // (ascending versions, whole frames) and its current version. Versions
  // before the first event count as no longer held. Call before any
  // append().
  void restore(std::vector<ChangeEvent> events, std::vector<SubscriptionTransition> transitions,
               std::uint64_t map_version);

  void subscribe(std::shared_ptr<Waker> waker);
  void unsubscribe(const std::shared_ptr<Waker>& waker);
  // Ends the log (the map was deleted or the server stops): subscribers are
  // woken and readAfter() returns `reason` once every held event was read.
  void close(Status reason);
  Status closedReason() const;

 private:
  const std::size_t capacity_;
  mutable Mutex mutex_;
  // Drops the oldest frames while more than the capacity is held.
  void evict(std::uint64_t keep_version) SEMMAP_REQUIRES(mutex_);
  std::deque<ChangeEvent> events_ SEMMAP_GUARDED_BY(mutex_);  // ascending map_version
  std::deque<SubscriptionTransition> transitions_ SEMMAP_GUARDED_BY(mutex_);  // ascending map_version
  std::map<std::uint64_t, std::string> ended_ SEMMAP_GUARDED_BY(mutex_);      // deleted subscriptions' ids and names
  // Per subscription, the newest version of a transition evicted: resuming
  // before it would miss that transition. Events evicted without a
  // transition of the subscription lose it nothing.
  std::map<std::uint64_t, std::uint64_t> transitions_evicted_through_ SEMMAP_GUARDED_BY(mutex_);
  // What a reloaded map's history did not bring back (transitions included).
  std::uint64_t restored_through_ SEMMAP_GUARDED_BY(mutex_) = 0;
  // Every event of this version and older is gone.
  std::uint64_t evicted_through_ SEMMAP_GUARDED_BY(mutex_) = 0;
  std::uint64_t last_version_ SEMMAP_GUARDED_BY(mutex_) = 0;
  std::vector<std::shared_ptr<Waker>> subscribers_ SEMMAP_GUARDED_BY(mutex_);
  Status closed_ SEMMAP_GUARDED_BY(mutex_);
  bool is_closed_ SEMMAP_GUARDED_BY(mutex_) = false;
};

}  // namespace semmap::server
