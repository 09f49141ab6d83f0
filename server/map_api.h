// What semmapd answers, independent of the transport: a request message in,
// a response message (or an error Status) out. The gRPC services and the
// HTTP routes are thin adapters over this one class, so the two APIs give
// the same answers and the same errors.
#pragma once

#include <chrono>
#include <memory>
#include <optional>

#include "config.h"
#include "convert.h"
#include "map_registry.h"
#include "semmap/v1/maps.pb.h"
#include "semmap/v1/query.pb.h"

namespace semmap::server {

// Where a change-event stream (Watch, Server-Sent Events) starts.
struct WatchStart {
  std::shared_ptr<LiveMap> map;
  ObjectFilter filter;
  std::uint64_t after_version = 0;  // events of later versions are sent
};

class MapApi {
 public:
  MapApi(MapRegistry& maps, const ServerConfig& config) : maps_(maps), config_(config) {}

  Status listObjects(const v1::ListObjectsRequest& request, v1::ListObjectsResponse* response) const;
  Status getObject(const v1::GetObjectRequest& request, v1::Object* response) const;
  Status nearest(const v1::NearestRequest& request, v1::NearestResponse* response) const;
  Status near(const v1::NearRequest& request, v1::PairsResponse* response) const;
  Status on(const v1::OnRequest& request, v1::PairsResponse* response) const;
  Status listChanges(const v1::ListChangesRequest& request, v1::ListChangesResponse* response) const;
  // Absent after_map_version: from now on.
  StatusOr<WatchStart> watch(const v1::WatchRequest& request) const;

  Status createMap(const v1::CreateMapRequest& request, v1::MapInfo* response) const;
  Status listMaps(v1::ListMapsResponse* response) const;
  Status getMap(const v1::GetMapRequest& request, v1::MapInfo* response) const;
  Status deleteMap(const v1::DeleteMapRequest& request) const;
  Status exportMap(const v1::ExportMapRequest& request, v1::ExportMapResponse* response) const;

 private:
  // What one query reads: the map, its current snapshot, and how objects
  // are encoded.
  struct View {
    std::shared_ptr<LiveMap> map;
    std::shared_ptr<const MapSnapshot> snapshot;
    Representations what;
    const LabelPolicy& labels() const { return map->config().labels; }
    // Fails only for a point cloud still in the database that cannot be read.
    Status encode(ObjectId id, v1::Object* out) const;
    Status encodePairs(const std::vector<ObjectPair>& pairs, v1::PairsResponse* out) const;
  };
  StatusOr<View> view(const std::string& map_name, const google::protobuf::RepeatedField<int>& representations) const;
  StatusOr<std::shared_ptr<LiveMap>> existingMap(const std::string& name) const;

  MapRegistry& maps_;
  const ServerConfig& config_;
};

}  // namespace semmap::server
