#include "map_api.h"

#include <cmath>
#include <limits>
#include <optional>

#include "semmap/storage/geojson.h"

namespace semmap::server {

StatusOr<MapApi::View> MapApi::view(
    const std::string& map_name, const google::protobuf::RepeatedField<int>& representations) const {
  SEMMAP_ASSIGN_OR_RETURN(const std::string name, mapNameFromProto(map_name, config_.default_map));
  SEMMAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveMap> live, maps_.get(name));
  SEMMAP_ASSIGN_OR_RETURN(const Representations what, representationsFromProto(representations));
  std::shared_ptr<const MapSnapshot> snapshot = live->snapshot();
  // Clouds not read yet come from the database (encode).
  if (what.cloud && !snapshot->clouds_in_store) SEMMAP_RETURN_IF_ERROR(snapshot->point_clouds);
  return View{std::move(live), std::move(snapshot), what};
}

Status MapApi::View::encode(ObjectId id, v1::Object* out) const {
  const MapObject& o = *snapshot->objects.find(id);
  if (what.cloud && snapshot->clouds_in_store && o.cloud.size() == 0) {
    MapObject with_cloud = o;
    SEMMAP_ASSIGN_OR_RETURN(with_cloud.cloud, map->storedCloud(id, o.version));
    objectToProto(with_cloud, what, map->config().evidence, out);
    return Status::Ok();
  }
  objectToProto(o, what, map->config().evidence, out);
  return Status::Ok();
}

Status MapApi::listObjects(const v1::ListObjectsRequest& request, v1::ListObjectsResponse* response) const {
  SEMMAP_ASSIGN_OR_RETURN(const View v, view(request.map(), request.representations()));
  SEMMAP_ASSIGN_OR_RETURN(const ObjectFilter filter, filterFromProto(request.filter(), "filter", config_.query_limits));
  SEMMAP_ASSIGN_OR_RETURN(const std::vector<ObjectId> ids, findObjects(v.snapshot->objects, v.labels(), filter));
  for (ObjectId id : ids) SEMMAP_RETURN_IF_ERROR(v.encode(id, response->add_objects()));
  response->set_map_version(v.snapshot->map_version);
  return Status::Ok();
}

Status MapApi::getObject(const v1::GetObjectRequest& request, v1::Object* response) const {
  SEMMAP_ASSIGN_OR_RETURN(const View v, view(request.map(), request.representations()));
  if (!v.snapshot->objects.find(ObjectId{request.id()})) {
    return Status::NotFound("object " + std::to_string(request.id()) + " is not in map '" + v.map->name() +
                            "' (at version " + std::to_string(v.snapshot->map_version) +
                            "; it may have been removed)");
  }
  return v.encode(ObjectId{request.id()}, response);
}

Status MapApi::nearest(const v1::NearestRequest& request, v1::NearestResponse* response) const {
  SEMMAP_ASSIGN_OR_RETURN(const View v, view(request.map(), request.representations()));
  SEMMAP_ASSIGN_OR_RETURN(const ObjectFilter filter, filterFromProto(request.filter(), "filter", config_.query_limits));
  if (!std::isfinite(request.point().x()) || !std::isfinite(request.point().y())) {
    return Status::InvalidArgument("nearest: point must be finite");
  }
  SEMMAP_ASSIGN_OR_RETURN(const std::vector<Neighbour> found,
                          nearestObjects(v.snapshot->objects, v.labels(), {request.point().x(), request.point().y()},
                                         request.k(), filter));
  for (const Neighbour& n : found) {
    v1::Neighbour* out = response->add_neighbours();
    SEMMAP_RETURN_IF_ERROR(v.encode(n.id, out->mutable_object()));
    out->set_distance_m(n.distance_m);
  }
  response->set_map_version(v.snapshot->map_version);
  return Status::Ok();
}

Status MapApi::View::encodePairs(const std::vector<ObjectPair>& pairs, v1::PairsResponse* response) const {
  for (const ObjectPair& p : pairs) {
    v1::ObjectPair* out = response->add_pairs();
    SEMMAP_RETURN_IF_ERROR(encode(p.a, out->mutable_subject()));
    SEMMAP_RETURN_IF_ERROR(encode(p.b, out->mutable_reference()));
    out->set_distance_m(p.distance_m);
  }
  response->set_map_version(snapshot->map_version);
  return Status::Ok();
}

Status MapApi::near(const v1::NearRequest& request, v1::PairsResponse* response) const {
  SEMMAP_ASSIGN_OR_RETURN(const View v, view(request.map(), request.representations()));
  SEMMAP_ASSIGN_OR_RETURN(const ObjectFilter subject, filterFromProto(request.subject(), "subject", config_.query_limits));
  SEMMAP_ASSIGN_OR_RETURN(const ObjectFilter reference, filterFromProto(request.reference(), "reference", config_.query_limits));
  SEMMAP_ASSIGN_OR_RETURN(const std::vector<ObjectPair> pairs,
                          nearPairs(v.snapshot->objects, v.labels(), subject, reference, request.within_m()));
  return v.encodePairs(pairs, response);
}

Status MapApi::on(const v1::OnRequest& request, v1::PairsResponse* response) const {
  SEMMAP_ASSIGN_OR_RETURN(const View v, view(request.map(), request.representations()));
  SEMMAP_ASSIGN_OR_RETURN(const ObjectFilter subject, filterFromProto(request.subject(), "subject", config_.query_limits));
  SEMMAP_ASSIGN_OR_RETURN(const ObjectFilter support, filterFromProto(request.support(), "support", config_.query_limits));
  SEMMAP_ASSIGN_OR_RETURN(const std::vector<ObjectPair> pairs,
                          onPairs(v.snapshot->objects, v.labels(), subject, support, config_.on));
  return v.encodePairs(pairs, response);
}

namespace {

// The events up to map version `version` that pass `filter`, in pages that
// end at a version boundary once the filter's limit is reached.
void pageOfChanges(const std::vector<ChangeEvent>& events, std::uint64_t version, const ObjectFilter& filter,
                   const LabelPolicy& labels, v1::ListChangesResponse* response) {
  response->set_map_version(version);
  response->set_resume_after_map_version(version);
  std::optional<std::uint64_t> last_version;  // set once the limit is reached: the page's last version
  for (const ChangeEvent& e : events) {
    if (e.map_version > version) break;  // appended after this answer began
    if (last_version && e.map_version > *last_version) {
      v1::ChangeEvent next;
      if (!streamedChangeToProto(e, filter, labels, &next)) continue;
      response->set_truncated(true);  // a further event passes the filter: the next page has it
      response->set_resume_after_map_version(*last_version);
      return;
    }
    v1::ChangeEvent message;
    if (!streamedChangeToProto(e, filter, labels, &message)) continue;
    *response->add_events() = std::move(message);
    if (filter.limit && !last_version && static_cast<std::size_t>(response->events_size()) >= filter.limit) {
      last_version = e.map_version;
    }
  }
}

}  // namespace

Status MapApi::listChanges(const v1::ListChangesRequest& request, v1::ListChangesResponse* response) const {
  SEMMAP_ASSIGN_OR_RETURN(const View v, view(request.map(), {}));
  SEMMAP_ASSIGN_OR_RETURN(const ObjectFilter filter, filterFromProto(request.filter(), "filter", config_.query_limits));
  const std::uint64_t version = v.map->events().lastVersion();
  std::vector<ChangeEvent> events;
  switch (request.since_case()) {
    case v1::ListChangesRequest::kAfterMapVersion: {
      SEMMAP_ASSIGN_OR_RETURN(events, v.map->events().readAfter(request.after_map_version(),
                                                                std::numeric_limits<std::size_t>::max()));
      break;
    }
    case v1::ListChangesRequest::kAfterUnixS: {
      if (!std::isfinite(request.after_unix_s())) return Status::InvalidArgument("after_unix_s must be finite");
      SEMMAP_ASSIGN_OR_RETURN(events, v.map->events().readSince(request.after_unix_s(), 0));
      break;
    }
    case v1::ListChangesRequest::SINCE_NOT_SET:
      return Status::InvalidArgument("set after_map_version or after_unix_s");
  }
  pageOfChanges(events, version, filter, v.labels(), response);
  return Status::Ok();
}

StatusOr<WatchStart> MapApi::watch(const v1::WatchRequest& request) const {
  SEMMAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveMap> map, existingMap(request.map()));
  SEMMAP_ASSIGN_OR_RETURN(ObjectFilter filter, filterFromProto(request.filter(), "filter", config_.query_limits));
  // The start version is fixed here, before the caller subscribes: nothing
  // appended later can be missed.
  const std::uint64_t after =
      request.has_after_map_version() ? request.after_map_version() : map->events().lastVersion();
  LiveMap* log_owner = map.get();  // the feed holds the map
  auto read = [log_owner, filter = std::move(filter)](std::uint64_t& after, std::size_t max,
                                                      std::vector<v1::ChangeEvent>& out) -> Status {
    SEMMAP_ASSIGN_OR_RETURN(const std::vector<ChangeEvent> events, log_owner->events().readAfter(after, max));
    for (const ChangeEvent& e : events) {
      v1::ChangeEvent message;
      if (streamedChangeToProto(e, filter, log_owner->config().labels, &message)) out.push_back(std::move(message));
      after = e.map_version;
    }
    return Status::Ok();
  };
  return WatchStart{std::move(map), after, {}, std::move(read)};
}

// --- Subscriptions ---

namespace {

// Subscription `name` as `snapshot` serves it.
StatusOr<const PublishedSubscription*> publishedIn(const MapSnapshot& snapshot, const std::string& map,
                                                   const std::string& name) {
  SEMMAP_RETURN_IF_ERROR(validateName(name, "subscription"));
  const auto it = snapshot.subscriptions->find(name);
  if (it == snapshot.subscriptions->end()) {
    return Status::NotFound("map '" + map + "' has no subscription '" + name + "' (create it with CreateSubscription)");
  }
  return &it->second;
}

// A subscription stream says where it stands at least this often, in map
// versions without a transition: a resume point far inside the change
// history (which holds thousands of versions by default).
constexpr std::uint64_t kSyncedEveryVersions = 256;

v1::SubscriptionEvent syncedEvent(const std::string& name, std::uint64_t map_version) {
  v1::SubscriptionEvent synced;
  synced.set_kind(v1::SubscriptionEvent::SYNCED);
  synced.set_map_version(map_version);
  synced.set_subscription(name);
  return synced;
}

// An event of `name` about the pair (or object) `match` of `snapshot`.
v1::SubscriptionEvent insideEvent(const MapSnapshot& snapshot, const std::string& name, const Transition& match) {
  v1::SubscriptionEvent e;
  e.set_kind(v1::SubscriptionEvent::INSIDE);
  e.set_map_version(snapshot.map_version);
  e.set_subscription(name);
  const auto encode = [&](ObjectId id, v1::Object* out) {
    if (const MapObject* o = snapshot.objects.find(id)) objectToProto(*o, Representations{}, EvidenceConfig{}, out);
  };
  encode(match.a, e.mutable_subject());
  if (match.b) encode(*match.b, e.mutable_reference());
  return e;
}

}  // namespace

Status MapApi::createSubscription(const v1::CreateSubscriptionRequest& request, v1::Subscription* response) const {
  SEMMAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveMap> map, existingMap(request.map()));
  const std::string& name = request.subscription().name();
  SEMMAP_RETURN_IF_ERROR(validateName(name, "subscription"));
  SEMMAP_ASSIGN_OR_RETURN(Relation relation,
                          relationFromProto(request.subscription().query(), config_.query_limits, config_.on));
  std::string definition;
  (void)request.subscription().query().SerializeToString(&definition);
  SEMMAP_ASSIGN_OR_RETURN(const PublishedSubscription added,
                          map->addSubscription(name, std::move(definition), std::move(relation)));
  const std::shared_ptr<const MapSnapshot> snapshot = map->snapshot();
  const auto now = snapshot->subscriptions->find(name);
  if (now != snapshot->subscriptions->end() && now->second.spec == added.spec) {
    subscriptionToProto(now->second, snapshot->map_version, response);
  } else {  // deleted again meanwhile
    subscriptionToProto(added, added.spec->created_map_version, response);
  }
  return Status::Ok();
}

Status MapApi::getSubscription(const v1::GetSubscriptionRequest& request, v1::Subscription* response) const {
  SEMMAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveMap> map, existingMap(request.map()));
  const std::shared_ptr<const MapSnapshot> snapshot = map->snapshot();
  SEMMAP_ASSIGN_OR_RETURN(const PublishedSubscription* found, publishedIn(*snapshot, map->name(), request.name()));
  subscriptionToProto(*found, snapshot->map_version, response);
  return Status::Ok();
}

Status MapApi::listSubscriptions(const v1::ListSubscriptionsRequest& request,
                                 v1::ListSubscriptionsResponse* response) const {
  SEMMAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveMap> map, existingMap(request.map()));
  const std::shared_ptr<const MapSnapshot> snapshot = map->snapshot();
  for (const auto& [name, s] : *snapshot->subscriptions) {
    subscriptionToProto(s, snapshot->map_version, response->add_subscriptions());
  }
  return Status::Ok();
}

Status MapApi::deleteSubscription(const v1::DeleteSubscriptionRequest& request) const {
  SEMMAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveMap> map, existingMap(request.map()));
  SEMMAP_RETURN_IF_ERROR(validateName(request.name(), "subscription"));
  return map->removeSubscription(request.name());
}

namespace {

// Whether a stream may resume subscription `spec` after `after` on a map at
// `map_version`.
Status checkResume(const SubscriptionSpec& spec, std::uint64_t after, std::uint64_t map_version, bool inside) {
  if (after > map_version) {
    return Status::OutOfRange("map version " + std::to_string(after) + " is in the future (the map is at " +
                              std::to_string(map_version) +
                              "; was it recreated?): subscribe without "
                              "after_map_version");
  }
  if (after < spec.created_map_version) {
    return Status::OutOfRange("subscription '" + spec.name + "' was created at map version " +
                              std::to_string(spec.created_map_version) + ", after " + std::to_string(after) +
                              ": subscribe without after_map_version (with inside) to get what it matches now");
  }
  if (inside) {
    return Status::InvalidArgument(
        "inside is for a new stream; a resumed one (after_map_version) replays the transitions instead");
  }
  return Status::Ok();
}

// Reads subscription `spec`'s transitions from `map`'s log after the stream's
// position, and says where it stands after every kSyncedEveryVersions quiet
// versions.
decltype(SubscribeStart::read) transitionReader(LiveMap* map, const SubscriptionSpec& spec, std::uint64_t start) {
  return [map, id = spec.id, name = spec.name, last_sent = start](
             std::uint64_t& after, std::size_t max, std::vector<v1::SubscriptionEvent>& out) mutable -> Status {
    SEMMAP_ASSIGN_OR_RETURN(const EventLog::TransitionsRead read, map->events().readTransitionsAfter(id, after, max));
    for (const SubscriptionTransition& t : read.transitions) transitionToProto(t, name, &out.emplace_back());
    after = read.through;
    if (!out.empty()) {
      last_sent = out.back().map_version();
    } else if (after >= last_sent + kSyncedEveryVersions) {
      // A quiet subscription: its subscriber learns how far the stream has
      // come, so that a resume starts from there.
      out.push_back(syncedEvent(name, after));
      last_sent = after;
    }
    return Status::Ok();
  };
}

}  // namespace

StatusOr<SubscribeStart> MapApi::subscribe(const v1::SubscribeRequest& request) const {
  SEMMAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveMap> map, existingMap(request.map()));
  // The snapshot fixes where the stream starts: what satisfies the query at
  // its version, and every transition after it.
  const std::shared_ptr<const MapSnapshot> snapshot = map->snapshot();
  SEMMAP_ASSIGN_OR_RETURN(const PublishedSubscription* found, publishedIn(*snapshot, map->name(), request.name()));
  const SubscriptionSpec& spec = *found->spec;
  SubscribeStart start{map, snapshot->map_version, {}, {}};
  if (request.has_after_map_version()) {
    SEMMAP_RETURN_IF_ERROR(checkResume(spec, request.after_map_version(), snapshot->map_version, request.inside()));
    start.after_version = request.after_map_version();
  } else if (request.inside()) {
    for (const Transition& m : *found->matches) start.first.push_back(insideEvent(*snapshot, spec.name, m));
  }
  start.first.push_back(syncedEvent(spec.name, start.after_version));
  start.read = transitionReader(map.get(), spec, start.after_version);  // the feed holds the map
  return start;
}

// --- Maps ---

StatusOr<std::shared_ptr<LiveMap>> MapApi::existingMap(const std::string& name) const {
  SEMMAP_ASSIGN_OR_RETURN(const std::string resolved, mapNameFromProto(name, config_.default_map));
  return maps_.get(resolved);
}

Status MapApi::createMap(const v1::CreateMapRequest& request, v1::MapInfo* response) const {
  std::optional<storage::Georeference> georeference;
  if (request.has_georeference()) {
    SEMMAP_ASSIGN_OR_RETURN(georeference, georeferenceFromProto(request.georeference(), "georeference"));
  }
  SEMMAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveMap> map, maps_.create(request.name(), georeference));
  mapInfoToProto(map->name(), map->stats(), response);
  return Status::Ok();
}

Status MapApi::updateMap(const v1::UpdateMapRequest& request, v1::MapInfo* response) const {
  if (request.has_georeference() == request.clear_georeference()) {
    return Status::InvalidArgument(request.clear_georeference()
                                       ? "UpdateMap: give a georeference or clear_georeference, not both"
                                       : "UpdateMap: nothing to update (give a georeference, or clear_georeference)");
  }
  std::optional<storage::Georeference> georeference;
  if (request.has_georeference()) {
    SEMMAP_ASSIGN_OR_RETURN(georeference, georeferenceFromProto(request.georeference(), "georeference"));
  }
  SEMMAP_ASSIGN_OR_RETURN(const std::string name, mapNameFromProto(request.name(), config_.default_map));
  SEMMAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveMap> map, maps_.setGeoreference(name, georeference));
  mapInfoToProto(map->name(), map->stats(), response);
  return Status::Ok();
}

Status MapApi::listMaps(v1::ListMapsResponse* response) const {
  for (const auto& map : maps_.list()) mapInfoToProto(map->name(), map->stats(), response->add_maps());
  return Status::Ok();
}

Status MapApi::getMap(const v1::GetMapRequest& request, v1::MapInfo* response) const {
  SEMMAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveMap> map, existingMap(request.name()));
  mapInfoToProto(map->name(), map->stats(), response);
  return Status::Ok();
}

Status MapApi::deleteMap(const v1::DeleteMapRequest& request) const {
  // Elsewhere an empty name means the default map; deleting it takes a name.
  if (request.name().empty()) {
    return Status::InvalidArgument("DeleteMap needs the map's name (to delete the default map, name it: '" +
                                   config_.default_map + "')");
  }
  SEMMAP_RETURN_IF_ERROR(validateMapName(request.name()));
  return maps_.remove(request.name());
}

Status MapApi::exportMap(const v1::ExportMapRequest& request, v1::ExportMapResponse* response) const {
  SEMMAP_ASSIGN_OR_RETURN(std::shared_ptr<LiveMap> map, existingMap(request.name()));
  const std::optional<storage::Georeference> georeference = map->stats().georeference;
  const std::shared_ptr<const MapSnapshot> snapshot = map->snapshot();
  if (georeference && !request.local_frame()) {
    SEMMAP_ASSIGN_OR_RETURN(const storage::GeoTransform wgs84, storage::GeoTransform::create(*georeference));
    SEMMAP_ASSIGN_OR_RETURN(const nlohmann::json geojson,
                            storage::mapToWgs84GeoJson(snapshot->objects, wgs84, request.include_tentative()));
    response->set_geojson(geojson.dump(1));
  } else {
    response->set_geojson(storage::mapToGeoJson(snapshot->objects, request.include_tentative()).dump(1));
  }
  response->set_map_version(snapshot->map_version);
  return Status::Ok();
}

}  // namespace semmap::server
