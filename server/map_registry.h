// The server's maps by name. Thread-safe; LiveMaps are shared, so a map that
// is deleted while a query holds it stays valid for that query.
#pragma once

#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "live_map.h"
#include "semmap/core/mutex.h"

namespace semmap::server {

inline constexpr std::size_t kMaxMapNameLength = 64;

// 1-64 characters of [A-Za-z0-9_.-], not "." or "..": names appear in URLs,
// logs and files.
Status validateMapName(const std::string& name);
// The same rules for other names that appear in HTTP paths; `what` names
// them in the message ("subscription").
Status validateName(const std::string& name, std::string_view what);

struct MapRegistryLimits {
  static constexpr std::size_t kDefaultMaxMaps = 256;  // each map has a writer thread and a queue
  std::size_t max_maps = kDefaultMaxMaps;  // creating more is RESOURCE_EXHAUSTED (stored maps always load)
  bool create_maps_on_ingest = true;       // false: a frame for an unknown map is NOT_FOUND
};

// Several semmapd sharing one PostgreSQL database (server.fleet_address):
// each map is written by the instance that leases it; the others serve a
// follower copy kept current from the store's change log, take a map whose
// writer is gone, and give up one whose lease they lost.
struct FleetOptions {
  static constexpr double kDefaultPollS = 0.5;  // server.fleet_poll_s
  std::string address;                          // this instance's, as the store records its leases; empty: no fleet
  std::vector<std::string> maps;                // the maps it may write; empty: any
  double poll_s = kDefaultPollS;
};

class MapRegistry {
 public:
  // `store` null: maps live in memory only. A fleet needs a store opened
  // with StoreOptions::lease_address = fleet.address.
  MapRegistry(MapperConfig config, LiveMapOptions options, std::shared_ptr<storage::MapStore> store = nullptr,
              MapRegistryLimits limits = {}, FleetOptions fleet = {});
  ~MapRegistry();  // closes every map

  // Serves every map of the database (objects, counters, recent changes);
  // fails, serving nothing, if any of them cannot be read. In a fleet, the
  // maps it can lease (and may write) as their writer, the others as
  // followers; then a thread keeps the fleet's roles current until
  // closeAll().
  Status loadStored();

  // ALREADY_EXISTS if the name is taken.
  StatusOr<std::shared_ptr<LiveMap>> create(const std::string& name,
                                            const std::optional<storage::Georeference>& georeference = std::nullopt);
  // NOT_FOUND naming the existing maps.
  StatusOr<std::shared_ptr<LiveMap>> get(const std::string& name) const;
  // Sets (nullopt: removes) the georeference of the map now called `name`.
  StatusOr<std::shared_ptr<LiveMap>> setGeoreference(const std::string& name,
                                                     const std::optional<storage::Georeference>& georeference);
  // Frames may name a map that does not exist yet: it is created, unless
  // the limits say not to (then NOT_FOUND saying how to create it).
  StatusOr<std::shared_ptr<LiveMap>> getOrCreateForIngest(const std::string& name);
  // Removes the map (from the database too), answers its queued frames and
  // ends its watchers with NOT_FOUND.
  Status remove(const std::string& name);
  std::vector<std::shared_ptr<LiveMap>> list() const;  // ascending by name

  // Server shutdown: stops every map; queued frames are applied first.
  void closeAll(const Status& reason);

 private:
  StatusOr<std::shared_ptr<LiveMap>> createLocked(
      const std::string& name, const std::optional<storage::Georeference>& georeference = std::nullopt)
      SEMMAP_REQUIRES(mutex_);
  Status notFoundLocked(const std::string& name) const SEMMAP_REQUIRES(mutex_);

  // The fleet (map_registry_fleet.cpp).
  Status loadFleet();
  bool inFleet() const { return !fleet_.address.empty(); }
  bool mayWrite(const std::string& name) const;
  // Map `name` as stored: its writer if this instance may write it and
  // leases it, else a follower.
  StatusOr<std::shared_ptr<LiveMap>> openStored(const std::string& name);
  StatusOr<std::shared_ptr<LiveMap>> openFollower(const std::string& name);
  void fleetLoop();
  void fleetStep(const std::set<std::string>& heard, bool full);
  void catchUp(const std::shared_ptr<LiveMap>& follower);
  // Puts `next` in the place of `map` (if it is still there) and closes `map`.
  void swap(const std::shared_ptr<LiveMap>& map, StatusOr<std::shared_ptr<LiveMap>> next, const Status& why);

  const MapperConfig config_;
  const LiveMapOptions options_;
  const std::shared_ptr<storage::MapStore> store_;
  const MapRegistryLimits limits_;
  mutable Mutex mutex_;
  std::map<std::string, std::shared_ptr<LiveMap>> maps_ SEMMAP_GUARDED_BY(mutex_);
  bool closed_ SEMMAP_GUARDED_BY(mutex_) = false;
  const FleetOptions fleet_;
  std::condition_variable fleet_wake_;  // closeAll() ends the fleet thread's wait
  std::thread fleet_thread_;
};

}  // namespace semmap::server
