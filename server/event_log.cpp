#include "event_log.h"

#include <algorithm>
#include <limits>

namespace semmap::server {

void Waker::wake() {
  MutexLock lock(mutex_);
  if (wake_) wake_();
}

void Waker::disarm() {
  MutexLock lock(mutex_);
  wake_ = nullptr;
}

EventLog::EventLog(std::size_t capacity) : capacity_(capacity) {}

void EventLog::append(std::uint64_t map_version, std::vector<ChangeEvent> events,
                      std::vector<SubscriptionTransition> transitions) {
  std::vector<std::shared_ptr<Waker>> to_wake;
  {
    MutexLock lock(mutex_);
    last_version_ = std::max(last_version_, map_version);
    for (ChangeEvent& e : events) {
      e.map_version = map_version;
      events_.push_back(std::move(e));
    }
    for (SubscriptionTransition& t : transitions) {
      t.map_version = map_version;
      transitions_.push_back(std::move(t));
    }
    evict(map_version);
    to_wake = subscribers_;
  }
  for (const auto& w : to_wake) w->wake();
}

void EventLog::evict(std::uint64_t keep_version) {
  // Whole frames, so that a reader never sees half of one; a frame's
  // transitions go with its events.
  while (events_.size() > capacity_) {
    const std::uint64_t oldest = events_.front().map_version;
    if (oldest == keep_version) break;
    while (!events_.empty() && events_.front().map_version == oldest) events_.pop_front();
    evicted_through_ = oldest;
  }
  while (!transitions_.empty() && transitions_.front().map_version <= evicted_through_) {
    std::uint64_t& through = transitions_evicted_through_[transitions_.front().subscription];
    through = std::max(through, transitions_.front().map_version);
    transitions_.pop_front();
  }
}

StatusOr<EventLog::TransitionsRead> EventLog::readTransitionsAfter(std::uint64_t id, std::uint64_t after_version,
                                                                   std::size_t max_events) const {
  MutexLock lock(mutex_);
  if (auto ended = ended_.find(id); ended != ended_.end()) {
    return Status::NotFound("subscription '" + ended->second + "' was deleted");
  }
  const auto evicted = transitions_evicted_through_.find(id);
  const std::uint64_t lost_through =
      std::max(restored_through_, evicted == transitions_evicted_through_.end() ? 0 : evicted->second);
  if (after_version < lost_through) {
    return Status::OutOfRange("this subscription's history starts after map version " + std::to_string(lost_through) +
                              "; subscribe again without after_map_version (with inside)");
  }
  auto it = std::partition_point(transitions_.begin(), transitions_.end(),
                                 [&](const SubscriptionTransition& t) { return t.map_version <= after_version; });
  TransitionsRead out;
  out.through = std::max(after_version, last_version_);
  for (; it != transitions_.end(); ++it) {
    if (it->subscription != id) continue;
    if (!out.transitions.empty() && out.transitions.size() >= max_events &&
        it->map_version != out.transitions.back().map_version) {
      out.through = out.transitions.back().map_version;  // cut here: the next read goes on from it
      break;
    }
    out.transitions.push_back(*it);
  }
  if (out.transitions.empty() && is_closed_) return closed_;
  return out;
}

void EventLog::endSubscription(std::uint64_t id, std::string name) {
  std::vector<std::shared_ptr<Waker>> to_wake;
  {
    MutexLock lock(mutex_);
    ended_[id] = std::move(name);
    to_wake = subscribers_;
  }
  for (const auto& w : to_wake) w->wake();
}

StatusOr<std::vector<ChangeEvent>> EventLog::readAfter(std::uint64_t after_version, std::size_t max_events) const {
  MutexLock lock(mutex_);
  if (after_version < evicted_through_) {
    return Status::OutOfRange("the change history starts after map version " + std::to_string(evicted_through_) +
                              "; list the objects again and watch from the current version");
  }
  if (after_version > last_version_) {
    return Status::OutOfRange("map version " + std::to_string(after_version) + " is in the future (the map is at " +
                              std::to_string(last_version_) + "; was it recreated?): list the objects again");
  }
  auto it = std::partition_point(events_.begin(), events_.end(),
                                 [&](const ChangeEvent& e) { return e.map_version <= after_version; });
  std::vector<ChangeEvent> out;
  while (it != events_.end()) {
    const std::uint64_t version = it->map_version;
    if (!out.empty() && out.size() >= max_events) break;
    for (; it != events_.end() && it->map_version == version; ++it) out.push_back(*it);
  }
  if (out.empty() && is_closed_) return closed_;
  return out;
}

void EventLog::restore(std::vector<ChangeEvent> events, std::vector<SubscriptionTransition> transitions,
                       std::uint64_t map_version) {
  MutexLock lock(mutex_);
  events_.assign(std::make_move_iterator(events.begin()), std::make_move_iterator(events.end()));
  transitions_.assign(std::make_move_iterator(transitions.begin()), std::make_move_iterator(transitions.end()));
  last_version_ = map_version;
  evicted_through_ = events_.empty() ? map_version : events_.front().map_version - 1;
  evict(events_.empty() ? map_version : events_.back().map_version);  // the newest whole frames that fit
  restored_through_ = evicted_through_;
}

StatusOr<std::vector<ChangeEvent>> EventLog::readSince(double unix_s, std::size_t max_events) const {
  std::uint64_t after_version = 0;
  {
    MutexLock lock(mutex_);
    // Frames are committed one after the other, so recorded times ascend.
    auto it = std::partition_point(events_.begin(), events_.end(),
                                   [&](const ChangeEvent& e) { return e.recorded_unix_s < unix_s; });
    if (it == events_.begin() && evicted_through_ > 0) {
      return Status::OutOfRange("the change history no longer reaches back to that time (it starts after map "
                                "version " + std::to_string(evicted_through_) + ")");
    }
    after_version = it == events_.end() ? last_version_ : it->map_version - 1;
  }
  return readAfter(after_version, max_events ? max_events : std::numeric_limits<std::size_t>::max());
}

std::size_t EventLog::size() const {
  MutexLock lock(mutex_);
  return events_.size();
}

std::uint64_t EventLog::lastVersion() const {
  MutexLock lock(mutex_);
  return last_version_;
}

void EventLog::subscribe(std::shared_ptr<Waker> waker) {
  MutexLock lock(mutex_);
  subscribers_.push_back(std::move(waker));
}

void EventLog::unsubscribe(const std::shared_ptr<Waker>& waker) {
  MutexLock lock(mutex_);
  std::erase(subscribers_, waker);
}

void EventLog::close(Status reason) {
  std::vector<std::shared_ptr<Waker>> to_wake;
  {
    MutexLock lock(mutex_);
    if (is_closed_) return;
    is_closed_ = true;
    closed_ = std::move(reason);
    to_wake = subscribers_;
  }
  for (const auto& w : to_wake) w->wake();
}

Status EventLog::closedReason() const {
  MutexLock lock(mutex_);
  return closed_;
}

}  // namespace semmap::server
