// semmapd's HTTP server (HTTPS with a TLS context): Boost.Beast on its own
// Asio threads, serving
// HttpRoutes (the JSON API and the dashboard) with keep-alive, and
// Server-Sent Event streams of a map's change events. Everything is
// asynchronous: an open event stream holds a socket and a subscription, no
// thread.
#pragma once

#include <memory>
#include <string>

#include "http_routes.h"
#include "services.h"

namespace boost::asio::ssl {
class context;
}  // namespace boost::asio::ssl

namespace semmap::server {

class HttpServer {
 public:
  struct Context {
    const HttpRoutes& routes;
    OpenStreams& streams;  // event streams register here, so shutdown ends them
    Metrics& metrics;
    const ServerConfig& config;
    std::shared_ptr<boost::asio::ssl::context> tls;  // set: HTTPS only (TlsMaterial::http_context)
  };

  // Binds `config.http_address` and serves on `config.http_threads` threads.
  static StatusOr<std::unique_ptr<HttpServer>> start(Context context);
  ~HttpServer();  // stop() if not done

  // "127.0.0.1:8080", with the port actually bound (for port 0).
  const std::string& address() const;
  // Refuses new connections; open ones go on.
  void stopAccepting();
  // Gives event streams until `grace_s` to send their last event (they were
  // told to end through OpenStreams), then stops the threads; connections
  // still open are closed.
  void stop(double grace_s);

 private:
  struct State;
  explicit HttpServer(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

}  // namespace semmap::server
