// The three gRPC services of semmapd, thin over the engine: decode and
// validate (convert.h), call the LiveMap / queries, encode. All use gRPC's
// callback API, so an open stream holds no thread: frames of one Ingest
// stream are decoded on gRPC's threads and applied by their map's writer;
// Watch streams are woken by the map's event log.
#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <set>

#include "arena_messages.h"
#include "auth.h"
#include "config.h"
#include "convert.h"
#include "event_log.h"
#include "forwarder.h"
#include "map_api.h"
#include "map_registry.h"
#include "metrics.h"
#include "semmap/core/mutex.h"
#include "semmap/v1/ingest.grpc.pb.h"
#include "semmap/v1/maps.grpc.pb.h"
#include "semmap/v1/query.grpc.pb.h"

namespace semmap::server {

// The open streams, so that shutdown can end each with a clear status.
class OpenStreams {
 public:
  void add(std::shared_ptr<Waker> stop);
  void remove(const std::shared_ptr<Waker>& stop);
  // Marks the server as stopping (new streams are refused) and asks every
  // open stream to finish.
  void stopAll();
  bool stopping() const { return stopping_.load(); }

 private:
  std::atomic<bool> stopping_{false};
  Mutex mutex_;
  std::set<std::shared_ptr<Waker>> streams_ SEMMAP_GUARDED_BY(mutex_);
};

// What the services share; owned by the server, outlives the services.
struct ServiceContext {
  MapRegistry& maps;
  const ServerConfig& config;
  OpenStreams& streams;
  std::shared_ptr<storage::MapStore> store;  // null: memory only
  const MapApi& api;
  Metrics& metrics;
  const Authorizer& auth;
  // A fleet member's: sends frames for maps another instance writes on to
  // it; null: they are refused, naming the writer.
  Forwarder* forwarder = nullptr;
};

// Ingest reads its messages as bytes and parses them itself: gRPC drops a
// message it cannot parse and ends the stream as if the client had closed
// it, so the client would never learn what happened to its frames.
class IngestServiceImpl final : public v1::IngestService::WithRawCallbackMethod_Ingest<v1::IngestService::Service> {
 public:
  explicit IngestServiceImpl(ServiceContext context) : context_(context) {}
  grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* Ingest(grpc::CallbackServerContext* call) override;

 private:
  ServiceContext context_;
};

class QueryServiceImpl final : public v1::QueryService::CallbackService {
 public:
  explicit QueryServiceImpl(ServiceContext context);
  grpc::ServerUnaryReactor* ListObjects(grpc::CallbackServerContext* call, const v1::ListObjectsRequest* request,
                                        v1::ListObjectsResponse* response) override;
  grpc::ServerUnaryReactor* GetObject(grpc::CallbackServerContext* call, const v1::GetObjectRequest* request,
                                      v1::Object* response) override;
  grpc::ServerUnaryReactor* Nearest(grpc::CallbackServerContext* call, const v1::NearestRequest* request,
                                    v1::NearestResponse* response) override;
  grpc::ServerUnaryReactor* Near(grpc::CallbackServerContext* call, const v1::NearRequest* request,
                                 v1::PairsResponse* response) override;
  grpc::ServerUnaryReactor* On(grpc::CallbackServerContext* call, const v1::OnRequest* request,
                               v1::PairsResponse* response) override;
  grpc::ServerWriteReactor<v1::ChangeEvent>* Watch(grpc::CallbackServerContext* call,
                                                   const v1::WatchRequest* request) override;
  grpc::ServerUnaryReactor* ListChanges(grpc::CallbackServerContext* call, const v1::ListChangesRequest* request,
                                        v1::ListChangesResponse* response) override;
  grpc::ServerUnaryReactor* CreateSubscription(grpc::CallbackServerContext* call,
                                               const v1::CreateSubscriptionRequest* request,
                                               v1::Subscription* response) override;
  grpc::ServerUnaryReactor* GetSubscription(grpc::CallbackServerContext* call,
                                            const v1::GetSubscriptionRequest* request,
                                            v1::Subscription* response) override;
  grpc::ServerUnaryReactor* ListSubscriptions(grpc::CallbackServerContext* call,
                                              const v1::ListSubscriptionsRequest* request,
                                              v1::ListSubscriptionsResponse* response) override;
  grpc::ServerUnaryReactor* DeleteSubscription(grpc::CallbackServerContext* call,
                                               const v1::DeleteSubscriptionRequest* request,
                                               v1::DeleteSubscriptionResponse* response) override;
  grpc::ServerWriteReactor<v1::SubscriptionEvent>* Subscribe(grpc::CallbackServerContext* call,
                                                             const v1::SubscribeRequest* request) override;

 private:
  ServiceContext context_;
  ArenaMessages<v1::ListObjectsRequest, v1::ListObjectsResponse> list_objects_messages_;
  ArenaMessages<v1::GetObjectRequest, v1::Object> get_object_messages_;
  ArenaMessages<v1::NearestRequest, v1::NearestResponse> nearest_messages_;
  ArenaMessages<v1::NearRequest, v1::PairsResponse> near_messages_;
  ArenaMessages<v1::OnRequest, v1::PairsResponse> on_messages_;
  ArenaMessages<v1::ListChangesRequest, v1::ListChangesResponse> list_changes_messages_;
};

class MapServiceImpl final : public v1::MapService::CallbackService {
 public:
  explicit MapServiceImpl(ServiceContext context) : context_(context) {}
  grpc::ServerUnaryReactor* CreateMap(grpc::CallbackServerContext* call, const v1::CreateMapRequest* request,
                                      v1::MapInfo* response) override;
  grpc::ServerUnaryReactor* ListMaps(grpc::CallbackServerContext* call, const v1::ListMapsRequest* request,
                                     v1::ListMapsResponse* response) override;
  grpc::ServerUnaryReactor* GetMap(grpc::CallbackServerContext* call, const v1::GetMapRequest* request,
                                   v1::MapInfo* response) override;
  grpc::ServerUnaryReactor* DeleteMap(grpc::CallbackServerContext* call, const v1::DeleteMapRequest* request,
                                      v1::DeleteMapResponse* response) override;
  grpc::ServerUnaryReactor* UpdateMap(grpc::CallbackServerContext* call, const v1::UpdateMapRequest* request,
                                      v1::MapInfo* response) override;
  grpc::ServerUnaryReactor* ExportMap(grpc::CallbackServerContext* call, const v1::ExportMapRequest* request,
                                      v1::ExportMapResponse* response) override;
  grpc::ServerWriteReactor<v1::BackupChunk>* BackupDatabase(grpc::CallbackServerContext* call,
                                                            const v1::BackupDatabaseRequest* request) override;

 private:
  ServiceContext context_;
};

}  // namespace semmap::server
