// The HTTP/JSON API of semmapd (docs/HTTP.md), independent of the socket
// code: a parsed request in, a response (or an event stream to open) out.
// Bodies are semmap.v1 messages in protobuf's JSON mapping; query
// parameters of the GET forms build the same request messages. Everything
// is answered by MapApi, as gRPC is.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

#include "auth.h"
#include "map_api.h"
#include "metrics.h"
#include "semmap/core/status.h"

namespace semmap::server {

struct HttpRequest {
  std::string method;  // "GET", "POST", ...
  std::string target;  // path and query: "/v1/maps/default/objects?label=cup"
  std::string body;
  std::string last_event_id;  // the Last-Event-ID header, for event streams
  std::string authorization;  // the Authorization header ("Bearer TOKEN")
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;  // extra ones (Allow, Cache-Control)
};

// A Server-Sent Events stream to start instead of a response: the events
// `first`, then those read from the map's log as they arrive.
struct EventStreamRequest {
  std::shared_ptr<LiveMap> map;  // its event log wakes the stream
  std::string title;             // a comment in the stream's first lines
  std::uint64_t after_version = 0;
  std::string first;
  // Appends the text of the events of the versions after `after`, as
  // EventFeed::read does for messages.
  std::function<Status(std::uint64_t& after, std::string& out)> read;
};

using HttpResult = std::variant<HttpResponse, EventStreamRequest>;

// The path and the decoded query parameters of a request target
// ("/a/b?x=1&x=2&y=%20" -> "/a/b", {x: [1, 2], y: [" "]}). INVALID_ARGUMENT
// for a malformed %-escape and for text that is not UTF-8 (before or after
// decoding), as protobuf strings must be.
struct ParsedTarget {
  std::string path;
  std::map<std::string, std::vector<std::string>> params;
};
StatusOr<ParsedTarget> parseTarget(std::string_view target);

// The request messages the GET forms build from query parameters (exposed
// for tests and fuzzing). `map` is the path's map name.
StatusOr<v1::ListObjectsRequest> listObjectsFromParams(const ParsedTarget& t, const std::string& map);
StatusOr<v1::NearestRequest> nearestFromParams(const ParsedTarget& t, const std::string& map);
StatusOr<v1::NearRequest> nearFromParams(const ParsedTarget& t, const std::string& map);
StatusOr<v1::OnRequest> onFromParams(const ParsedTarget& t, const std::string& map);
StatusOr<v1::ListChangesRequest> changesFromParams(const ParsedTarget& t, const std::string& map);
// The SSE form of Subscribe: after_version, inside; Last-Event-ID as for watchFromParams.
StatusOr<v1::SubscribeRequest> subscribeFromParams(const ParsedTarget& t, const std::string& map,
                                                   const std::string& name, const std::string& last_event_id);
StatusOr<v1::WatchRequest> watchFromParams(const ParsedTarget& t, const std::string& map,
                                           const std::string& last_event_id);

// A message in protobuf's JSON mapping: field names as in the .proto, every
// field present.
std::string toJson(const google::protobuf::Message& message);
// The error body {"error": {"code", "status", "message"}}; `http_status`
// 0 = the one of the status code.
HttpResponse errorResponse(const Status& status, int http_status = 0);
int httpStatusOf(StatusCode code);

// A file of the dashboard (clients/web), built into the binary.
struct WebAsset {
  std::string_view path;  // "/index.html"
  std::string_view body;
};
const std::vector<WebAsset>& webAssets();  // generated at build time (web_assets.cpp)

struct RouteMatch;  // a request matched to one of HttpRoutes' routes (http_routes.cpp)

class HttpRoutes {
 public:
  // `serving` tells /healthz whether the server still takes requests.
  HttpRoutes(const MapApi& api, const MapRegistry& maps, Metrics& metrics, const Authorizer& auth,
             std::function<bool()> serving)
      : api_(api), maps_(maps), metrics_(metrics), auth_(auth), serving_(std::move(serving)) {}

  HttpResult handle(const HttpRequest& request) const;

 private:
  // An endpoint: a method on a path pattern, the role it needs (none:
  // anyone) and its handler.
  struct Route {
    std::string_view method;
    std::string_view pattern;  // "/v1/maps/{map}/objects/{id}": {map} and {id} match any one segment
    std::optional<Role> role;
    HttpResult (HttpRoutes::*handler)(const RouteMatch&) const;
    std::string_view what = {};  // what a refusal names; empty: the method and path
    std::vector<std::string_view> segments = {};  // the pattern's, split once by routes()
  };
  static const std::vector<Route>& routes();
  HttpResult route(const HttpRequest& request, const ParsedTarget& target) const;
  HttpResponse dashboardFile(const HttpRequest& request, const std::string& path) const;
  // The handlers, one per endpoint.
  HttpResult healthz(const RouteMatch& m) const;
  HttpResult metrics(const RouteMatch& m) const;
  HttpResult events(const RouteMatch& m) const;
  HttpResult listMaps(const RouteMatch& m) const;
  HttpResult createMap(const RouteMatch& m) const;
  HttpResult getMap(const RouteMatch& m) const;
  HttpResult deleteMap(const RouteMatch& m) const;
  HttpResult exportMap(const RouteMatch& m) const;
  HttpResult updateMap(const RouteMatch& m) const;
  HttpResult getObject(const RouteMatch& m) const;
  HttpResult listObjects(const RouteMatch& m) const;
  HttpResult nearest(const RouteMatch& m) const;
  HttpResult near(const RouteMatch& m) const;
  HttpResult on(const RouteMatch& m) const;
  HttpResult changes(const RouteMatch& m) const;
  HttpResult subscriptionEvents(const RouteMatch& m) const;
  HttpResult listSubscriptions(const RouteMatch& m) const;
  HttpResult createSubscription(const RouteMatch& m) const;
  HttpResult getSubscription(const RouteMatch& m) const;
  HttpResult deleteSubscription(const RouteMatch& m) const;
  // The error response when the request may not do `what` (needs `role`).
  std::optional<HttpResponse> refuse(const HttpRequest& request, Role role, std::string_view what) const;
  HttpResponse metricsResponse() const;

  const MapApi& api_;
  const MapRegistry& maps_;
  Metrics& metrics_;
  const Authorizer& auth_;
  std::function<bool()> serving_;
};

}  // namespace semmap::server
