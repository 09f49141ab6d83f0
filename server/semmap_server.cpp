#include "semmap_server.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <limits>
#include <mutex>
#include <optional>
#include <thread>

#include "grpc_server.h"
#include "http_server.h"

namespace semmap::server {

namespace {

QueueFullPolicy queueFullPolicy(const std::string& name) {  // validated by ServerConfig
  if (name == "drop_oldest") return QueueFullPolicy::kDropOldest;
  if (name == "reject") return QueueFullPolicy::kReject;
  return QueueFullPolicy::kBlock;
}

std::size_t frameThreads(const ServerConfig& c) {
  if (c.frame_threads > 0) return c.frame_threads;
  return std::max(1u, std::thread::hardware_concurrency());
}

// Stored subscriptions are v1.StandingQuery messages, checked again on
// load, but not against today's query_limits: lowering a limit must not keep
// a map with an older, larger subscription from loading.
std::function<StatusOr<Relation>(const std::string&)> subscriptionDecoder(const ServerConfig& c) {
  constexpr std::size_t kAny = std::numeric_limits<std::size_t>::max();
  return
      [limits = QueryLimits{kAny, kAny, kAny, kAny}, on = c.on](const std::string& definition) -> StatusOr<Relation> {
        v1::StandingQuery query;
        if (!query.ParseFromString(definition)) return Status::DataLoss("its stored definition cannot be read");
        return relationFromProto(query, limits, on);
      };
}

}  // namespace

struct SemmapServer::State {
  State(const ServerConfig& c, std::shared_ptr<storage::MapStore> db)
      : config(c),
        store(std::move(db)),
        maps(c.mapper,
             LiveMapOptions{c.queue_capacity, c.watch_history_events, c.commit_batch_frames, toToml(c),
                            queueFullPolicy(c.queue_full_policy), c.max_robots_per_map,
                            std::make_shared<PreparePool>(frameThreads(c)), c.max_subscriptions_per_map,
                            subscriptionDecoder(c)},
             store, MapRegistryLimits{c.max_maps, c.create_maps_on_ingest},
             FleetOptions{c.fleet_address, c.fleetMaps(), c.fleet_poll_s}),
        api(maps, config),
        auth(config.auth.tokens),
        routes(api, maps, metrics, auth, [this] { return !streams.stopping(); }) {}

  ServiceContext serviceContext() {
    return {maps, config, streams, store, api, metrics, auth, forwarder ? forwarder.get() : nullptr};
  }

  const ServerConfig config;
  std::shared_ptr<storage::MapStore> store;  // null: memory only
  MapRegistry maps;
  OpenStreams streams;
  Metrics metrics;
  MapApi api;
  Authorizer auth;
  HttpRoutes routes;
  // Frames for maps another fleet member writes go on to it (not with TLS:
  // the members' certificates are not known to each other yet).
  std::unique_ptr<Forwarder> forwarder;
  std::unique_ptr<GrpcServer> grpc;
  std::unique_ptr<HttpServer> http;
  std::string http_address = "off";
  std::once_flag shutdown_once;
};

StatusOr<std::unique_ptr<SemmapServer>> SemmapServer::start(const ServerConfig& config) {
  SEMMAP_RETURN_IF_ERROR(config.validate());
  std::shared_ptr<storage::MapStore> store;
  if (!config.db_path.empty()) {
    storage::StoreOptions options;
    options.change_log_retention = config.change_log_retention;
    options.lease_address = config.fleet_address;
    SEMMAP_ASSIGN_OR_RETURN(std::unique_ptr<storage::MapStore> opened, storage::MapStore::open(config.db_path, options));
    store = std::move(opened);
  } else {
    spdlog::warn("no database (server.db_path is empty): maps live in memory and are lost at exit");
  }
  std::optional<TlsMaterial> tls;
  if (config.tls.enabled()) {
    SEMMAP_ASSIGN_OR_RETURN(tls, loadTls(config.tls));
  }
  auto state = std::make_unique<State>(config, store);
  if (!config.fleet_address.empty() && !config.tls.enabled()) state->forwarder = std::make_unique<Forwarder>();
  SEMMAP_RETURN_IF_ERROR(state->maps.loadStored());
  if (!state->maps.get(config.default_map).ok()) {
    StatusOr<std::shared_ptr<LiveMap>> default_map = state->maps.create(config.default_map);
    // In a fleet another instance may have created it meanwhile: this one follows it.
    const bool created_elsewhere =
        default_map.status().code() == StatusCode::kAlreadyExists && state->maps.get(config.default_map).ok();
    if (!default_map.ok() && !created_elsewhere) return default_map.status();
  }
  SEMMAP_ASSIGN_OR_RETURN(state->grpc, GrpcServer::start(state->serviceContext(), tls ? &*tls : nullptr));
  if (config.http_address != "off") {
    SEMMAP_ASSIGN_OR_RETURN(state->http, HttpServer::start({state->routes, state->streams, state->metrics, state->config,
                                                            tls ? tls->http_context : nullptr}));
    state->http_address = state->http->address();
  }
  return std::unique_ptr<SemmapServer>(new SemmapServer(std::move(state)));
}

SemmapServer::SemmapServer(std::unique_ptr<State> state) : state_(std::move(state)) {}

SemmapServer::~SemmapServer() { shutdown(); }

const std::string& SemmapServer::grpcAddress() const { return state_->grpc->address(); }

const std::string& SemmapServer::httpAddress() const { return state_->http_address; }

void SemmapServer::shutdown() {
  std::call_once(state_->shutdown_once, [this] {
    State& s = *state_;
    const auto started = std::chrono::steady_clock::now();
    s.grpc->setNotServing();
    if (s.http) s.http->stopAccepting();
    s.streams.stopAll();
    if (s.forwarder) s.forwarder->close();  // frames on their way to other writers: UNAVAILABLE
    s.maps.closeAll(Status::Unavailable("semmapd is shutting down"));
    s.grpc->stop(s.config.shutdown_grace_s);
    // Event streams were told to end with the streams above; what is left
    // of the grace period lets them send their last event.
    const double spent = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    if (s.http) s.http->stop(std::max(0.5, s.config.shutdown_grace_s - spent));
    spdlog::info("shutdown complete in {:.0f} ms",
                 std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - started).count());
  });
}

}  // namespace semmap::server
