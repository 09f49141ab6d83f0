// What semmapd answers, independent of the transport: a request message in,
// a response message (or an error Status) out. The gRPC services and the
// HTTP routes are thin adapters over this one class, so the two APIs give
// the same answers and the same errors.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "config.h"
#include "convert.h"
#include "map_registry.h"
#include "semmap/v1/maps.pb.h"
#include "semmap/v1/query.pb.h"

namespace semmap::server {

// Where an event stream (Watch or Subscribe, over gRPC or as Server-Sent
// Events) starts, and how it reads on. The map's event log wakes it.
template <class Message>
struct EventFeed {
  std::shared_ptr<LiveMap> map;
  std::uint64_t after_version = 0;  // the messages of later versions follow `first`
  std::vector<Message> first;       // sent before them (a subscription's INSIDE and SYNCED)
  // Appends the messages of the versions after `after`, whole versions and
  // about `max` of them, and advances `after` past what it read (which may
  // have passed no message); `after` unchanged: nothing new yet. An error
  // ends the stream.
  std::function<Status(std::uint64_t& after, std::size_t max, std::vector<Message>& out)> read;
};
using WatchStart = EventFeed<v1::ChangeEvent>;
using SubscribeStart = EventFeed<v1::SubscriptionEvent>;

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

  Status createSubscription(const v1::CreateSubscriptionRequest& request, v1::Subscription* response) const;
  Status getSubscription(const v1::GetSubscriptionRequest& request, v1::Subscription* response) const;
  Status listSubscriptions(const v1::ListSubscriptionsRequest& request, v1::ListSubscriptionsResponse* response) const;
  Status deleteSubscription(const v1::DeleteSubscriptionRequest& request) const;
  StatusOr<SubscribeStart> subscribe(const v1::SubscribeRequest& request) const;

  Status createMap(const v1::CreateMapRequest& request, v1::MapInfo* response) const;
  Status listMaps(v1::ListMapsResponse* response) const;
  Status getMap(const v1::GetMapRequest& request, v1::MapInfo* response) const;
  Status updateMap(const v1::UpdateMapRequest& request, v1::MapInfo* response) const;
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
