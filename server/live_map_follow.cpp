// A follower copy of a map (server.fleet_address): what the map's writer,
// another semmapd, commits, applied from the store's change log.
#include <map>
#include <vector>

#include "live_map.h"
#include "stored_events.h"

namespace semmap::server {

Status LiveMap::follow(storage::StoredTail tail) {
  if (!follower_) return Status::FailedPrecondition("map '" + name_ + "' is written here; it follows no other");
  return onWriter([&] {
    writer_.assume();  // onWriter runs it on the writer thread
    applyTail(tail);
    return Status::Ok();
  });
}

void LiveMap::applyTail(storage::StoredTail& tail) {
  const std::shared_ptr<const MapSnapshot> before = snapshot();
  if (tail.counters.map_version <= before->map_version) return;
  auto next = std::make_shared<MapSnapshot>(*before);
  ObjectMap& objects = next->objects;
  if (tail.counters.next_object_id > objects.nextId()) objects.setNextId(tail.counters.next_object_id);
  // By map version, in order: what events_.append takes for each.
  std::map<std::uint64_t, std::pair<std::vector<ChangeEvent>, std::vector<SubscriptionTransition>>> by_version;
  for (storage::StoredChange& c : tail.changes) {
    if (c.map_version <= before->map_version) continue;
    if (c.kind == storage::StoredChange::Kind::kRemoved) {
      objects.erase(c.object_id);
    } else if (c.object) {
      MapObject o = *c.object;  // without its cloud: read from the store when asked for (clouds_in_store)
      if (!objects.replace(o)) objects.restore(std::move(o));
    }
    const std::uint64_t version = c.map_version;
    by_version[version].first.push_back(fromStored(std::move(c)));
  }
  for (storage::StoredTransition& t : tail.transitions) {
    const std::uint64_t version = t.map_version;
    if (version > before->map_version) by_version[version].second.push_back(fromStored(std::move(t)));
  }
  next->map_version = tail.counters.map_version;
  publish(std::move(next), /*clouds_settled=*/false);
  {
    MutexLock lock(stats_mutex_);
    stats_.frames_applied = tail.counters.frames_applied;
    stats_.frames_rejected = tail.counters.frames_rejected;
    stats_.map_version = tail.counters.map_version;
    stats_.last_frame_timestamp_s = tail.counters.last_frame_timestamp_s;
    stats_.last_update_unix_s = tail.counters.last_update_unix_s;
    stats_.robots = std::move(tail.robots);
    stats_.object_count = snapshot()->objects.size();
  }
  for (auto& [version, what] : by_version) events_.append(version, std::move(what.first), std::move(what.second));
}

Status LiveMap::notItsWriter() const {
  const std::string writer = writerAddress();
  return Status::FailedPrecondition(
      "map '" + name_ + "' is written by " +
      (writer.empty() ? std::string("no semmapd at the moment (one takes it shortly)") : "the semmapd at " + writer) +
      ", not this one: send its frames there");
}

std::string LiveMap::writerAddress() const {
  MutexLock lock(writer_address_mutex_);
  return writer_address_;
}

void LiveMap::setWriterAddress(std::string address) {
  MutexLock lock(writer_address_mutex_);
  writer_address_ = std::move(address);
}

}  // namespace semmap::server
