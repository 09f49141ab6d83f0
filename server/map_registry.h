// The server's maps by name. Thread-safe; LiveMaps are shared, so a map that
// is deleted while a query holds it stays valid for that query.
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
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

class MapRegistry {
 public:
  // `store` null: maps live in memory only.
  MapRegistry(MapperConfig config, LiveMapOptions options, std::shared_ptr<storage::MapStore> store = nullptr,
              MapRegistryLimits limits = {});
  ~MapRegistry();  // closes every map

  // Serves every map of the database (objects, counters, recent changes);
  // fails, serving nothing, if any of them cannot be read.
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

  const MapperConfig config_;
  const LiveMapOptions options_;
  const std::shared_ptr<storage::MapStore> store_;
  const MapRegistryLimits limits_;
  mutable Mutex mutex_;
  std::map<std::string, std::shared_ptr<LiveMap>> maps_ SEMMAP_GUARDED_BY(mutex_);
  bool closed_ SEMMAP_GUARDED_BY(mutex_) = false;
};

}  // namespace semmap::server
