// A registry in a fleet (map_registry.h, FleetOptions): which maps this
// instance writes, and the follower copies of the others.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>

#include "map_registry.h"
#include "semmap/storage/commit_listener.h"

namespace semmap::server {
namespace {

// Every this many polls a follower reads every map's log, not only those it
// heard of (a notification lost in a reconnection), and looks for maps
// other instances created.
constexpr int kFullCheckEveryPolls = 4;

}  // namespace

bool MapRegistry::mayWrite(const std::string& name) const {
  return fleet_.maps.empty() || std::find(fleet_.maps.begin(), fleet_.maps.end(), name) != fleet_.maps.end();
}

StatusOr<std::shared_ptr<LiveMap>> MapRegistry::openFollower(const std::string& name) {
  SEMMAP_ASSIGN_OR_RETURN(storage::StoredMap stored,
                          store_->loadMap(name, options_.history_events, storage::CloudLoading::kLater));
  SEMMAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveMap> map,
                          LiveMap::createFollower(name, config_, options_, store_, std::move(stored)));
  SEMMAP_ASSIGN_OR_RETURN(const std::optional<std::string> writer, store_->leaseHolder(name));
  map->setWriterAddress(writer.value_or(""));
  return map;
}

StatusOr<std::shared_ptr<LiveMap>> MapRegistry::openStored(const std::string& name) {
  if (mayWrite(name)) {
    SEMMAP_ASSIGN_OR_RETURN(const bool leased, store_->leaseMap(name));
    if (leased) {
      // Read once the lease is held: every commit of the previous writer is in.
      SEMMAP_ASSIGN_OR_RETURN(storage::StoredMap stored,
                              store_->loadMap(name, options_.history_events, storage::CloudLoading::kLater));
      return LiveMap::create(name, config_, options_, store_, std::move(stored));
    }
  }
  return openFollower(name);
}

Status MapRegistry::loadFleet() {
  const auto started = std::chrono::steady_clock::now();
  SEMMAP_ASSIGN_OR_RETURN(const std::vector<std::string> names, store_->mapNames());
  std::map<std::string, std::shared_ptr<LiveMap>> loaded;
  std::size_t written = 0;
  for (const std::string& name : names) {
    SEMMAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveMap> map, openStored(name));
    written += map->isFollower() ? 0 : 1;
    loaded.emplace(name, std::move(map));
  }
  {
    MutexLock lock(mutex_);
    for (auto& [name, map] : loaded) maps_[name] = std::move(map);
  }
  spdlog::info("fleet: this semmapd ({}) writes {} of the {} maps in db={} and follows the others ({:.0f} ms)",
               fleet_.address, written, loaded.size(), store_->location(),
               std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - started).count());
  fleet_thread_ = std::thread([this] { fleetLoop(); });
  return Status::Ok();
}

void MapRegistry::fleetLoop() {
  std::unique_ptr<storage::CommitListener> listener;
  const auto poll = std::chrono::milliseconds(static_cast<long>(fleet_.poll_s * 1000.0));
  for (int polls = 1;; ++polls) {
    std::set<std::string> heard;
    if (!listener) {
      auto opened = storage::CommitListener::open(store_->location());
      if (opened.ok()) {
        listener = std::move(*opened);
      } else if (polls % kFullCheckEveryPolls == 1) {
        spdlog::warn("fleet: cannot listen for commits ({}); following by polling", opened.status().toString());
      }
    }
    if (listener) {
      auto woken = listener->wait(poll);
      if (woken.ok()) {
        heard = std::move(*woken);
      } else {
        spdlog::warn("fleet: listening for commits failed: {}", woken.status().toString());
        listener.reset();
      }
    }
    {
      MutexLock lock(mutex_);
      if (!listener)
        lock.waitFor(fleet_wake_, poll, [&] {
          mutex_.assertHeld();
          return closed_;
        });
      if (closed_) return;
    }
    fleetStep(heard, !listener || polls % kFullCheckEveryPolls == 0);
  }
}

void MapRegistry::fleetStep(const std::set<std::string>& heard, bool full) {
  for (const std::shared_ptr<LiveMap>& map : list()) {
    const std::string& name = map->name();
    if (!map->isFollower()) {
      if (!store_->leases(name)) {
        spdlog::warn("fleet: map={} was taken by another semmapd while this one's database connection was down", name);
        swap(map, openFollower(name), Status::Unavailable("map '" + name + "' is now written by another semmapd"));
      }
      continue;
    }
    if (full || heard.contains(name)) catchUp(map);
    if (mayWrite(name)) {
      StatusOr<bool> taken = store_->leaseMap(name);
      if (taken.ok() && *taken) {
        spdlog::info("fleet: map={} had no writer; this semmapd ({}) writes it now", name, fleet_.address);
        StatusOr<storage::StoredMap> stored =
            store_->loadMap(name, options_.history_events, storage::CloudLoading::kLater);
        StatusOr<std::shared_ptr<LiveMap>> writer =
            stored.ok() ? LiveMap::create(name, config_, options_, store_, std::move(*stored))
                        : StatusOr<std::shared_ptr<LiveMap>>(stored.status());
        if (!writer.ok()) (void)store_->releaseMap(name);  // another instance may manage
        swap(map, std::move(writer),
             Status::Unavailable("map '" + name + "' is now written by this semmapd: watch it again"));
        continue;
      }
    }
    if (full) {
      StatusOr<std::optional<std::string>> writer = store_->leaseHolder(name);
      if (writer.ok()) map->setWriterAddress(writer->value_or(""));
    }
  }
  if (!full) return;
  StatusOr<std::vector<std::string>> names = store_->mapNames();
  if (!names.ok()) return;
  for (const std::string& name : *names) {
    if (get(name).ok()) continue;
    StatusOr<std::shared_ptr<LiveMap>> map = openStored(name);
    if (!map.ok()) {
      spdlog::warn("fleet: cannot serve map={} created by another semmapd: {}", name, map.status().toString());
      continue;
    }
    MutexLock lock(mutex_);
    if (closed_) return;
    if (maps_.emplace(name, *map).second) spdlog::info("fleet: map={} (created by another semmapd) served", name);
  }
}

void MapRegistry::catchUp(const std::shared_ptr<LiveMap>& follower) {
  const std::string& name = follower->name();
  StatusOr<storage::StoredTail> tail =
      store_->loadTail(name, follower->snapshot()->map_version, options_.history_events);
  if (!tail.ok() && tail.status().code() == StatusCode::kNotFound) {
    {
      MutexLock lock(mutex_);
      auto it = maps_.find(name);
      if (it == maps_.end() || it->second != follower) return;
      maps_.erase(it);
    }
    follower->close(Status::NotFound("map '" + name + "' was deleted"), /*drain=*/false);
    spdlog::info("fleet: map={} was deleted by its writer", name);
    return;
  }
  if (!tail.ok()) {
    spdlog::warn("fleet: map={} cannot catch up: {}", name, tail.status().toString());
    return;
  }
  if (tail->gap) {  // fell behind the log's retention: read the whole map again
    swap(follower, openFollower(name), Status::Unavailable("map '" + name + "' was reloaded: watch it again"));
    return;
  }
  const Status followed = follower->follow(std::move(*tail));
  if (!followed.ok()) spdlog::warn("fleet: map={} cannot catch up: {}", name, followed.toString());
}

void MapRegistry::swap(const std::shared_ptr<LiveMap>& map, StatusOr<std::shared_ptr<LiveMap>> next,
                       const Status& why) {
  if (!next.ok()) {
    spdlog::error("fleet: map={}: {}", map->name(), next.status().toString());
    return;
  }
  {
    MutexLock lock(mutex_);
    auto it = maps_.find(map->name());
    if (closed_ || it == maps_.end() || it->second != map) {
      lock.unlock();
      (*next)->close(Status::Unavailable("the server is shutting down"), /*drain=*/false);
      return;
    }
    it->second = *next;
  }
  map->close(why, /*drain=*/false);
}

}  // namespace semmap::server
