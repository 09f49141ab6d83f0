#include "http_server.h"

#include <spdlog/spdlog.h>

#include <atomic>
#include <boost/asio.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <chrono>
#include <optional>
#include <thread>
#include <vector>

namespace semmap::server {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using TlsStream = beast::ssl_stream<beast::tcp_stream>;

template <typename Stream>
constexpr bool kIsTls = std::is_same_v<Stream, TlsStream>;

// A keep-alive connection that sends nothing for this long is closed.
constexpr std::chrono::seconds kIdleTimeout{60};
// A client that has not completed (or closed) its TLS handshake by then is dropped.
constexpr std::chrono::seconds kTlsHandshakeTimeout{10};
constexpr std::size_t kMaxHeaderBytes = 16 * 1024;

const Status kShuttingDown = Status::Unavailable("semmapd is shutting down; reconnect when it is back");

struct Shared {
  HttpServer::Context context;
  std::atomic<int> event_streams{0};
};

// One map's change events as Server-Sent Events on a connection that has
// left the HTTP session. Runs on the connection's strand; the map's writer
// and the shutdown reach it through Wakers that post to that strand.
template <typename Stream>  // beast::tcp_stream or TlsStream
class EventStream : public std::enable_shared_from_this<EventStream<Stream>> {
 public:
  EventStream(Stream stream, EventStreamRequest request, Shared& shared)
      : stream_(std::move(stream)),
        keepalive_(stream_.get_executor()),
        shared_(shared),
        map_(std::move(request.map)),
        read_(std::move(request.read)),
        next_after_(request.after_version),
        title_(std::move(request.title)),
        first_(std::move(request.first)) {}

  void begin() {
    const std::weak_ptr<EventStream> weak = this->weak_from_this();
    const auto on_strand = [weak](void (EventStream::*action)()) {
      return [weak, action] {
        if (auto self = weak.lock()) net::post(self->stream_.get_executor(), [self, action] { (*self.*action)(); });
      };
    };
    waker_ = std::make_shared<Waker>(on_strand(&EventStream::pump));
    stopper_ = std::make_shared<Waker>(on_strand(&EventStream::stop));
    ++shared_.event_streams;
    shared_.context.metrics.streamOpened("http");
    shared_.context.streams.add(stopper_);
    map_->events().subscribe(waker_);
    if (shared_.context.streams.stopping()) stop_reason_ = kShuttingDown;
    // Browsers reconnect after `retry` ms; the comment makes the headers
    // reach the client at once.
    pending_ =
        "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-cache\r\n"
        "Connection: close\r\nX-Accel-Buffering: no\r\n\r\nretry: 1000\n: " +
        title_ + "\n\n" + first_;
    write();
    watchForHangUp();
    scheduleKeepalive();
  }

 private:
  // Reads (and ignores) whatever the client sends: the read fails when it
  // hangs up, which ends the stream at once instead of at the next write.
  void watchForHangUp() {
    stream_.async_read_some(net::buffer(discard_),
                            [self = this->shared_from_this()](beast::error_code ec, std::size_t) {
                              if (ec) return self->close();
                              self->watchForHangUp();
                            });
  }

  void scheduleKeepalive() {
    keepalive_.expires_after(
        std::chrono::milliseconds(static_cast<long long>(shared_.context.config.sse_keepalive_s * 1000.0)));
    keepalive_.async_wait([self = this->shared_from_this()](beast::error_code ec) {
      if (ec || self->closed_) return;
      if (!self->writing_) {
        self->pending_ = ": keepalive\n\n";
        self->write();
      }
      self->scheduleKeepalive();
    });
  }

  void stop() {
    if (!stop_reason_) stop_reason_ = kShuttingDown;
    pump();
  }

  void pump() {
    if (closed_ || writing_ || ending_) return;
    if (stop_reason_) return end(*stop_reason_);
    std::string out;
    while (out.empty()) {
      const std::uint64_t before = next_after_;
      if (Status read = read_(next_after_, out); !read.ok()) return end(read);
      if (out.empty() && next_after_ == before) return;  // woken again by the next append
    }
    pending_ = std::move(out);
    write();
  }

  // The last event: why the stream ends, as the HTTP API's error body.
  void end(const Status& reason) {
    ending_ = true;
    pending_ = "event: error\ndata: " + errorResponse(reason).body + "\n\n";
    write();
  }

  void write() {
    writing_ = true;
    net::async_write(stream_, net::buffer(pending_),
                     [self = this->shared_from_this()](beast::error_code ec, std::size_t) {
                       self->writing_ = false;
                       if (ec || self->ending_) return self->close();
                       self->pump();
                     });
  }

  void close() {
    if (closed_) return;
    closed_ = true;
    waker_->disarm();
    stopper_->disarm();
    map_->events().unsubscribe(waker_);
    shared_.context.streams.remove(stopper_);
    shared_.context.metrics.streamClosed("http");
    --shared_.event_streams;
    keepalive_.cancel();
    // Over TLS this skips close_notify: the last event has been written, and
    // a client that hung up would not answer it.
    beast::error_code ignored;
    tcp::socket& socket = beast::get_lowest_layer(stream_).socket();
    socket.shutdown(tcp::socket::shutdown_both, ignored);
    socket.close(ignored);
  }

  Stream stream_;
  net::steady_timer keepalive_;
  Shared& shared_;
  std::shared_ptr<LiveMap> map_;
  const decltype(EventStreamRequest::read) read_;
  std::uint64_t next_after_;
  const std::string title_, first_;
  std::shared_ptr<Waker> waker_, stopper_;
  std::string pending_;
  std::array<char, 512> discard_{};
  std::optional<Status> stop_reason_;
  bool writing_ = false;
  bool ending_ = false;
  bool closed_ = false;
};

// One HTTP/1.1 connection (after the TLS handshake, over TLS): request,
// response, and again while the client keeps it alive.
template <typename Stream>  // beast::tcp_stream or TlsStream
class Session : public std::enable_shared_from_this<Session<Stream>> {
 public:
  template <typename... TlsContext>
  Session(tcp::socket socket, Shared& shared, TlsContext&... tls)
      : stream_(std::move(socket), tls...), shared_(shared) {}

  void start() {
    if constexpr (kIsTls<Stream>) {
      beast::get_lowest_layer(stream_).expires_after(kTlsHandshakeTimeout);
      stream_.async_handshake(net::ssl::stream_base::server, [self = this->shared_from_this()](beast::error_code ec) {
        // Plaintext to an HTTPS port, an untrusted
        // client certificate, a scanner: not ours to log loudly.
        if (ec) return spdlog::debug("http: TLS handshake failed: {}", ec.message());
        self->read();
      });
    } else {
      read();
    }
  }

 private:
  void read() {
    parser_.emplace();
    parser_->header_limit(kMaxHeaderBytes);
    parser_->body_limit(shared_.context.config.max_message_bytes);
    beast::get_lowest_layer(stream_).expires_after(kIdleTimeout);
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&Session::onRead, this->shared_from_this()));
  }

  void onRead(beast::error_code ec, std::size_t) {
    if (ec == http::error::end_of_stream || ec == beast::error::timeout || ec == net::error::operation_aborted ||
        ec == net::ssl::error::stream_truncated) {
      return close();
    }
    if (ec == http::error::body_limit || ec == http::error::header_limit) {
      return reply(
          errorResponse(Status::ResourceExhausted(
                            ec == http::error::body_limit
                                ? "the request body is larger than server.max_message_bytes (" +
                                      std::to_string(shared_.context.config.max_message_bytes) + " bytes)"
                                : "the request headers are larger than " + std::to_string(kMaxHeaderBytes) + " bytes"),
                        413),
          false);
    }
    if (ec) {
      if (ec == net::error::eof || ec == net::error::connection_reset) return close();
      return reply(errorResponse(Status::InvalidArgument("malformed HTTP request: " + ec.message())), false);
    }
    http::request<http::string_body> request = parser_->release();
    HttpRequest r;
    r.method = std::string(request.method_string());
    r.target = std::string(request.target());
    r.body = std::move(request.body());
    if (auto it = request.find("Last-Event-ID"); it != request.end()) r.last_event_id = std::string(it->value());
    if (auto it = request.find(http::field::authorization); it != request.end()) {
      r.authorization = std::string(it->value());
    }
    head_ = request.method() == http::verb::head;
    HttpResult result = shared_.context.routes.handle(r);
    if (auto* events = std::get_if<EventStreamRequest>(&result)) {
      shared_.context.metrics.countHttpResponse(200);
      beast::get_lowest_layer(stream_).expires_never();
      auto stream = std::make_shared<EventStream<Stream>>(std::move(stream_), std::move(*events), shared_);
      stream->begin();
      return;
    }
    reply(std::move(std::get<HttpResponse>(result)), request.keep_alive());
  }

  void reply(HttpResponse r, bool keep_alive) {
    const int status = r.status;
    shared_.context.metrics.countHttpResponse(status);
    response_ = {};
    response_.result(static_cast<unsigned>(status));
    response_.version(11);
    response_.set(http::field::server, "semmapd");
    response_.set(http::field::content_type, r.content_type);
    for (const auto& [name, value] : r.headers) response_.set(name, value);
    response_.keep_alive(keep_alive);
    response_.body() = std::move(r.body);
    response_.prepare_payload();
    if (head_) response_.body().clear();  // Content-Length stays that of the GET
    http::async_write(stream_, response_, beast::bind_front_handler(&Session::onWrite, this->shared_from_this()));
  }

  void onWrite(beast::error_code ec, std::size_t) {
    if (ec || !response_.keep_alive()) return close();
    read();
  }

  void close() {
    if constexpr (kIsTls<Stream>) {
      beast::get_lowest_layer(stream_).expires_after(kTlsHandshakeTimeout);
      stream_.async_shutdown([self = this->shared_from_this()](beast::error_code) {});
    } else {
      beast::error_code ignored;
      stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
    }
  }

  Stream stream_;
  Shared& shared_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  http::response<http::string_body> response_;
  bool head_ = false;
};

StatusOr<tcp::endpoint> resolve(const std::string& address) {
  std::string host = address.substr(0, address.rfind(':'));
  const std::string port = address.substr(address.rfind(':') + 1);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
  net::io_context resolver_context;
  tcp::resolver resolver(resolver_context);
  beast::error_code ec;
  const auto results = resolver.resolve(host, port, tcp::resolver::passive | tcp::resolver::numeric_service, ec);
  if (ec || results.empty()) {
    return Status::InvalidArgument("server.http_address: cannot resolve " + address + ": " + ec.message());
  }
  return results.begin()->endpoint();
}

}  // namespace

struct HttpServer::State {
  explicit State(Context context) : shared{context, {}}, acceptor(io) {}
  Shared shared;
  net::io_context io;
  tcp::acceptor acceptor;
  std::vector<std::thread> threads;
  std::string address;
  bool stopped = false;

  void accept() {
    acceptor.async_accept(net::make_strand(io), [this](beast::error_code ec, tcp::socket socket) {
      if (ec == net::error::operation_aborted || !acceptor.is_open()) return;
      if (!ec) {
        if (shared.context.tls) {
          std::make_shared<Session<TlsStream>>(std::move(socket), shared, *shared.context.tls)->start();
        } else {
          std::make_shared<Session<beast::tcp_stream>>(std::move(socket), shared)->start();
        }
      } else {
        spdlog::warn("http: accept failed: {}", ec.message());
      }
      accept();
    });
  }
};

StatusOr<std::unique_ptr<HttpServer>> HttpServer::start(Context context) {
  const std::string& address = context.config.http_address;
  SEMMAP_ASSIGN_OR_RETURN(const tcp::endpoint endpoint, resolve(address));
  auto state = std::make_unique<State>(context);
  beast::error_code ec;
  state->acceptor.open(endpoint.protocol(), ec);
  if (!ec) state->acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) state->acceptor.bind(endpoint, ec);
  if (!ec) state->acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) {
    return Status::Unavailable("cannot listen for HTTP on " + address + " (" + ec.message() +
                               "); choose another with --http ADDR:PORT, or --http off");
  }
  const tcp::endpoint bound = state->acceptor.local_endpoint();
  const std::string host = address.substr(0, address.rfind(':'));
  state->address = host + ":" + std::to_string(bound.port());
  state->accept();
  for (std::size_t i = 0; i < context.config.http_threads; ++i) {
    state->threads.emplace_back([io = &state->io] { io->run(); });
  }
  return std::unique_ptr<HttpServer>(new HttpServer(std::move(state)));
}

HttpServer::HttpServer(std::unique_ptr<State> state) : state_(std::move(state)) {}

HttpServer::~HttpServer() { stop(0.0); }

const std::string& HttpServer::address() const { return state_->address; }

void HttpServer::stopAccepting() {
  net::post(state_->io, [s = state_.get()] {
    beast::error_code ignored;
    s->acceptor.close(ignored);
  });
}

void HttpServer::stop(double grace_s) {
  State& s = *state_;
  if (s.stopped) return;
  s.stopped = true;
  stopAccepting();
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::milliseconds(static_cast<long long>(grace_s * 1000));
  while (s.shared.event_streams > 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  s.io.stop();
  for (std::thread& t : s.threads) t.join();
}

}  // namespace semmap::server
