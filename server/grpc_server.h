// semmapd's gRPC server: the three semmap services, the standard health
// service (grpc.health.v1) and server reflection, on one listening address.
// SemmapServer owns what the services share and drives the shutdown.
#pragma once

#include <memory>
#include <string>

#include "services.h"
#include "tls.h"

namespace semmap::server {

class GrpcServer {
 public:
  // Binds `context.config.grpc_address` and serves on gRPC's threads, over
  // TLS when `tls` is set.
  static StatusOr<std::unique_ptr<GrpcServer>> start(ServiceContext context, const TlsMaterial* tls);
  ~GrpcServer();  // stop(0) if not done

  // "127.0.0.1:50051", with the port actually bound (for port 0).
  const std::string& address() const;
  // The health service answers NOT_SERVING from now on.
  void setNotServing();
  // Stops; calls still open after `grace_s` are cancelled.
  void stop(double grace_s);

 private:
  struct State;
  explicit GrpcServer(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

}  // namespace semmap::server
