#include "grpc_server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/resource_quota.h>

#include <chrono>
#include <mutex>

namespace semmap::server {

struct GrpcServer::State {
  explicit State(ServiceContext context) : ingest(context), query(context), admin(context) {}
  IngestServiceImpl ingest;
  QueryServiceImpl query;
  MapServiceImpl admin;
  std::unique_ptr<grpc::Server> server;
  std::string address;
  std::once_flag stop_once;
};

namespace {

int millis(double seconds) { return static_cast<int>(seconds * 1000.0); }

std::shared_ptr<grpc::ServerCredentials> credentials(const TlsMaterial* tls) {
  if (!tls) return grpc::InsecureServerCredentials();
  grpc::SslServerCredentialsOptions options(tls->client_ca_pem.empty()
                                                ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                                                : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  options.pem_root_certs = tls->client_ca_pem;
  options.pem_key_cert_pairs.push_back({tls->private_key_pem, tls->cert_chain_pem});
  return grpc::SslServerCredentials(options);
}

}  // namespace

StatusOr<std::unique_ptr<GrpcServer>> GrpcServer::start(ServiceContext context, const TlsMaterial* tls) {
  const ServerConfig& config = context.config;
  auto state = std::make_unique<State>(context);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(config.grpc_address, credentials(tls), &port);
  builder.SetMaxReceiveMessageSize(static_cast<int>(config.max_message_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(config.max_message_bytes));
  // What the transport may buffer; it refuses a message larger than the
  // limit above only once all of it is in (ServerConfig::kDefaultGrpcMemoryMessages).
  grpc::ResourceQuota quota("semmapd");
  quota.Resize(config.grpcMemoryBytes());
  builder.SetResourceQuota(quota);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, millis(config.keepalive_time_s));
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, millis(config.keepalive_timeout_s));
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  // Clients may ping as often as the server does without being dropped.
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, millis(config.keepalive_time_s));
  builder.RegisterService(&state->ingest);
  builder.RegisterService(&state->query);
  builder.RegisterService(&state->admin);
  state->server = builder.BuildAndStart();
  if (!state->server || port == 0) {
    return Status::Unavailable("cannot listen on " + config.grpc_address +
                               " (address in use, or not a local address?); choose another with --grpc ADDR:PORT");
  }
  const std::string host = config.grpc_address.substr(0, config.grpc_address.rfind(':'));
  state->address = host + ":" + std::to_string(port);
  return std::unique_ptr<GrpcServer>(new GrpcServer(std::move(state)));
}

GrpcServer::GrpcServer(std::unique_ptr<State> state) : state_(std::move(state)) {}

GrpcServer::~GrpcServer() { stop(0.0); }

const std::string& GrpcServer::address() const { return state_->address; }

void GrpcServer::setNotServing() {
  if (auto* health = state_->server->GetHealthCheckService()) health->Shutdown();
}

void GrpcServer::stop(double grace_s) {
  std::call_once(state_->stop_once, [&] {
    state_->server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(millis(grace_s)));
    state_->server->Wait();
  });
}

}  // namespace semmap::server
