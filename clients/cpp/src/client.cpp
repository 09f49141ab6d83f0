#include "semmap/client/client.h"

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <filesystem>
#include <fstream>

namespace semmap::client {

namespace {

Status readFile(const std::string& path, const char* what, std::string& out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::InvalidArgument(std::string(what) + ": cannot read '" + path + "'");
  out.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  return Status::Ok();
}

}  // namespace

Status useTlsFiles(ClientOptions& options, const std::string& ca_file, const std::string& cert_file,
                   const std::string& key_file) {
  if (cert_file.empty() != key_file.empty()) {
    return Status::InvalidArgument(
        "a client certificate needs its key and a key its certificate: give both or neither");
  }
  ClientOptions next = options;
  next.tls = true;
  if (!ca_file.empty()) SEMMAP_RETURN_IF_ERROR(readFile(ca_file, "TLS CA file", next.tls_root_certs_pem));
  if (!cert_file.empty()) SEMMAP_RETURN_IF_ERROR(readFile(cert_file, "TLS certificate file", next.tls_cert_chain_pem));
  if (!key_file.empty()) SEMMAP_RETURN_IF_ERROR(readFile(key_file, "TLS key file", next.tls_private_key_pem));
  options = std::move(next);
  return Status::Ok();
}

Status fromGrpc(const grpc::Status& s, const std::string& server) {
  switch (s.error_code()) {
    case grpc::StatusCode::OK:
      return Status::Ok();
    case grpc::StatusCode::INVALID_ARGUMENT:
      return Status::InvalidArgument(s.error_message());
    case grpc::StatusCode::NOT_FOUND:
      return Status::NotFound(s.error_message());
    case grpc::StatusCode::ALREADY_EXISTS:
      return Status::AlreadyExists(s.error_message());
    case grpc::StatusCode::FAILED_PRECONDITION:
      return Status::FailedPrecondition(s.error_message());
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return Status::ResourceExhausted(s.error_message());
    case grpc::StatusCode::OUT_OF_RANGE:
      return Status::OutOfRange(s.error_message());
    case grpc::StatusCode::DATA_LOSS:
      return Status::DataLoss(s.error_message());
    case grpc::StatusCode::UNAUTHENTICATED:
      return Status::Unauthenticated(s.error_message());
    case grpc::StatusCode::PERMISSION_DENIED:
      return Status::PermissionDenied(s.error_message());
    case grpc::StatusCode::UNAVAILABLE:
      return Status::Unavailable("semmapd at " + server + ": " + s.error_message());
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return Status::Unavailable("semmapd at " + server + " did not answer in time: " + s.error_message());
    case grpc::StatusCode::CANCELLED:
      // gRPC cancels calls that reach a server while it shuts down: retry as
      // for UNAVAILABLE. This client's own cancels are told apart where it
      // makes them (IngestStream::cancel; a watch's `cancel` context is the
      // caller's).
      return Status::Unavailable("semmapd at " + server + " cancelled the call (it may be shutting down): " +
                                 s.error_message());
    default:
      return Status::Internal(s.error_message().empty() ? "gRPC status " + std::to_string(s.error_code())
                                                        : s.error_message());
  }
}

struct IngestStream::State {
  grpc::ClientContext context;
  std::unique_ptr<grpc::ClientReaderWriter<v1::IngestRequest, v1::IngestReply>> stream;
  std::string server;
  bool send_closed = false;
  std::atomic<bool> cancelled{false};  // by cancel(): not the server's doing
};

IngestStream::IngestStream(std::unique_ptr<State> state) : state_(std::move(state)) {}

IngestStream::~IngestStream() {
  if (state_ && state_->stream) {
    state_->context.TryCancel();
    state_->stream->Finish();
  }
}

bool IngestStream::send(const v1::Frame& frame) {
  v1::IngestRequest request;
  *request.mutable_frame() = frame;
  return state_->stream->Write(request);
}

std::optional<v1::IngestReply> IngestStream::receive() {
  v1::IngestReply reply;
  if (!state_->stream->Read(&reply)) return std::nullopt;
  return reply;
}

void IngestStream::closeSend() {
  if (state_->send_closed) return;
  state_->send_closed = true;
  state_->stream->WritesDone();
}

Status IngestStream::finish() {
  const grpc::Status ended = state_->stream->Finish();
  state_->stream.reset();
  if (state_->cancelled && ended.error_code() == grpc::StatusCode::CANCELLED) {
    return Status::FailedPrecondition("the ingest stream to semmapd at " + state_->server +
                                      " was cancelled by this client (IngestStream::cancel)");
  }
  return fromGrpc(ended, state_->server);
}

void IngestStream::cancel() {
  state_->cancelled = true;
  state_->context.TryCancel();
}

Client::Client(ClientOptions options) : options_(std::move(options)) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(static_cast<int>(options_.max_message_bytes));
  args.SetMaxSendMessageSize(static_cast<int>(options_.max_message_bytes));
  std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials();
  if (options_.tls) {
    grpc::SslCredentialsOptions tls;
    tls.pem_root_certs = options_.tls_root_certs_pem;
    tls.pem_cert_chain = options_.tls_cert_chain_pem;
    tls.pem_private_key = options_.tls_private_key_pem;
    credentials = grpc::SslCredentials(tls);
  }
  channel_ = grpc::CreateCustomChannel(options_.server, credentials, args);
  ingest_ = v1::IngestService::NewStub(channel_);
  query_ = v1::QueryService::NewStub(channel_);
  maps_ = v1::MapService::NewStub(channel_);
}

Client::~Client() = default;
Client::Client(Client&&) noexcept = default;
Client& Client::operator=(Client&&) noexcept = default;

void Client::authorize(grpc::ClientContext& context) const {
  if (!options_.token.empty()) context.AddMetadata("authorization", "Bearer " + options_.token);
}

void Client::prepare(grpc::ClientContext& context) const {
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::milliseconds(static_cast<long>(options_.timeout_s * 1000.0)));
  authorize(context);
}

template <typename Stub, typename Request, typename Response>
StatusOr<Response> Client::call(Stub& stub,
                                grpc::Status (Stub::*method)(grpc::ClientContext*, const Request&, Response*),
                                const Request& request) const {
  grpc::ClientContext context;
  prepare(context);
  Response response;
  Status s = fromGrpc((stub.*method)(&context, request, &response), options_.server);
  if (!s.ok()) return s;
  return response;
}

namespace {

void setRepresentations(const std::vector<v1::Representation>& from, google::protobuf::RepeatedField<int>* to) {
  for (v1::Representation r : from) to->Add(r);
}

}  // namespace

StatusOr<v1::ListObjectsResponse> Client::listObjects(const v1::ObjectFilter& filter,
                                                      const std::vector<v1::Representation>& representations) const {
  v1::ListObjectsRequest request;
  request.set_map(options_.map);
  *request.mutable_filter() = filter;
  setRepresentations(representations, request.mutable_representations());
  return call(*query_, &v1::QueryService::Stub::ListObjects, request);
}

StatusOr<v1::Object> Client::getObject(std::uint64_t id, const std::vector<v1::Representation>& representations) const {
  v1::GetObjectRequest request;
  request.set_map(options_.map);
  request.set_id(id);
  setRepresentations(representations, request.mutable_representations());
  return call(*query_, &v1::QueryService::Stub::GetObject, request);
}

StatusOr<v1::NearestResponse> Client::nearest(double x, double y, std::uint32_t k,
                                              const v1::ObjectFilter& filter) const {
  v1::NearestRequest request;
  request.set_map(options_.map);
  request.mutable_point()->set_x(x);
  request.mutable_point()->set_y(y);
  request.set_k(k);
  *request.mutable_filter() = filter;
  return call(*query_, &v1::QueryService::Stub::Nearest, request);
}

StatusOr<v1::PairsResponse> Client::near(const v1::ObjectFilter& subject, const v1::ObjectFilter& reference,
                                         double within_m) const {
  v1::NearRequest request;
  request.set_map(options_.map);
  *request.mutable_subject() = subject;
  *request.mutable_reference() = reference;
  request.set_within_m(within_m);
  return call(*query_, &v1::QueryService::Stub::Near, request);
}

StatusOr<v1::PairsResponse> Client::on(const v1::ObjectFilter& subject, const v1::ObjectFilter& support) const {
  v1::OnRequest request;
  request.set_map(options_.map);
  *request.mutable_subject() = subject;
  *request.mutable_support() = support;
  return call(*query_, &v1::QueryService::Stub::On, request);
}

namespace {

// Reads a server stream until `on_event` returns false (OK) or it ends.
template <class Event>
Status readStream(grpc::ClientReader<Event>& reader, grpc::ClientContext& context,
                  const std::function<bool(const Event&)>& on_event, const std::string& server) {
  Event event;
  bool stopped_by_caller = false;
  while (reader.Read(&event)) {
    if (!on_event(event)) {
      stopped_by_caller = true;
      context.TryCancel();
      break;
    }
  }
  const grpc::Status status = reader.Finish();
  if (stopped_by_caller) return Status::Ok();
  return fromGrpc(status, server);
}

}  // namespace

Status Client::watch(const v1::WatchRequest& request, const std::function<bool(const v1::ChangeEvent&)>& on_event,
                     grpc::ClientContext* cancel) const {
  grpc::ClientContext own;
  grpc::ClientContext& context = cancel ? *cancel : own;
  v1::WatchRequest with_map = request;
  if (with_map.map().empty()) with_map.set_map(options_.map);
  authorize(context);
  std::unique_ptr<grpc::ClientReader<v1::ChangeEvent>> reader = query_->Watch(&context, with_map);
  return readStream(*reader, context, on_event, options_.server);
}

Status Client::subscribe(const v1::SubscribeRequest& request,
                         const std::function<bool(const v1::SubscriptionEvent&)>& on_event,
                         grpc::ClientContext* cancel) const {
  grpc::ClientContext own;
  grpc::ClientContext& context = cancel ? *cancel : own;
  v1::SubscribeRequest with_map = request;
  if (with_map.map().empty()) with_map.set_map(options_.map);
  authorize(context);
  std::unique_ptr<grpc::ClientReader<v1::SubscriptionEvent>> reader = query_->Subscribe(&context, with_map);
  return readStream(*reader, context, on_event, options_.server);
}

StatusOr<v1::Subscription> Client::createSubscription(const std::string& name, const v1::StandingQuery& query) const {
  v1::CreateSubscriptionRequest request;
  request.set_map(options_.map);
  request.mutable_subscription()->set_name(name);
  *request.mutable_subscription()->mutable_query() = query;
  return call(*query_, &v1::QueryService::Stub::CreateSubscription, request);
}

StatusOr<v1::Subscription> Client::getSubscription(const std::string& name) const {
  v1::GetSubscriptionRequest request;
  request.set_map(options_.map);
  request.set_name(name);
  return call(*query_, &v1::QueryService::Stub::GetSubscription, request);
}

StatusOr<v1::ListSubscriptionsResponse> Client::listSubscriptions() const {
  v1::ListSubscriptionsRequest request;
  request.set_map(options_.map);
  return call(*query_, &v1::QueryService::Stub::ListSubscriptions, request);
}

Status Client::deleteSubscription(const std::string& name) const {
  v1::DeleteSubscriptionRequest request;
  request.set_map(options_.map);
  request.set_name(name);
  return call(*query_, &v1::QueryService::Stub::DeleteSubscription, request).status();
}

std::unique_ptr<IngestStream> Client::ingest() const {
  auto state = std::make_unique<IngestStream::State>();
  state->server = options_.server;
  authorize(state->context);
  state->stream = ingest_->Ingest(&state->context);
  return std::unique_ptr<IngestStream>(new IngestStream(std::move(state)));
}

StatusOr<v1::MapInfo> Client::createMap(const std::string& name,
                                        const std::optional<v1::Georeference>& georeference) const {
  v1::CreateMapRequest request;
  request.set_name(name);
  if (georeference) *request.mutable_georeference() = *georeference;
  return call(*maps_, &v1::MapService::Stub::CreateMap, request);
}

StatusOr<v1::ListMapsResponse> Client::listMaps() const {
  return call(*maps_, &v1::MapService::Stub::ListMaps, v1::ListMapsRequest{});
}

StatusOr<v1::ListChangesResponse> Client::changesAfterVersion(std::uint64_t map_version,
                                                              const v1::ObjectFilter& filter) const {
  v1::ListChangesRequest request;
  request.set_map(options_.map);
  request.set_after_map_version(map_version);
  *request.mutable_filter() = filter;
  return call(*query_, &v1::QueryService::Stub::ListChanges, request);
}

StatusOr<v1::ListChangesResponse> Client::changesAfterTime(double unix_s, const v1::ObjectFilter& filter) const {
  v1::ListChangesRequest request;
  request.set_map(options_.map);
  request.set_after_unix_s(unix_s);
  *request.mutable_filter() = filter;
  return call(*query_, &v1::QueryService::Stub::ListChanges, request);
}

StatusOr<v1::MapInfo> Client::getMap(const std::string& name) const {
  v1::GetMapRequest request;
  request.set_name(name);
  return call(*maps_, &v1::MapService::Stub::GetMap, request);
}

Status Client::deleteMap(const std::string& name) const {
  v1::DeleteMapRequest request;
  request.set_name(name);
  return call(*maps_, &v1::MapService::Stub::DeleteMap, request).status();
}

StatusOr<v1::MapInfo> Client::setGeoreference(const std::string& name,
                                              const std::optional<v1::Georeference>& georeference) const {
  v1::UpdateMapRequest request;
  request.set_name(name);
  if (georeference) {
    *request.mutable_georeference() = *georeference;
  } else {
    request.set_clear_georeference(true);
  }
  return call(*maps_, &v1::MapService::Stub::UpdateMap, request);
}

StatusOr<v1::ExportMapResponse> Client::exportMap(const std::string& name, bool local_frame) const {
  v1::ExportMapRequest request;
  request.set_name(name);
  request.set_local_frame(local_frame);
  return call(*maps_, &v1::MapService::Stub::ExportMap, request);
}

StatusOr<std::uint64_t> Client::backupDatabase(const std::string& path) const {
  grpc::ClientContext context;
  authorize(context);
  std::unique_ptr<grpc::ClientReader<v1::BackupChunk>> reader = maps_->BackupDatabase(&context, {});
  const std::string tmp = path + ".partial";
  std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
  if (!out) {
    context.TryCancel();
    reader->Finish();
    return Status::FailedPrecondition("cannot write " + tmp);
  }
  v1::BackupChunk chunk;
  std::uint64_t written = 0, total = 0;
  while (reader->Read(&chunk)) {
    out.write(chunk.data().data(), static_cast<std::streamsize>(chunk.data().size()));
    written += chunk.data().size();
    total = chunk.total_bytes();
  }
  out.close();
  Status s = fromGrpc(reader->Finish(), options_.server);
  if (s.ok() && !out) s = Status::FailedPrecondition("writing " + tmp + " failed (disk full?)");
  if (s.ok() && written != total) {
    s = Status::DataLoss("backup ended after " + std::to_string(written) + " of " + std::to_string(total) + " bytes");
  }
  std::error_code ec;
  if (s.ok()) std::filesystem::rename(tmp, path, ec);
  if (ec) s = Status::FailedPrecondition("cannot rename " + tmp + " to " + path + ": " + ec.message());
  if (!s.ok()) {
    std::filesystem::remove(tmp, ec);
    return s;
  }
  return written;
}

Status Client::waitForServer(double timeout_s) const {
  const auto deadline =
      std::chrono::system_clock::now() + std::chrono::milliseconds(static_cast<long>(timeout_s * 1000));
  if (channel_->WaitForConnected(deadline)) return Status::Ok();
  return Status::Unavailable("cannot reach semmapd at " + options_.server + " within " + std::to_string(timeout_s) +
                             " s; is it running (semmapd --grpc " + options_.server + ")?");
}

v1::ObjectFilter labelFilter(const std::vector<std::string>& labels) {
  v1::ObjectFilter f;
  for (const std::string& l : labels) f.add_labels(l);
  return f;
}

}  // namespace semmap::client
