// The C++ client of semmapd: one Client per server connection (a gRPC
// channel), with a method per RPC that returns the reply or the server's
// error as a semmap::Status (same code, same message).
//
// Threading: a Client may be used from several threads at once (gRPC
// channels and stubs are thread-safe). An IngestStream is used by at most
// one sending and one receiving thread.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "semmap/core/status.h"
#include "semmap/v1/ingest.grpc.pb.h"
#include "semmap/v1/maps.grpc.pb.h"
#include "semmap/v1/query.grpc.pb.h"

namespace grpc {
class Channel;
class ClientContext;
}  // namespace grpc

namespace semmap::client {

struct ClientOptions {
  static constexpr const char* kDefaultServer = "127.0.0.1:50051";
  static constexpr double kDefaultTimeoutS = 30.0;  // per unary call
  static constexpr std::size_t kDefaultMaxMessageBytes = 64u << 20;  // as the server's default

  std::string server = kDefaultServer;  // host:port
  std::string map;                      // empty = the server's default map
  double timeout_s = kDefaultTimeoutS;
  std::size_t max_message_bytes = kDefaultMaxMessageBytes;
  std::string token;  // sent as "authorization: Bearer TOKEN" when not empty
  // TLS, for a server with tls.cert_file. Empty root certificates: the
  // system's trusted CAs.
  bool tls = false;
  std::string tls_root_certs_pem;   // the CA certificate(s) that signed the server's certificate
  std::string tls_cert_chain_pem;   // this client's certificate, for a server with tls.client_ca_file
  std::string tls_private_key_pem;  // and its key
};

// Turns TLS on in `options` with the PEM files given (an empty path leaves
// that part out); the error names the file that cannot be read.
Status useTlsFiles(ClientOptions& options, const std::string& ca_file, const std::string& cert_file,
                   const std::string& key_file);

// A grpc::Status as a semmap::Status; UNAVAILABLE messages say which server
// could not be reached.
Status fromGrpc(const grpc::Status& status, const std::string& server);

// One open Ingest stream: send frames, receive one reply per frame.
class IngestStream {
 public:
  ~IngestStream();
  // False when the stream is broken (then finish() says why).
  bool send(const v1::Frame& frame);
  // Blocks for the next reply; nullopt when the stream has ended.
  std::optional<v1::IngestReply> receive();
  // Tells the server that no more frames follow.
  void closeSend();
  // Waits for the stream's final status (after receive() returned nullopt).
  Status finish();
  // Cancels the stream from any thread; finish() then says so
  // (FAILED_PRECONDITION), unlike a stream the server ended (UNAVAILABLE).
  void cancel();

 private:
  friend class Client;
  struct State;
  explicit IngestStream(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

class Client {
 public:
  explicit Client(ClientOptions options = {});
  ~Client();
  Client(Client&&) noexcept;
  Client& operator=(Client&&) noexcept;

  const ClientOptions& options() const { return options_; }

  // Queries on the client's map. Filters and representations as in the
  // proto (empty representations = all but the point cloud).
  StatusOr<v1::ListObjectsResponse> listObjects(const v1::ObjectFilter& filter = {},
                                                const std::vector<v1::Representation>& representations = {}) const;
  StatusOr<v1::Object> getObject(std::uint64_t id,
                                 const std::vector<v1::Representation>& representations = {}) const;
  StatusOr<v1::NearestResponse> nearest(double x, double y, std::uint32_t k, const v1::ObjectFilter& filter = {}) const;
  StatusOr<v1::PairsResponse> near(const v1::ObjectFilter& subject, const v1::ObjectFilter& reference,
                                   double within_m) const;
  StatusOr<v1::PairsResponse> on(const v1::ObjectFilter& subject, const v1::ObjectFilter& support) const;
  // The change log after a map version / after a server time
  // (ChangeEvent.recorded_unix_s), filtered like Watch.
  StatusOr<v1::ListChangesResponse> changesAfterVersion(std::uint64_t map_version,
                                                        const v1::ObjectFilter& filter = {}) const;
  StatusOr<v1::ListChangesResponse> changesAfterTime(double unix_s, const v1::ObjectFilter& filter = {}) const;

  // Calls `on_event` for each change event until it returns false, the
  // server ends the stream or `cancel` (if given) is cancelled. Returns the
  // stream's final status: OK when on_event stopped it, UNAVAILABLE when the
  // server ended it at shutdown (also when gRPC cancelled it then), and
  // also when the caller cancelled `cancel` (the caller knows it did).
  Status watch(const v1::WatchRequest& request, const std::function<bool(const v1::ChangeEvent&)>& on_event,
               grpc::ClientContext* cancel = nullptr) const;

  // Standing queries on the client's map (see v1.Subscription).
  StatusOr<v1::Subscription> createSubscription(const std::string& name, const v1::StandingQuery& query) const;
  StatusOr<v1::Subscription> getSubscription(const std::string& name) const;
  StatusOr<v1::ListSubscriptionsResponse> listSubscriptions() const;
  Status deleteSubscription(const std::string& name) const;
  // A subscription's events, as watch() streams change events.
  Status subscribe(const v1::SubscribeRequest& request,
                   const std::function<bool(const v1::SubscriptionEvent&)>& on_event,
                   grpc::ClientContext* cancel = nullptr) const;

  // Opens an Ingest stream (frames name their own map).
  std::unique_ptr<IngestStream> ingest() const;

  // With a georeference, the map's exports are WGS84 (maps.proto).
  StatusOr<v1::MapInfo> createMap(const std::string& name,
                                  const std::optional<v1::Georeference>& georeference = std::nullopt) const;
  StatusOr<v1::ListMapsResponse> listMaps() const;
  StatusOr<v1::MapInfo> getMap(const std::string& name) const;
  // Sets (nullopt: removes) the map's georeference.
  StatusOr<v1::MapInfo> setGeoreference(const std::string& name,
                                        const std::optional<v1::Georeference>& georeference) const;
  Status deleteMap(const std::string& name) const;
  // local_frame: map-frame metres also for a georeferenced map.
  StatusOr<v1::ExportMapResponse> exportMap(const std::string& name, bool local_frame = false) const;
  // Writes a consistent copy of the server's whole database to `path`
  // (through a temporary file, renamed when complete); returns its size.
  StatusOr<std::uint64_t> backupDatabase(const std::string& path) const;

  // Blocks until the channel is connected or `timeout_s` passes.
  Status waitForServer(double timeout_s) const;

 private:
  // The token's metadata; prepare() also sets the unary calls' deadline.
  void authorize(grpc::ClientContext& context) const;
  void prepare(grpc::ClientContext& context) const;
  // One unary call of `method` on `stub`, prepared as above.
  template <typename Stub, typename Request, typename Response>
  StatusOr<Response> call(Stub& stub, grpc::Status (Stub::*method)(grpc::ClientContext*, const Request&, Response*),
                          const Request& request) const;

  ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::IngestService::Stub> ingest_;
  std::unique_ptr<v1::QueryService::Stub> query_;
  std::unique_ptr<v1::MapService::Stub> maps_;
};

// Convenience: a filter with these labels (synonyms apply on the server).
v1::ObjectFilter labelFilter(const std::vector<std::string>& labels);

}  // namespace semmap::client
