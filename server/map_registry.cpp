#include "map_registry.h"

#include <spdlog/spdlog.h>

#include <chrono>

namespace semmap::server {

Status validateName(const std::string& name, std::string_view what) {
  const std::string kind(what);
  if (name.empty() || name.size() > kMaxMapNameLength) {
    return Status::InvalidArgument(kind + " name must have 1 to " + std::to_string(kMaxMapNameLength) +
                                   " characters (got " + std::to_string(name.size()) + ")");
  }
  if (name == "." || name == "..") {
    return Status::InvalidArgument(kind + " names '.' and '..' cannot be reached in HTTP paths; choose another name");
  }
  for (char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
                    c == '-' || c == '.';
    if (!ok) {
      return Status::InvalidArgument(kind + " name '" + name + "' may only contain letters, digits, '_', '-', '.'");
    }
  }
  return Status::Ok();
}

Status validateMapName(const std::string& name) { return validateName(name, "map"); }

MapRegistry::MapRegistry(MapperConfig config, LiveMapOptions options, std::shared_ptr<storage::MapStore> store,
                         MapRegistryLimits limits, FleetOptions fleet)
    : config_(std::move(config)),
      options_(std::move(options)),
      store_(std::move(store)),
      limits_(limits),
      fleet_(std::move(fleet)) {}

Status MapRegistry::loadStored() {
  if (!store_) return Status::Ok();
  if (inFleet()) return loadFleet();
  const auto started = std::chrono::steady_clock::now();
  // The clouds, most of a large map's bytes, are read by each map's writer
  // after the server has started: queries are answered meanwhile, and frames
  // read the clouds they reach first.
  SEMMAP_ASSIGN_OR_RETURN(std::vector<storage::StoredMap> stored,
                          store_->loadAll(options_.history_events, storage::CloudLoading::kLater));
  std::size_t objects = 0;
  std::map<std::string, std::shared_ptr<LiveMap>> loaded;
  for (storage::StoredMap& m : stored) {
    const std::string name = m.name;
    objects += m.objects.size();
    SEMMAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveMap> map,
                            LiveMap::create(name, config_, options_, store_, std::move(m)));
    loaded.emplace(name, std::move(map));
  }
  {
    MutexLock lock(mutex_);
    for (auto& [name, map] : loaded) maps_[name] = std::move(map);
  }
  spdlog::info("loaded maps={} objects={} from db={} in {:.0f} ms (their point clouds follow)", loaded.size(), objects,
               store_->location(),
               std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - started).count());
  return Status::Ok();
}

MapRegistry::~MapRegistry() { closeAll(Status::Unavailable("the server is shutting down")); }

StatusOr<std::shared_ptr<LiveMap>> MapRegistry::createLocked(const std::string& name,
                                                             const std::optional<storage::Georeference>& georeference) {
  SEMMAP_RETURN_IF_ERROR(validateMapName(name));
  if (closed_) return Status::Unavailable("the server is shutting down");
  if (maps_.size() >= limits_.max_maps) {
    return Status::ResourceExhausted("cannot create map '" + name + "': the server holds " +
                                     std::to_string(maps_.size()) + " maps, its limit server.max_maps; delete one or "
                                     "raise the limit");
  }
  StatusOr<std::shared_ptr<LiveMap>> map = LiveMap::create(name, config_, options_, store_, std::nullopt, georeference);
  if (!map.ok() && map.status().code() == StatusCode::kAlreadyExists && inFleet()) {
    // Another instance created it just now: this one follows it.
    StatusOr<std::shared_ptr<LiveMap>> follower = openFollower(name);
    if (follower.ok()) maps_.emplace(name, *follower);
    return map.status();
  }
  if (!map.ok()) return map.status();
  maps_.emplace(name, *map);
  spdlog::info("map={} created", name);
  return map;
}

StatusOr<std::shared_ptr<LiveMap>> MapRegistry::create(const std::string& name,
                                                       const std::optional<storage::Georeference>& georeference) {
  MutexLock lock(mutex_);
  if (maps_.contains(name)) return Status::AlreadyExists("map '" + name + "' already exists");
  return createLocked(name, georeference);
}

Status MapRegistry::notFoundLocked(const std::string& name) const {
  std::string known;
  for (const auto& [n, m] : maps_) known += (known.empty() ? "" : ", ") + n;
  return Status::NotFound("map '" + name + "' does not exist (maps: " + (known.empty() ? "none" : known) + ")");
}

StatusOr<std::shared_ptr<LiveMap>> MapRegistry::get(const std::string& name) const {
  MutexLock lock(mutex_);
  auto it = maps_.find(name);
  if (it != maps_.end()) return it->second;
  return notFoundLocked(name);
}

StatusOr<std::shared_ptr<LiveMap>> MapRegistry::getOrCreateForIngest(const std::string& name) {
  MutexLock lock(mutex_);
  auto it = maps_.find(name);
  if (it != maps_.end()) return it->second;
  if (!limits_.create_maps_on_ingest) {
    SEMMAP_RETURN_IF_ERROR(validateMapName(name));
    return Status::NotFound(notFoundLocked(name).message() +
                            "; this server creates maps only on request (server.create_maps_on_ingest = false): "
                            "semmapctl create-map " + name);
  }
  return createLocked(name);
}

Status MapRegistry::remove(const std::string& name) {
  std::shared_ptr<LiveMap> map;
  {
    MutexLock lock(mutex_);
    auto it = maps_.find(name);
    if (it == maps_.end()) return Status::NotFound("map '" + name + "' does not exist");
    if (store_) SEMMAP_RETURN_IF_ERROR(store_->deleteMap(name));
    if (inFleet()) (void)store_->releaseMap(name);  // the name is free for any instance again
    map = std::move(it->second);
    maps_.erase(it);
  }
  map->close(Status::NotFound("map '" + name + "' was deleted"), /*drain=*/false);
  spdlog::info("map={} deleted", name);
  return Status::Ok();
}

StatusOr<std::shared_ptr<LiveMap>> MapRegistry::setGeoreference(
    const std::string& name, const std::optional<storage::Georeference>& georeference) {
  // Under the registry's lock, which remove() holds while it deletes the
  // stored map: a map deleted and created anew under this name meanwhile
  // never gets the old one's change.
  MutexLock lock(mutex_);
  auto it = maps_.find(name);
  if (it == maps_.end()) return notFoundLocked(name);
  SEMMAP_RETURN_IF_ERROR(it->second->setGeoreference(georeference));
  return it->second;
}

std::vector<std::shared_ptr<LiveMap>> MapRegistry::list() const {
  MutexLock lock(mutex_);
  std::vector<std::shared_ptr<LiveMap>> out;
  for (const auto& [n, m] : maps_) out.push_back(m);
  return out;
}

void MapRegistry::closeAll(const Status& reason) {
  std::vector<std::shared_ptr<LiveMap>> maps;
  {
    MutexLock lock(mutex_);
    closed_ = true;
    for (const auto& [n, m] : maps_) maps.push_back(m);
  }
  fleet_wake_.notify_all();
  if (fleet_thread_.joinable() && fleet_thread_.get_id() != std::this_thread::get_id()) fleet_thread_.join();
  for (const auto& m : maps) m->close(reason, /*drain=*/true);
}

}  // namespace semmap::server
