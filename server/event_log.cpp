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

void EventLog::append(std::uint64_t map_version, std::vector<ChangeEvent> events) {
  std::vector<std::shared_ptr<Waker>> to_wake;
  {
    MutexLock lock(mutex_);
    last_version_ = std::max(last_version_, map_version);
    for (ChangeEvent& e : events) {
      e.map_version = map_version;
      events_.push_back(std::move(e));
    }
    // Evict whole frames so that a reader never sees half of one.
    while (events_.size() > capacity_) {
      const std::uint64_t oldest = events_.front().map_version;
      if (oldest == map_version) break;  // never evict the frame just added
      while (!events_.empty() && events_.front().map_version == oldest) events_.pop_front();
      evicted_through_ = oldest;
    }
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

void EventLog::restore(std::vector<ChangeEvent> events, std::uint64_t map_version) {
  MutexLock lock(mutex_);
  events_.assign(std::make_move_iterator(events.begin()), std::make_move_iterator(events.end()));
  last_version_ = map_version;
  evicted_through_ = events_.empty() ? map_version : events_.front().map_version - 1;
  while (events_.size() > capacity_) {  // the newest whole frames that fit
    const std::uint64_t oldest = events_.front().map_version;
    if (oldest == events_.back().map_version) break;
    while (!events_.empty() && events_.front().map_version == oldest) events_.pop_front();
    evicted_through_ = oldest;
  }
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
