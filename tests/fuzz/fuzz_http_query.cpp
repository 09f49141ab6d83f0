// Fuzzes the query strings of the HTTP API's GET forms (docs/HTTP.md). The
// input is a request target ("/v1/maps/default/near?label=cup&to=table&within=1").
// Two paths:
//  1. HttpRoutes::handle() as semmapd runs it (routing, parameters, MapApi,
//     JSON answers) over a real MapRegistry with an empty in-memory map
//     "default";
//  2. parseTarget() and every *FromParams() builder, then filterFromProto()
//     with the server's QueryLimits and the core queries MapApi runs, over a
//     small fixed map of objects, so that region and label matching run too.
// Every answer must be a response with a JSON body (errors included); every
// error must name what was wrong.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <variant>

#include "auth.h"
#include "config.h"
#include "convert.h"
#include "fuzz_check.h"
#include "http_routes.h"
#include "map_api.h"
#include "map_registry.h"
#include "metrics.h"
#include "semmap/core/queries.h"
#include "semmap/core/shapes.h"
#include "utf8.h"

using namespace semmap;
using namespace semmap::server;

namespace {

// An axis-aligned box of points (2 cm grid) labelled `label`.
MapObject box(const std::string& label, Eigen::Vector3f min, Eigen::Vector3f max, double likelihood) {
  Cloud points;
  constexpr float kStep = 0.02f;  // m
  for (float x = min.x(); x <= max.x(); x += kStep) {
    for (float y = min.y(); y <= max.y(); y += kStep) {
      for (float z : {min.z(), max.z()}) points.emplace_back(x, y, z);
    }
  }
  MapObject o;
  o.label = label;
  o.label_scores[label] = 1.0;
  o.shapes = computeShapes(points);
  o.likelihood = likelihood;
  o.seen_by["robot-1"] = Sighting{1.0, 2.0, 3};
  return o;
}

// A table with a mug and a book on it, a chair beside it.
const ObjectMap& fixedMap() {
  static const ObjectMap map = [] {
    ObjectMap m;
    m.insert(box("Table", {0.0f, 0.0f, 0.0f}, {1.2f, 0.8f, 0.75f}, 0.9));
    m.insert(box("Mug", {0.3f, 0.3f, 0.75f}, {0.38f, 0.38f, 0.85f}, 0.7));
    m.insert(box("Book", {0.7f, 0.2f, 0.75f}, {0.9f, 0.5f, 0.78f}, 0.4));
    m.insert(box("Chair", {1.4f, 0.1f, 0.0f}, {1.9f, 0.6f, 0.9f}, 0.6));
    return m;
  }();
  return map;
}

// The semmapd parts HttpRoutes needs, built once: maps in memory only.
struct Server {
  ServerConfig config;
  MapRegistry maps{config.mapper, LiveMapOptions{}};
  MapApi api{maps, config};
  Metrics metrics;
  Authorizer auth{{}};
  HttpRoutes routes{api, maps, metrics, auth, [] { return true; }};
  Server() { (void)maps.create("default"); }
};

void checkError(const Status& status) {
  SEMMAP_FUZZ_CHECK(status.ok() || !status.message().empty(), "an error without a message (code %s)",
                    statusCodeName(status.code()));
}

// What MapApi does with each request message, on the fixed map.
void runQueries(const ParsedTarget& target) {
  const QueryLimits limits;
  const LabelPolicy labels = LabelPolicy::defaults();
  const ObjectMap& map = fixedMap();
  const auto filter = [&](const v1::ObjectFilter& f, const char* what) {
    StatusOr<ObjectFilter> out = filterFromProto(f, what, limits);
    checkError(out.status());
    return out;
  };
  if (auto r = listObjectsFromParams(target, "default"); r.ok()) {
    checkError(representationsFromProto(r->representations()).status());
    if (auto f = filter(r->filter(), "filter"); f.ok()) {
      auto found = findObjects(map, labels, *f);
      SEMMAP_FUZZ_CHECK(found.ok(), "findObjects rejects a validated filter: %s", found.status().message().c_str());
      SEMMAP_FUZZ_CHECK(!f->limit || found->size() <= f->limit, "%zu objects over the limit %zu", found->size(),
                        f->limit);
    }
  } else {
    checkError(r.status());
  }
  if (auto r = nearestFromParams(target, "default"); r.ok()) {
    if (auto f = filter(r->filter(), "filter"); f.ok()) {
      auto found = nearestObjects(map, labels, {r->point().x(), r->point().y()}, r->k(), *f);
      checkError(found.status());
      if (found.ok()) {
        SEMMAP_FUZZ_CHECK(found->size() <= r->k(), "%zu neighbours for k = %u", found->size(), r->k());
        for (const Neighbour& n : *found) SEMMAP_FUZZ_CHECK(n.distance_m >= 0.0, "distance %f", n.distance_m);
      }
    }
  } else {
    checkError(r.status());
  }
  if (auto r = nearFromParams(target, "default"); r.ok()) {
    auto subject = filter(r->subject(), "subject");
    auto reference = filter(r->reference(), "reference");
    if (subject.ok() && reference.ok()) {
      auto pairs = nearPairs(map, labels, *subject, *reference, r->within_m());
      checkError(pairs.status());
      if (pairs.ok()) {
        for (const ObjectPair& p : *pairs) {
          SEMMAP_FUZZ_CHECK(p.a != p.b && p.distance_m <= r->within_m(), "pair %llu-%llu at %f for within %f",
                            static_cast<unsigned long long>(p.a.value), static_cast<unsigned long long>(p.b.value),
                            p.distance_m, r->within_m());
        }
      }
    }
  } else {
    checkError(r.status());
  }
  if (auto r = onFromParams(target, "default"); r.ok()) {
    auto subject = filter(r->subject(), "subject");
    auto support = filter(r->support(), "support");
    if (subject.ok() && support.ok()) checkError(onPairs(map, labels, *subject, *support).status());
  } else {
    checkError(r.status());
  }
  if (auto r = changesFromParams(target, "default"); r.ok()) {
    if (auto f = filter(r->filter(), "filter"); f.ok()) {
      for (const auto& [id, object] : map.objects()) (void)f->matches(object, labels);
    }
  } else {
    checkError(r.status());
  }
  if (auto r = watchFromParams(target, "default", ""); r.ok()) {
    (void)filter(r->filter(), "filter");
  } else {
    checkError(r.status());
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static Server* server = new Server;  // never destroyed: libFuzzer exits without unwinding
  const std::string target(reinterpret_cast<const char*>(data), size);

  HttpRequest request;
  request.method = "GET";
  request.target = target;
  const HttpResult result = server->routes.handle(request);
  if (const auto* response = std::get_if<HttpResponse>(&result)) {
    SEMMAP_FUZZ_CHECK(response->status >= 200 && response->status < 600, "HTTP status %d", response->status);
    SEMMAP_FUZZ_CHECK(response->status < 400 || response->body.find("\"message\"") != std::string::npos,
                      "error %d without a message: %s", response->status, response->body.c_str());
    // JSON is UTF-8 (RFC 8259): clients' parsers reject anything else.
    if (response->content_type == "application/json") {
      SEMMAP_FUZZ_CHECK(!response->body.empty() && isUtf8(response->body), "status %d: the JSON body is %s",
                        response->status, response->body.empty() ? "empty" : "not UTF-8");
    }
  }

  const StatusOr<ParsedTarget> parsed = parseTarget(target);
  if (!parsed.ok()) {
    checkError(parsed.status());
    return 0;
  }
  runQueries(*parsed);
  return 0;
}
