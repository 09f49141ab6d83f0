#include "http_routes.h"

#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <limits>
#include <set>

#include "region_text.h"
#include "utf8.h"

namespace semmap::server {
namespace {

using Clock = std::chrono::steady_clock;

// --- Query parameters ---

int hexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// application/x-www-form-urlencoded: %XX escapes, '+' for a space.
StatusOr<std::string> decodeComponent(std::string_view text, bool plus_is_space) {
  std::string out;
  out.reserve(text.size());
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '+' && plus_is_space) {
      out += ' ';
    } else if (c == '%') {
      const int hi = i + 2 < text.size() ? hexValue(text[i + 1]) : -1;
      const int lo = hi >= 0 ? hexValue(text[i + 2]) : -1;
      if (lo < 0) return Status::InvalidArgument("malformed %-escape in \"" + std::string(text) + "\"");
      out += static_cast<char>(hi * 16 + lo);
      i += 2;
    } else {
      out += c;
    }
  }
  return out;
}

std::vector<std::string_view> split(std::string_view text, char separator) {
  std::vector<std::string_view> parts;
  std::size_t start = 0;
  for (;;) {
    const std::size_t end = text.find(separator, start);
    parts.push_back(text.substr(start, end == std::string_view::npos ? std::string_view::npos : end - start));
    if (end == std::string_view::npos) return parts;
    start = end + 1;
  }
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && s.front() == ' ') s.remove_prefix(1);
  while (!s.empty() && s.back() == ' ') s.remove_suffix(1);
  return s;
}

StatusOr<double> parseDouble(std::string_view text, const std::string& name) {
  const std::string_view t = trim(text);
  double value = 0.0;
  const auto [end, error] = std::from_chars(t.data(), t.data() + t.size(), value);
  if (t.empty() || error != std::errc() || end != t.data() + t.size() || !std::isfinite(value)) {
    return Status::InvalidArgument(name + ": expected a number, got \"" + std::string(text) + "\"");
  }
  return value;
}

StatusOr<std::uint64_t> parseCount(std::string_view text, const std::string& name) {
  const std::string_view t = trim(text);
  std::uint64_t value = 0;
  const auto [end, error] = std::from_chars(t.data(), t.data() + t.size(), value);
  if (t.empty() || error != std::errc() || end != t.data() + t.size()) {
    return Status::InvalidArgument(name + ": expected a non-negative integer, got \"" + std::string(text) + "\"");
  }
  return value;
}

// The parameters of one endpoint: only the names it takes are accepted, so
// a misspelt filter is an error instead of silently selecting everything.
class Params {
 public:
  Params(const ParsedTarget& target, std::set<std::string> allowed) : target_(target), allowed_(std::move(allowed)) {}

  Status checkNames() const {
    for (const auto& [name, values] : target_.params) {
      if (allowed_.count(name)) continue;
      std::string list;
      for (const std::string& a : allowed_) list += (list.empty() ? "" : ", ") + a;
      return Status::InvalidArgument("unknown query parameter '" + name + "'" +
                                     (list.empty() ? " (this endpoint takes none)" : " (this endpoint takes: " + list + ")"));
    }
    return Status::Ok();
  }

  bool has(const std::string& name) const { return target_.params.count(name) > 0; }

  StatusOr<std::optional<std::string>> single(const std::string& name) const {
    const auto it = target_.params.find(name);
    if (it == target_.params.end()) return std::optional<std::string>();
    if (it->second.size() > 1) return Status::InvalidArgument(name + ": given " + std::to_string(it->second.size()) + " times; give it once");
    return std::optional<std::string>(it->second.front());
  }

  // Every value, comma-separated lists split, blanks dropped.
  std::vector<std::string> list(const std::string& name) const {
    std::vector<std::string> out;
    const auto it = target_.params.find(name);
    if (it == target_.params.end()) return out;
    for (const std::string& value : it->second) {
      for (std::string_view part : split(value, ',')) {
        part = trim(part);
        if (!part.empty()) out.emplace_back(part);
      }
    }
    return out;
  }

  // "true" / "1" or "false" / "0".
  StatusOr<std::optional<bool>> boolean(const std::string& name) const {
    SEMMAP_ASSIGN_OR_RETURN(const std::optional<std::string> text, single(name));
    if (!text) return std::optional<bool>();
    if (*text == "true" || *text == "1") return std::optional<bool>(true);
    if (*text == "false" || *text == "0") return std::optional<bool>(false);
    return Status::InvalidArgument(name + ": expected true or false, got '" + *text + "'");
  }

  StatusOr<std::optional<double>> number(const std::string& name) const {
    SEMMAP_ASSIGN_OR_RETURN(const std::optional<std::string> text, single(name));
    if (!text) return std::optional<double>();
    SEMMAP_ASSIGN_OR_RETURN(const double value, parseDouble(*text, name));
    return std::optional<double>(value);
  }

  StatusOr<std::optional<std::uint64_t>> count(const std::string& name) const {
    SEMMAP_ASSIGN_OR_RETURN(const std::optional<std::string> text, single(name));
    if (!text) return std::optional<std::uint64_t>();
    SEMMAP_ASSIGN_OR_RETURN(const std::uint64_t value, parseCount(*text, name));
    return std::optional<std::uint64_t>(value);
  }

 private:
  const ParsedTarget& target_;
  const std::set<std::string> allowed_;
};

const std::set<std::string> kFilterParams = {"label", "id",     "min_likelihood", "seen_by",           "limit",
                                             "box",   "circle", "polygon",        "include_tentative", "region_test"};

std::set<std::string> withFilter(std::set<std::string> extra) {
  extra.insert(kFilterParams.begin(), kFilterParams.end());
  return extra;
}

std::string upperCase(std::string_view text) {
  std::string upper;
  for (char c : text) upper += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return upper;
}

// box=, circle= or polygon= (at most one), and region_test= with it.
Status fillRegion(const Params& p, v1::ObjectFilter* filter) {
  text::RegionText region;
  for (auto [name, value] : {std::pair{"box", &region.box}, std::pair{"circle", &region.circle},
                             std::pair{"polygon", &region.polygon}, std::pair{"region_test", &region.test}}) {
    SEMMAP_ASSIGN_OR_RETURN(*value, p.single(name));
  }
  return text::fillRegion(region, filter);
}

Status fillFilter(const Params& p, v1::ObjectFilter* filter) {
  for (const std::string& label : p.list("label")) filter->add_labels(label);
  for (const std::string& id : p.list("id")) {
    SEMMAP_ASSIGN_OR_RETURN(const std::uint64_t value, parseCount(id, "id"));
    filter->add_ids(value);
  }
  SEMMAP_ASSIGN_OR_RETURN(const std::optional<double> min_likelihood, p.number("min_likelihood"));
  if (min_likelihood) filter->set_min_likelihood(*min_likelihood);
  SEMMAP_ASSIGN_OR_RETURN(const std::optional<std::string> seen_by, p.single("seen_by"));
  if (seen_by) filter->set_seen_by(*seen_by);
  SEMMAP_ASSIGN_OR_RETURN(const std::optional<bool> tentative, p.boolean("include_tentative"));
  if (tentative) filter->set_include_tentative(*tentative);
  SEMMAP_ASSIGN_OR_RETURN(const std::optional<std::uint64_t> limit, p.count("limit"));
  if (limit) {
    if (*limit > std::numeric_limits<std::uint32_t>::max()) return Status::InvalidArgument("limit: too large");
    filter->set_limit(static_cast<std::uint32_t>(*limit));
  }
  return fillRegion(p, filter);
}

Status fillRepresentations(const Params& p, google::protobuf::RepeatedField<int>* out) {
  for (const std::string& name : p.list("representations")) {
    v1::Representation value;
    if (!v1::Representation_Parse("REPRESENTATION_" + upperCase(name), &value) ||
        value == v1::REPRESENTATION_UNSPECIFIED) {
      return Status::InvalidArgument("representations: unknown \"" + name +
                                     "\" (polygon, obb, centroids, z_range, likelihood, point_cloud)");
    }
    out->Add(value);
  }
  return Status::Ok();
}

// --- JSON bodies ---

template <typename Message>
StatusOr<Message> fromJsonBody(const HttpRequest& request) {
  Message message;
  if (request.body.empty()) return message;
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto parsed = google::protobuf::util::JsonStringToMessage(request.body, &message, options);
  if (!parsed.ok()) {
    return Status::InvalidArgument("the body is not a " + Message::descriptor()->full_name() +
                                   " in protobuf's JSON mapping: " + std::string(parsed.message()));
  }
  return message;
}

// The path names the map; a body may repeat it but not name another one.
template <typename Message>
Status takeMapFromPath(Message& message, const std::string& map) {
  if (!message.map().empty() && message.map() != map) {
    return Status::InvalidArgument("the body's map '" + message.map() + "' differs from the path's map '" + map + "'");
  }
  message.set_map(map);
  return Status::Ok();
}

HttpResponse jsonResponse(const google::protobuf::Message& message, int status = 200) {
  HttpResponse r;
  r.status = status;
  r.body = toJson(message);
  return r;
}

HttpResponse methodNotAllowed(const std::string& allow) {
  HttpResponse r = errorResponse(Status::InvalidArgument("method not allowed here; use " + allow), 405);
  r.headers.emplace_back("Allow", allow);
  return r;
}

std::string contentTypeOf(std::string_view path) {
  const auto ends = [&](std::string_view suffix) { return path.ends_with(suffix); };
  if (ends(".html")) return "text/html; charset=utf-8";
  if (ends(".js") || ends(".mjs")) return "text/javascript; charset=utf-8";
  if (ends(".css")) return "text/css; charset=utf-8";
  if (ends(".svg")) return "image/svg+xml";
  if (ends(".png")) return "image/png";
  if (ends(".json")) return "application/json";
  if (ends(".ico")) return "image/x-icon";
  return "application/octet-stream";
}

}  // namespace

StatusOr<ParsedTarget> parseTarget(std::string_view target) {
  // Names and values become protobuf strings and JSON text, which are UTF-8
  // (gRPC refuses other strings too); checking here also keeps the messages
  // that quote them printable.
  if (!isUtf8(target)) return Status::InvalidArgument("the request target is not UTF-8 text");
  const auto utf8 = [](std::string_view raw, StatusOr<std::string> decoded) -> StatusOr<std::string> {
    if (decoded.ok() && !isUtf8(*decoded)) {
      return Status::InvalidArgument("\"" + std::string(raw) + "\" is not UTF-8 text once its %-escapes are decoded");
    }
    return decoded;
  };
  ParsedTarget out;
  const std::size_t question = target.find('?');
  SEMMAP_ASSIGN_OR_RETURN(out.path, utf8(target.substr(0, question), decodeComponent(target.substr(0, question), false)));
  if (out.path.empty() || out.path.front() != '/') return Status::InvalidArgument("the request target must start with /");
  if (question == std::string_view::npos) return out;
  for (std::string_view pair : split(target.substr(question + 1), '&')) {
    if (pair.empty()) continue;
    const std::size_t equals = pair.find('=');
    const std::string_view raw_name = pair.substr(0, equals);
    SEMMAP_ASSIGN_OR_RETURN(std::string name, utf8(raw_name, decodeComponent(raw_name, true)));
    const std::string_view raw_value = equals == std::string_view::npos ? std::string_view() : pair.substr(equals + 1);
    SEMMAP_ASSIGN_OR_RETURN(std::string value, utf8(raw_value, decodeComponent(raw_value, true)));
    if (name.empty()) continue;
    out.params[std::move(name)].push_back(std::move(value));
  }
  return out;
}

StatusOr<v1::ListObjectsRequest> listObjectsFromParams(const ParsedTarget& t, const std::string& map) {
  const Params p(t, withFilter({"representations"}));
  SEMMAP_RETURN_IF_ERROR(p.checkNames());
  v1::ListObjectsRequest request;
  request.set_map(map);
  SEMMAP_RETURN_IF_ERROR(fillFilter(p, request.mutable_filter()));
  SEMMAP_RETURN_IF_ERROR(fillRepresentations(p, request.mutable_representations()));
  return request;
}

StatusOr<v1::NearestRequest> nearestFromParams(const ParsedTarget& t, const std::string& map) {
  const Params p(t, withFilter({"x", "y", "k", "representations"}));
  SEMMAP_RETURN_IF_ERROR(p.checkNames());
  v1::NearestRequest request;
  request.set_map(map);
  SEMMAP_ASSIGN_OR_RETURN(const std::optional<double> x, p.number("x"));
  SEMMAP_ASSIGN_OR_RETURN(const std::optional<double> y, p.number("y"));
  if (!x || !y) return Status::InvalidArgument("nearest needs x and y (metres, map frame)");
  request.mutable_point()->set_x(*x);
  request.mutable_point()->set_y(*y);
  SEMMAP_ASSIGN_OR_RETURN(const std::optional<std::uint64_t> k, p.count("k"));
  if (k && *k > std::numeric_limits<std::uint32_t>::max()) return Status::InvalidArgument("k: too large");
  request.set_k(k ? static_cast<std::uint32_t>(*k) : 1u);
  SEMMAP_RETURN_IF_ERROR(fillFilter(p, request.mutable_filter()));
  SEMMAP_RETURN_IF_ERROR(fillRepresentations(p, request.mutable_representations()));
  return request;
}

StatusOr<v1::NearRequest> nearFromParams(const ParsedTarget& t, const std::string& map) {
  const Params p(t, withFilter({"to", "to_id", "within", "representations"}));
  SEMMAP_RETURN_IF_ERROR(p.checkNames());
  v1::NearRequest request;
  request.set_map(map);
  SEMMAP_RETURN_IF_ERROR(fillFilter(p, request.mutable_subject()));
  for (const std::string& label : p.list("to")) request.mutable_reference()->add_labels(label);
  for (const std::string& id : p.list("to_id")) {
    SEMMAP_ASSIGN_OR_RETURN(const std::uint64_t value, parseCount(id, "to_id"));
    request.mutable_reference()->add_ids(value);
  }
  if (!p.has("to") && !p.has("to_id")) return Status::InvalidArgument("near needs to=LABEL (or to_id=ID): near what?");
  SEMMAP_ASSIGN_OR_RETURN(const std::optional<double> within, p.number("within"));
  if (!within) return Status::InvalidArgument("near needs within=METRES");
  request.set_within_m(*within);
  SEMMAP_RETURN_IF_ERROR(fillRepresentations(p, request.mutable_representations()));
  return request;
}

StatusOr<v1::OnRequest> onFromParams(const ParsedTarget& t, const std::string& map) {
  const Params p(t, withFilter({"support", "representations"}));
  SEMMAP_RETURN_IF_ERROR(p.checkNames());
  v1::OnRequest request;
  request.set_map(map);
  SEMMAP_RETURN_IF_ERROR(fillFilter(p, request.mutable_subject()));
  const std::vector<std::string> supports = p.list("support");
  if (supports.empty()) return Status::InvalidArgument("on needs support=LABEL or support=ID: on what?");
  for (const std::string& s : supports) {
    // A number names one object ("objects on table 3"), anything else a label.
    if (std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; })) {
      SEMMAP_ASSIGN_OR_RETURN(const std::uint64_t id, parseCount(s, "support"));
      request.mutable_support()->add_ids(id);
    } else {
      request.mutable_support()->add_labels(s);
    }
  }
  SEMMAP_RETURN_IF_ERROR(fillRepresentations(p, request.mutable_representations()));
  return request;
}

StatusOr<v1::ListChangesRequest> changesFromParams(const ParsedTarget& t, const std::string& map) {
  const Params p(t, withFilter({"after_version", "after_time"}));
  SEMMAP_RETURN_IF_ERROR(p.checkNames());
  v1::ListChangesRequest request;
  request.set_map(map);
  if (p.has("after_version") == p.has("after_time")) {
    return Status::InvalidArgument("changes needs exactly one of after_version=V or after_time=UNIX_S");
  }
  SEMMAP_ASSIGN_OR_RETURN(const std::optional<std::uint64_t> version, p.count("after_version"));
  if (version) request.set_after_map_version(*version);
  SEMMAP_ASSIGN_OR_RETURN(const std::optional<double> time, p.number("after_time"));
  if (time) request.set_after_unix_s(*time);
  SEMMAP_RETURN_IF_ERROR(fillFilter(p, request.mutable_filter()));
  return request;
}

StatusOr<v1::WatchRequest> watchFromParams(const ParsedTarget& t, const std::string& map,
                                           const std::string& last_event_id) {
  const Params p(t, withFilter({"after_version"}));
  SEMMAP_RETURN_IF_ERROR(p.checkNames());
  v1::WatchRequest request;
  request.set_map(map);
  SEMMAP_RETURN_IF_ERROR(fillFilter(p, request.mutable_filter()));
  SEMMAP_ASSIGN_OR_RETURN(const std::optional<std::uint64_t> version, p.count("after_version"));
  // EventSource sends Last-Event-ID by itself on a reconnect: it wins over
  // the after_version of the original URL, which it repeats.
  if (!last_event_id.empty()) {
    SEMMAP_ASSIGN_OR_RETURN(const std::uint64_t resumed, parseCount(last_event_id, "Last-Event-ID"));
    request.set_after_map_version(resumed);
  } else if (version) {
    request.set_after_map_version(*version);
  }
  return request;
}

StatusOr<v1::SubscribeRequest> subscribeFromParams(const ParsedTarget& t, const std::string& map,
                                                   const std::string& name, const std::string& last_event_id) {
  const Params p(t, {"after_version", "inside"});
  SEMMAP_RETURN_IF_ERROR(p.checkNames());
  v1::SubscribeRequest request;
  request.set_map(map);
  request.set_name(name);
  SEMMAP_ASSIGN_OR_RETURN(const std::optional<std::uint64_t> version, p.count("after_version"));
  SEMMAP_ASSIGN_OR_RETURN(const std::optional<bool> inside, p.boolean("inside"));
  // As for the change stream, a reconnecting EventSource's Last-Event-ID
  // wins over the URL's after_version; a resumed stream sends no INSIDE.
  if (!last_event_id.empty()) {
    SEMMAP_ASSIGN_OR_RETURN(const std::uint64_t resumed, parseCount(last_event_id, "Last-Event-ID"));
    request.set_after_map_version(resumed);
  } else {
    if (version) request.set_after_map_version(*version);
    request.set_inside(inside.value_or(false));
  }
  return request;
}

std::string toJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string text;
  (void)google::protobuf::util::MessageToJsonString(message, &text, options);
  return text;
}

int httpStatusOf(StatusCode code) {
  switch (code) {
    case StatusCode::kOk:
      return 200;
    case StatusCode::kInvalidArgument:
    case StatusCode::kFailedPrecondition:
    case StatusCode::kOutOfRange:
      return 400;
    case StatusCode::kUnauthenticated:
      return 401;
    case StatusCode::kPermissionDenied:
      return 403;
    case StatusCode::kNotFound:
      return 404;
    case StatusCode::kAlreadyExists:
      return 409;
    case StatusCode::kResourceExhausted:
      return 429;
    case StatusCode::kUnavailable:
      return 503;
    case StatusCode::kDataLoss:
    case StatusCode::kInternal:
      return 500;
  }
  return 500;
}

HttpResponse errorResponse(const Status& status, int http_status) {
  if (http_status == 0) http_status = httpStatusOf(status.code());
  // Built with protobuf's Struct so that the message is escaped as JSON.
  google::protobuf::Struct body;
  google::protobuf::Struct* error = (*body.mutable_fields())["error"].mutable_struct_value();
  (*error->mutable_fields())["code"].set_number_value(http_status);
  (*error->mutable_fields())["status"].set_string_value(statusCodeName(status.code()));
  (*error->mutable_fields())["message"].set_string_value(status.message());
  HttpResponse r;
  r.status = http_status;
  r.body = toJson(body);
  return r;
}

HttpResult HttpRoutes::handle(const HttpRequest& request) const {
  StatusOr<ParsedTarget> target = parseTarget(request.target);
  if (!target.ok()) return errorResponse(target.status());
  // Browsers' EventSource cannot send headers: the token may come as a
  // parameter instead (the header wins).
  auto token = target->params.find("access_token");
  if (token == target->params.end()) return route(request, *target);
  HttpRequest with_token = request;
  if (with_token.authorization.empty() && !token->second.empty()) with_token.authorization = "Bearer " + token->second.back();
  target->params.erase(token);
  return route(with_token, *target);
}

std::optional<HttpResponse> HttpRoutes::refuse(const HttpRequest& request, Role role, std::string_view what) const {
  const Status allowed = auth_.check(request.authorization, role, what);
  if (allowed.ok()) return std::nullopt;
  HttpResponse r = errorResponse(allowed);
  if (allowed.code() == StatusCode::kUnauthenticated) r.headers.emplace_back("WWW-Authenticate", "Bearer realm=\"semmapd\"");
  return r;
}

// A request matched to a route, with its path's {map}, {id} and {name}
// segments.
struct RouteMatch {
  const HttpRequest& request;
  const ParsedTarget& target;
  std::string map, id, name;
  bool get() const { return request.method == "GET" || request.method == "HEAD"; }
};

namespace {

// The path's segments, empty ones (doubled or trailing slashes) left out.
std::vector<std::string_view> pathSegments(std::string_view path) {
  std::vector<std::string_view> out;
  for (std::string_view s : split(path.substr(path.starts_with('/') ? 1 : 0), '/')) {
    if (!s.empty()) out.push_back(s);
  }
  return out;
}

// Whether `path` has the segments of a pattern, where "{map}" and "{id}"
// and "{name}" match any one segment (and are kept in `match`).
bool matches(const std::vector<std::string_view>& want, const std::vector<std::string_view>& path, RouteMatch& match) {
  if (want.size() != path.size()) return false;
  for (std::size_t i = 0; i < want.size(); ++i) {
    if (want[i] == "{map}") {
      match.map = std::string(path[i]);
    } else if (want[i] == "{id}") {
      match.id = std::string(path[i]);
    } else if (want[i] == "{name}") {
      match.name = std::string(path[i]);
    } else if (want[i] != path[i]) {
      return false;
    }
  }
  return true;
}

// Runs one API call, timed for the metrics, and encodes its answer.
template <typename Run>
HttpResponse timed(Metrics& metrics, std::string_view name, const google::protobuf::Message& response, const Run& run,
                   int ok_status = 200) {
  const auto started = Clock::now();
  const Status status = run();
  metrics.observeQuery(name, "http", std::chrono::duration<double>(Clock::now() - started).count());
  return status.ok() ? jsonResponse(response, ok_status) : errorResponse(status);
}

Status noParams(const RouteMatch& m) { return Params(m.target, {}).checkNames(); }

// A query from parameters (GET) or from a JSON body (POST), run by `run`.
template <typename Request, typename FromParams, typename Run>
HttpResponse query(Metrics& metrics, const RouteMatch& m, std::string_view name,
                   const google::protobuf::Message& response, const FromParams& from_params, const Run& run) {
  return timed(metrics, name, response, [&]() -> Status {
    Request q;
    if (m.get()) {
      SEMMAP_ASSIGN_OR_RETURN(q, from_params(m.target, m.map));
    } else {
      SEMMAP_RETURN_IF_ERROR(noParams(m));
      SEMMAP_ASSIGN_OR_RETURN(q, fromJsonBody<Request>(m.request));
      SEMMAP_RETURN_IF_ERROR(takeMapFromPath(q, m.map));
    }
    return run(q);
  });
}

}  // namespace

// Every endpoint but the dashboard's files. Authorization, 405 answers and
// their Allow header come from here; GET routes also answer HEAD.
const std::vector<HttpRoutes::Route>& HttpRoutes::routes() {
  static const std::vector<Route> table = [] {
    std::vector<Route> all = {
        {"GET", "/healthz", std::nullopt, &HttpRoutes::healthz},
        {"GET", "/metrics", Role::kRead, &HttpRoutes::metrics, "GET /metrics"},
        {"GET", "/v1/maps", Role::kRead, &HttpRoutes::listMaps},
        {"POST", "/v1/maps", Role::kAdmin, &HttpRoutes::createMap},
        {"GET", "/v1/maps/{map}", Role::kRead, &HttpRoutes::getMap},
        {"PATCH", "/v1/maps/{map}", Role::kAdmin, &HttpRoutes::updateMap},
        {"DELETE", "/v1/maps/{map}", Role::kAdmin, &HttpRoutes::deleteMap},
        {"GET", "/v1/maps/{map}/events", Role::kRead, &HttpRoutes::events, "the event stream"},
        {"GET", "/v1/maps/{map}/export", Role::kRead, &HttpRoutes::exportMap},
        {"GET", "/v1/maps/{map}/objects/{id}", Role::kRead, &HttpRoutes::getObject},
        {"GET", "/v1/maps/{map}/objects", Role::kRead, &HttpRoutes::listObjects},
        {"POST", "/v1/maps/{map}/objects", Role::kRead, &HttpRoutes::listObjects},
        {"GET", "/v1/maps/{map}/nearest", Role::kRead, &HttpRoutes::nearest},
        {"POST", "/v1/maps/{map}/nearest", Role::kRead, &HttpRoutes::nearest},
        {"GET", "/v1/maps/{map}/near", Role::kRead, &HttpRoutes::near},
        {"POST", "/v1/maps/{map}/near", Role::kRead, &HttpRoutes::near},
        {"GET", "/v1/maps/{map}/on", Role::kRead, &HttpRoutes::on},
        {"POST", "/v1/maps/{map}/on", Role::kRead, &HttpRoutes::on},
        {"GET", "/v1/maps/{map}/changes", Role::kRead, &HttpRoutes::changes},
        {"GET", "/v1/maps/{map}/subscriptions", Role::kRead, &HttpRoutes::listSubscriptions},
        {"POST", "/v1/maps/{map}/subscriptions", Role::kRead, &HttpRoutes::createSubscription},
        {"GET", "/v1/maps/{map}/subscriptions/{name}", Role::kRead, &HttpRoutes::getSubscription},
        {"DELETE", "/v1/maps/{map}/subscriptions/{name}", Role::kRead, &HttpRoutes::deleteSubscription},
        {"GET", "/v1/maps/{map}/subscriptions/{name}/events", Role::kRead, &HttpRoutes::subscriptionEvents,
         "a subscription's event stream"},
        {"POST", "/v1/maps/{map}/changes", Role::kRead, &HttpRoutes::changes},
    };
    for (Route& r : all) r.segments = pathSegments(r.pattern);
    return all;
  }();
  return table;
}

HttpResult HttpRoutes::route(const HttpRequest& request, const ParsedTarget& target) const {
  // Under /v1/ a doubled or trailing slash is no matter; other paths match
  // exactly (a proxy's rule for /metrics is not passed by //metrics).
  const bool api = target.path == "/v1" || target.path.starts_with("/v1/");
  const std::vector<std::string_view> segments = pathSegments(target.path);
  const std::string_view method = request.method == "HEAD" ? std::string_view("GET") : request.method;
  std::string allow;  // the methods of the routes with this path
  for (const Route& r : routes()) {
    RouteMatch match{request, target, {}, {}, {}};
    if (api != r.pattern.starts_with("/v1/")) continue;
    if (api ? !matches(r.segments, segments, match) : r.pattern != target.path) continue;
    if (r.method != method) {
      allow += (allow.empty() ? "" : ", ") + std::string(r.method);
      continue;
    }
    if (r.role) {
      const std::string what = r.what.empty() ? request.method + " " + target.path : std::string(r.what);
      if (auto refused = refuse(request, *r.role, what)) return *refused;
    }
    return (this->*r.handler)(match);
  }
  if (!allow.empty()) return methodNotAllowed(allow);
  if (api) return errorResponse(Status::NotFound("no such endpoint: " + target.path + " (see docs/HTTP.md)"));
  return dashboardFile(request, target.path);
}

HttpResponse HttpRoutes::dashboardFile(const HttpRequest& request, const std::string& path) const {
  if (request.method != "GET" && request.method != "HEAD") return methodNotAllowed("GET");
  const std::string_view file = path == "/" ? std::string_view("/index.html") : std::string_view(path);
  for (const WebAsset& asset : webAssets()) {
    if (asset.path != file) continue;
    HttpResponse r;
    r.content_type = contentTypeOf(asset.path);
    r.body = std::string(asset.body);
    r.headers.emplace_back("Cache-Control", "no-cache");
    return r;
  }
  return errorResponse(Status::NotFound("no such page: " + path + " (the API is under /v1/, see docs/HTTP.md)"));
}

HttpResult HttpRoutes::healthz(const RouteMatch&) const {
  const bool serving = serving_();
  google::protobuf::Struct body;
  (*body.mutable_fields())["status"].set_string_value(serving ? "SERVING" : "NOT_SERVING");
  HttpResponse r;
  r.status = serving ? 200 : 503;
  r.body = toJson(body);
  return r;
}

HttpResult HttpRoutes::metrics(const RouteMatch&) const { return metricsResponse(); }

namespace {

constexpr std::size_t kEventsPerWrite = 256;

std::string sseEventName(const v1::ChangeEvent&) { return "change"; }

// "inside", "enter", "exit", "synced": a browser listens to the ones it needs.
std::string sseEventName(const v1::SubscriptionEvent& e) {
  std::string name = v1::SubscriptionEvent::Kind_Name(e.kind());
  std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return std::tolower(c); });
  return name;
}

// `messages` as Server-Sent Events. The id goes on a version's last event
// only, so that a client's Last-Event-ID names a version it has received
// completely.
template <class Message>
std::string sseText(const std::vector<Message>& messages) {
  std::string out;
  for (std::size_t i = 0; i < messages.size(); ++i) {
    out += "event: " + sseEventName(messages[i]) + "\n";
    const bool last_of_version = i + 1 == messages.size() || messages[i + 1].map_version() != messages[i].map_version();
    if (last_of_version) out += "id: " + std::to_string(messages[i].map_version()) + "\n";
    out += "data: " + toJson(messages[i]) + "\n\n";
  }
  return out;
}

template <class Message>
EventStreamRequest sseStream(EventFeed<Message> feed, std::string title) {
  EventStreamRequest r{std::move(feed.map), std::move(title), feed.after_version, sseText(feed.first), {}};
  r.read = [read = std::move(feed.read)](std::uint64_t& after, std::string& out) -> Status {
    std::vector<Message> messages;
    SEMMAP_RETURN_IF_ERROR(read(after, kEventsPerWrite, messages));
    out += sseText(messages);
    return Status::Ok();
  };
  return r;
}

}  // namespace

// Event streams are the one answer that is not a response.
HttpResult HttpRoutes::events(const RouteMatch& m) const {
  StatusOr<v1::WatchRequest> watch = watchFromParams(m.target, m.map, m.request.last_event_id);
  if (!watch.ok()) return errorResponse(watch.status());
  StatusOr<WatchStart> start = api_.watch(*watch);
  if (!start.ok()) return errorResponse(start.status());
  const std::string title =
      "semmap change events of map '" + start->map->name() + "' after version " + std::to_string(start->after_version);
  return sseStream(std::move(*start), title);
}

HttpResult HttpRoutes::subscriptionEvents(const RouteMatch& m) const {
  StatusOr<v1::SubscribeRequest> subscribe = subscribeFromParams(m.target, m.map, m.name, m.request.last_event_id);
  if (!subscribe.ok()) return errorResponse(subscribe.status());
  StatusOr<SubscribeStart> start = api_.subscribe(*subscribe);
  if (!start.ok()) return errorResponse(start.status());
  const std::string title = "semmap subscription '" + m.name + "' of map '" + start->map->name() + "' after version " +
                            std::to_string(start->after_version);
  return sseStream(std::move(*start), title);
}

HttpResult HttpRoutes::listSubscriptions(const RouteMatch& m) const {
  v1::ListSubscriptionsRequest request;
  request.set_map(m.map);
  v1::ListSubscriptionsResponse response;
  return timed(metrics_, "ListSubscriptions", response, [&]() -> Status {
    SEMMAP_RETURN_IF_ERROR(noParams(m));
    return api_.listSubscriptions(request, &response);
  });
}

HttpResult HttpRoutes::createSubscription(const RouteMatch& m) const {
  v1::Subscription response;
  return timed(
      metrics_, "CreateSubscription", response,
      [&]() -> Status {
        SEMMAP_RETURN_IF_ERROR(noParams(m));
        v1::CreateSubscriptionRequest request;
        request.set_map(m.map);
        SEMMAP_ASSIGN_OR_RETURN(*request.mutable_subscription(), fromJsonBody<v1::Subscription>(m.request));
        return api_.createSubscription(request, &response);
      },
      201);
}

HttpResult HttpRoutes::getSubscription(const RouteMatch& m) const {
  v1::GetSubscriptionRequest request;
  request.set_map(m.map);
  request.set_name(m.name);
  v1::Subscription response;
  return timed(metrics_, "GetSubscription", response, [&]() -> Status {
    SEMMAP_RETURN_IF_ERROR(noParams(m));
    return api_.getSubscription(request, &response);
  });
}

HttpResult HttpRoutes::deleteSubscription(const RouteMatch& m) const {
  v1::DeleteSubscriptionRequest request;
  request.set_map(m.map);
  request.set_name(m.name);
  v1::DeleteSubscriptionResponse response;
  return timed(metrics_, "DeleteSubscription", response, [&]() -> Status {
    SEMMAP_RETURN_IF_ERROR(noParams(m));
    return api_.deleteSubscription(request);
  });
}

HttpResult HttpRoutes::listMaps(const RouteMatch& m) const {
  v1::ListMapsResponse response;
  return timed(metrics_, "ListMaps", response, [&]() -> Status {
    SEMMAP_RETURN_IF_ERROR(noParams(m));
    return api_.listMaps(&response);
  });
}

HttpResult HttpRoutes::createMap(const RouteMatch& m) const {
  v1::MapInfo response;
  return timed(
      metrics_, "CreateMap", response,
      [&]() -> Status {
        SEMMAP_RETURN_IF_ERROR(noParams(m));
        SEMMAP_ASSIGN_OR_RETURN(const v1::CreateMapRequest create, fromJsonBody<v1::CreateMapRequest>(m.request));
        return api_.createMap(create, &response);
      },
      201);
}

HttpResult HttpRoutes::getMap(const RouteMatch& m) const {
  v1::GetMapRequest get_map;
  get_map.set_name(m.map);
  v1::MapInfo response;
  return timed(metrics_, "GetMap", response, [&]() -> Status {
    SEMMAP_RETURN_IF_ERROR(noParams(m));
    return api_.getMap(get_map, &response);
  });
}

HttpResult HttpRoutes::updateMap(const RouteMatch& m) const {
  v1::MapInfo response;
  return timed(metrics_, "UpdateMap", response, [&]() -> Status {
    SEMMAP_RETURN_IF_ERROR(noParams(m));
    SEMMAP_ASSIGN_OR_RETURN(v1::UpdateMapRequest update, fromJsonBody<v1::UpdateMapRequest>(m.request));
    if (!update.name().empty() && update.name() != m.map) {
      return Status::InvalidArgument("the body's map '" + update.name() + "' differs from the path's map '" + m.map +
                                     "'");
    }
    update.set_name(m.map);
    return api_.updateMap(update, &response);
  });
}

HttpResult HttpRoutes::deleteMap(const RouteMatch& m) const {
  v1::DeleteMapRequest remove;
  remove.set_name(m.map);
  v1::DeleteMapResponse response;
  return timed(metrics_, "DeleteMap", response, [&]() -> Status {
    SEMMAP_RETURN_IF_ERROR(noParams(m));
    return api_.deleteMap(remove);
  });
}

HttpResult HttpRoutes::exportMap(const RouteMatch& m) const {
  v1::ExportMapRequest request;
  request.set_name(m.map);
  v1::ExportMapResponse response;
  HttpResponse r = timed(metrics_, "ExportMap", response, [&]() -> Status {
    const Params p(m.target, {"include_tentative", "local_frame"});
    SEMMAP_RETURN_IF_ERROR(p.checkNames());
    SEMMAP_ASSIGN_OR_RETURN(const std::optional<bool> tentative, p.boolean("include_tentative"));
    SEMMAP_ASSIGN_OR_RETURN(const std::optional<bool> local_frame, p.boolean("local_frame"));
    request.set_include_tentative(tentative.value_or(false));
    request.set_local_frame(local_frame.value_or(false));
    return api_.exportMap(request, &response);
  });
  if (r.status != 200) return r;
  r.content_type = "application/geo+json";
  r.body = response.geojson();
  return r;
}

HttpResult HttpRoutes::getObject(const RouteMatch& m) const {
  v1::Object response;
  return timed(metrics_, "GetObject", response, [&]() -> Status {
    const Params p(m.target, {"representations"});
    SEMMAP_RETURN_IF_ERROR(p.checkNames());
    v1::GetObjectRequest one;
    one.set_map(m.map);
    SEMMAP_ASSIGN_OR_RETURN(const std::uint64_t id, parseCount(m.id, "object id"));
    one.set_id(id);
    SEMMAP_RETURN_IF_ERROR(fillRepresentations(p, one.mutable_representations()));
    return api_.getObject(one, &response);
  });
}

HttpResult HttpRoutes::listObjects(const RouteMatch& m) const {
  v1::ListObjectsResponse response;
  return query<v1::ListObjectsRequest>(metrics_, m, "ListObjects", response, listObjectsFromParams,
                                       [&](const v1::ListObjectsRequest& q) { return api_.listObjects(q, &response); });
}

HttpResult HttpRoutes::nearest(const RouteMatch& m) const {
  v1::NearestResponse response;
  return query<v1::NearestRequest>(metrics_, m, "Nearest", response, nearestFromParams,
                                   [&](const v1::NearestRequest& q) { return api_.nearest(q, &response); });
}

HttpResult HttpRoutes::near(const RouteMatch& m) const {
  v1::PairsResponse response;
  return query<v1::NearRequest>(metrics_, m, "Near", response, nearFromParams,
                                [&](const v1::NearRequest& q) { return api_.near(q, &response); });
}

HttpResult HttpRoutes::on(const RouteMatch& m) const {
  v1::PairsResponse response;
  return query<v1::OnRequest>(metrics_, m, "On", response, onFromParams,
                              [&](const v1::OnRequest& q) { return api_.on(q, &response); });
}

HttpResult HttpRoutes::changes(const RouteMatch& m) const {
  v1::ListChangesResponse response;
  return query<v1::ListChangesRequest>(metrics_, m, "ListChanges", response, changesFromParams,
                                       [&](const v1::ListChangesRequest& q) { return api_.listChanges(q, &response); });
}

HttpResponse HttpRoutes::metricsResponse() const {
  std::vector<std::pair<std::string, MapStats>> maps;
  for (const auto& map : maps_.list()) maps.emplace_back(map->name(), map->stats());
  HttpResponse r;
  r.content_type = "text/plain; version=0.0.4; charset=utf-8";
  r.body = metrics_.render(maps);
  return r;
}

}  // namespace semmap::server
