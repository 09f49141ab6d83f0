#include "remote_commands.h"

#include <google/protobuf/util/json_util.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cli_args.h"
#include "region_text.h"
#include "remote_replay.h"
#include "semmap/client/client.h"
#include "semmap/storage/geojson.h"

namespace semmap::tools {

const char* const kRemoteUsage = R"(commands for a running semmapd (global options: --server HOST:PORT, default
127.0.0.1:50051; --map NAME, default: the server's default map "default"; --token TOKEN, or the
environment variable SEMMAP_TOKEN, for a server with access control; for a server with TLS:
--tls-ca FILE, the CA certificate(s) that signed the server's, and for mutual TLS --tls-cert FILE
--tls-key FILE, this client's certificate and key):
  semmapctl replay DIR [--robot ID] [--rate HZ] [--window N] [--detections FILE] [--max-frames N]
                 [--first K] [--every N] [--quiet]
      Streams a dataset folder to the server (depth PNGs as they are), as fast
      as it acknowledges (at most N frames ahead, default 4) or at HZ frames/s.
      --first/--every send frames K, K+N, K+2N, ... (e.g. two robots sharing a
      sequence: --robot a --every 2 and --robot b --first 1 --every 2).
  semmapctl objects [--label L[,L...]] [--min-likelihood P] [--seen-by ROBOT] [--limit N]
                  [--box XMIN,YMIN,XMAX,YMAX | --circle X,Y,R | --polygon X1,Y1,X2,Y2,X3,Y3[,...]]
                  [--region-test centroid|intersects|within] [--include-tentative] [--json]
      Lists confirmed objects (ascending id; tentative ones too with
      --include-tentative). --json prints a JSON array with every
      representation except the point cloud.
  semmapctl get ID [--cloud] [--json]
  semmapctl nearest LABEL --x X --y Y [-k K] [--min-likelihood P] [--json]
  semmapctl near LABEL --to LABEL --within METRES [--min-likelihood P] [--json]
      e.g. semmapctl near cup --to "coffee machine" --within 1.5
  semmapctl on [LABEL] --support LABEL|ID [--min-likelihood P] [--json]
      (--min-likelihood applies to both sides of near and on)
      e.g. semmapctl on --support 3 (everything on object 3), semmapctl on Mug --support Table
  semmapctl watch [--label L[,L...]] [--after-version V] [--count N] [--include-tentative] [--json]
      Prints change events as they happen (resumes after map version V): of
      the confirmed map, or of every object with --include-tentative.
  semmapctl watch (--on LABEL|ID | --near LABEL|ID --within METRES) [--label L[,L...]] [--name NAME]
                [--inside] [--after-version V] [--count N] [--json]
  semmapctl watch --subscription NAME [--inside] [--after-version V] [--count N] [--json]
      A standing query: ENTER when an object (--label, default any) comes to
      be on the support / near the reference, EXIT when it no longer is.
      It is stored on the server as subscription NAME (default: made of the
      query, e.g. mug-on-table), so running the same command again with
      --after-version V resumes it without missing an event; --inside first
      prints what satisfies it now. --count N ends after N INSIDE / ENTER /
      EXIT events.
  semmapctl subscriptions [--json] | unsubscribe NAME
  semmapctl changes (--after-version V | --after-time UNIX_S) [--label L[,L...]] [--limit N]
                  [--include-tentative] [--json]
      What changed since a map version or a time, from the server's change log
      (--json: one JSON array of the events).
  semmapctl export --out FILE.geojson [--local-frame]
      One map as GeoJSON (readable by semmapctl eval): WGS84 longitude /
      latitude for a georeferenced map (RFC 7946, what GIS tools read), map-
      frame metres for a local one or with --local-frame.
  semmapctl export --format sqlite --out FILE.db   (a consistent backup of every map: semmapd --db FILE serves it)
  semmapctl maps [--json] | create-map NAME [--origin LAT,LON[,ALT] [--heading DEG]] | delete-map NAME
  semmapctl georeference NAME (--origin LAT,LON[,ALT] [--heading DEG] | --clear)
      Where the map lies on the Earth: its origin (WGS84 degrees, altitude in
      metres above the ellipsoid, default 0) and the compass heading of its x
      axis (degrees clockwise from north, default 0: x points north).
  semmapctl robots [--json]
      Per-robot frames, rejected frames, last frame time and lag of the map
      (the lag is "-" for frames not stamped with Unix time).
)";

namespace {

const std::set<std::string> kGlobalOptions = {"--server", "--map", "--token", "--tls-ca", "--tls-cert", "--tls-key"};

std::set<std::string> with(std::set<std::string> extra) {
  extra.insert(kGlobalOptions.begin(), kGlobalOptions.end());
  return extra;
}

StatusOr<client::Client> connect(const Args& args) {
  client::ClientOptions options;
  options.server = args.get("--server", client::ClientOptions::kDefaultServer);
  options.map = args.get("--map");
  // A token on the command line shows in the process list: prefer the
  // environment.
  const char* from_environment = std::getenv("SEMMAP_TOKEN");
  options.token = args.get("--token", from_environment ? from_environment : "");
  if (args.has("--tls-ca") || args.has("--tls-cert") || args.has("--tls-key")) {
    SEMMAP_RETURN_IF_ERROR(
        client::useTlsFiles(options, args.get("--tls-ca"), args.get("--tls-cert"), args.get("--tls-key")));
  }
  return client::Client(options);
}

std::vector<std::string> splitLabels(const std::string& text) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t comma = text.find(',', start);
    const std::string part = text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    if (!part.empty()) out.push_back(part);
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

// A filter of labels or, for a number, of that object id.
v1::ObjectFilter labelOrIdFilter(const std::string& text) {
  v1::ObjectFilter f;
  if (auto id = parseCount(text, "id"); id.ok()) {
    f.add_ids(*id);
    return f;
  }
  return client::labelFilter(splitLabels(text));
}

// protobuf's own JSON mapping, keys sorted, so two dumps of one state compare
// equal as text.
nlohmann::json toJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string text;
  (void)google::protobuf::util::MessageToJsonString(message, &text, options);
  return nlohmann::json::parse(text);
}

void printJson(const nlohmann::json& json) { std::printf("%s\n", json.dump(1).c_str()); }

std::string objectRow(const v1::Object& o) {
  char line[256];
  std::snprintf(line, sizeof line, "%5llu  %-18s %5.2f  %2u/%-2u  (%6.2f, %6.2f)  %4.2f x %4.2f  %5.2f..%5.2f  %6u",
                static_cast<unsigned long long>(o.id()), o.label().c_str(), o.likelihood().value(),
                o.likelihood().hits(), o.likelihood().misses(), o.centroid_2d().x(), o.centroid_2d().y(),
                o.obb().length_m(), o.obb().width_m(), o.z_range().min_m(), o.z_range().max_m(), o.point_count());
  return line;
}

constexpr const char* kObjectHeader =
    "   ID  LABEL                  L  HIT/MISS  CENTRE (x, y) m    SIZE m        Z m           POINTS";

int printObjects(const google::protobuf::RepeatedPtrField<v1::Object>& objects, bool json) {
  if (json) {
    nlohmann::json array = nlohmann::json::array();
    for (const v1::Object& o : objects) array.push_back(toJson(o));
    printJson(array);
    return 0;
  }
  std::printf("%s\n", kObjectHeader);
  for (const v1::Object& o : objects) std::printf("%s\n", objectRow(o).c_str());
  std::printf("%d object%s\n", objects.size(), objects.size() == 1 ? "" : "s");
  return 0;
}

int printPairs(const v1::PairsResponse& pairs, const char* relation, const char* distance_name, bool json) {
  if (json) {
    printJson(toJson(pairs));
    return 0;
  }
  for (const v1::ObjectPair& p : pairs.pairs()) {
    std::printf("%s %llu %s %s %llu  (%s %.3f m)\n", p.subject().label().c_str(),
                static_cast<unsigned long long>(p.subject().id()), relation, p.reference().label().c_str(),
                static_cast<unsigned long long>(p.reference().id()), distance_name, p.distance_m());
  }
  std::printf("%d pair%s\n", pairs.pairs_size(), pairs.pairs_size() == 1 ? "" : "s");
  return 0;
}

int runReplayRemote(int argc, char** argv) {
  auto args = parseArgs(argc, argv, 2,
                        with({"--robot", "--rate", "--window", "--detections", "--max-frames", "--first", "--every"}),
                        {"--quiet"});
  if (!args.ok()) return fail(args.status());
  if (args->positional.size() != 1) return fail(Status::InvalidArgument("replay needs exactly one dataset folder"));
  RemoteReplayOptions options;
  options.map = args->get("--map");
  options.robot_id = args->get("--robot", options.robot_id);
  if (args->has("--rate")) {
    auto rate = parseNumber(args->get("--rate"), "--rate");
    if (!rate.ok() || *rate <= 0) return fail(Status::InvalidArgument("--rate needs a positive number of frames/s"));
    options.rate_hz = *rate;
  }
  for (auto [name, field] : {std::pair{"--window", &options.window}, std::pair{"--max-frames", &options.max_frames},
                             std::pair{"--first", &options.first}, std::pair{"--every", &options.stride}}) {
    if (!args->has(name)) continue;
    auto v = parseCount(args->get(name), name);
    if (!v.ok()) return fail(v.status());
    *field = *v;
  }
  if (options.window == 0) return fail(Status::InvalidArgument("--window needs at least 1"));
  if (options.stride == 0) return fail(Status::InvalidArgument("--every needs at least 1"));
  auto dataset = loadDataset(args->positional[0], args->get("--detections"));
  if (!dataset.ok()) return fail(dataset.status());
  auto connected = connect(*args);
  if (!connected.ok()) return fail(connected.status());
  const client::Client& client = *connected;
  if (Status up = client.waitForServer(5.0); !up.ok()) return fail(up);

  const bool quiet = args->flags.count("--quiet") > 0;
  const bool tty = isatty(STDERR_FILENO) != 0;
  const auto started = std::chrono::steady_clock::now();
  std::uint64_t objects = 0;
  options.on_reply = [&](std::size_t done, std::size_t total, const v1::IngestReply& reply) {
    objects += static_cast<std::uint64_t>(reply.changes().created_size());
    objects -= std::min<std::uint64_t>(objects, static_cast<std::uint64_t>(reply.changes().removed_size()));
    if (quiet || (!tty && done % 50 != 0 && done != total)) return;
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    constexpr int kBar = 30;
    const int filled = total ? static_cast<int>(kBar * done / total) : kBar;
    std::fprintf(stderr, "%s[%.*s%*s] %zu/%zu frames  %.1f frames/s  %llu objects%s", tty ? "\r" : "", filled,
                 "==============================", kBar - filled, "", done, total, s > 0 ? done / s : 0.0,
                 static_cast<unsigned long long>(objects), tty ? "" : "\n");
    if (tty && done == total) std::fprintf(stderr, "\n");
  };
  auto summary = replayToServer(*dataset, client, options);
  if (!summary.ok()) return fail(summary.status());
  auto info = client.getMap(options.map);
  std::printf(
      "replayed %zu frames in %.1f s (%.1f frames/s): %zu applied, %zu rejected; map '%s' now has %llu objects "
      "at version %llu\n",
      summary->frames_sent, summary->seconds, summary->seconds > 0 ? summary->frames_sent / summary->seconds : 0,
      summary->applied, summary->rejected, info.ok() ? info->name().c_str() : options.map.c_str(),
      info.ok() ? static_cast<unsigned long long>(info->object_count()) : 0ULL,
      static_cast<unsigned long long>(summary->map_version));
  if (!summary->timings.empty()) {
    double total_ms = 0.0, decode_ms = 0.0, commit_ms = 0.0;
    for (const v1::StageTimings& t : summary->timings) {
      total_ms += t.total_ms();
      decode_ms += t.decode_ms();
      commit_ms += t.commit_ms();
    }
    const auto n = static_cast<double>(summary->timings.size());
    std::printf("server time per frame: %.1f ms pipeline + %.1f ms decoding + %.1f ms database commit (mean)\n",
                total_ms / n, decode_ms / n, commit_ms / n);
  }
  for (const std::string& e : summary->first_errors) std::fprintf(stderr, "rejected: %s\n", e.c_str());
  return summary->applied == 0 && summary->frames_sent > 0 ? 1 : 0;
}

// --min-likelihood P, for every filter of a command.
Status applyMinLikelihood(const Args& args, std::initializer_list<v1::ObjectFilter*> filters) {
  if (!args.has("--min-likelihood")) return Status::Ok();
  SEMMAP_ASSIGN_OR_RETURN(const double p, parseNumber(args.get("--min-likelihood"), "--min-likelihood"));
  for (v1::ObjectFilter* f : filters) f->set_min_likelihood(p);
  return Status::Ok();
}

// --box / --circle / --polygon and --region-test, as the HTTP API's parameters.
Status applyRegion(const Args& args, v1::ObjectFilter* filter) {
  text::RegionText region;
  region.prefix = "--";
  for (auto [name, value] : {std::pair{"--box", &region.box}, std::pair{"--circle", &region.circle},
                             std::pair{"--polygon", &region.polygon}, std::pair{"--region-test", &region.test}}) {
    if (args.has(name)) *value = args.get(name);
  }
  return text::fillRegion(region, filter);
}

int runObjects(int argc, char** argv) {
  auto args = parseArgs(
      argc, argv, 2,
      with({"--label", "--min-likelihood", "--seen-by", "--limit", "--box", "--circle", "--polygon", "--region-test"}),
      {"--json", "--include-tentative"});
  if (!args.ok()) return fail(args.status());
  if (!args->positional.empty()) return fail(Status::InvalidArgument("unexpected argument " + args->positional[0]));
  v1::ObjectFilter filter = client::labelFilter(splitLabels(args->get("--label")));
  filter.set_seen_by(args->get("--seen-by"));
  filter.set_include_tentative(args->flags.count("--include-tentative") > 0);
  if (Status s = applyMinLikelihood(*args, {&filter}); !s.ok()) return fail(s);
  if (Status s = applyRegion(*args, &filter); !s.ok()) return fail(s);
  if (args->has("--limit")) {
    auto n = parseCount(args->get("--limit"), "--limit");
    if (!n.ok()) return fail(n.status());
    filter.set_limit(static_cast<std::uint32_t>(*n));
  }
  auto connected = connect(*args);
  if (!connected.ok()) return fail(connected.status());
  auto response = connected->listObjects(filter);
  if (!response.ok()) return fail(response.status());
  return printObjects(response->objects(), args->flags.count("--json") > 0);
}

int runGet(int argc, char** argv) {
  auto args = parseArgs(argc, argv, 2, with({}), {"--json", "--cloud"});
  if (!args.ok()) return fail(args.status());
  if (args->positional.size() != 1) return fail(Status::InvalidArgument("get needs one object id"));
  auto id = parseCount(args->positional[0], "object id");
  if (!id.ok()) return fail(id.status());
  std::vector<v1::Representation> what;
  if (args->flags.count("--cloud")) {
    what = {v1::REPRESENTATION_POLYGON, v1::REPRESENTATION_OBB,        v1::REPRESENTATION_CENTROIDS,
            v1::REPRESENTATION_Z_RANGE, v1::REPRESENTATION_LIKELIHOOD, v1::REPRESENTATION_POINT_CLOUD};
  }
  auto connected = connect(*args);
  if (!connected.ok()) return fail(connected.status());
  auto object = connected->getObject(*id, what);
  if (!object.ok()) return fail(object.status());
  if (args->flags.count("--json")) {
    printJson(toJson(*object));
    return 0;
  }
  std::printf("%s\n%s\n", kObjectHeader, objectRow(*object).c_str());
  std::printf("footprint:");
  for (const v1::Point2& p : object->footprint().vertices()) std::printf(" (%.3f, %.3f)", p.x(), p.y());
  std::printf("\nobb: centre (%.3f, %.3f), %.3f x %.3f m, yaw %.3f rad\n", object->obb().center().x(),
              object->obb().center().y(), object->obb().length_m(), object->obb().width_m(), object->obb().yaw_rad());
  std::printf("centroid 3d: (%.3f, %.3f, %.3f)\nlikelihood window (oldest first): ", object->centroid_3d().x(),
              object->centroid_3d().y(), object->centroid_3d().z());
  for (bool hit : object->likelihood().window()) std::putchar(hit ? '+' : '-');
  std::printf("\nseen %.2f s .. %.2f s, %llu observations, version %llu\n", object->first_seen_s(),
              object->last_seen_s(), static_cast<unsigned long long>(object->total_observations()),
              static_cast<unsigned long long>(object->version()));
  for (const v1::RobotSighting& r : object->seen_by()) {
    std::printf("  by %s: %llu observations, %.2f s .. %.2f s\n", r.robot_id().c_str(),
                static_cast<unsigned long long>(r.observations()), r.first_seen_s(), r.last_seen_s());
  }
  if (object->has_cloud()) std::printf("point cloud: %u points\n", object->cloud().point_count());
  return 0;
}

int runNearest(int argc, char** argv) {
  auto args = parseArgs(argc, argv, 2, with({"--x", "--y", "-k", "--k", "--min-likelihood"}), {"--json"});
  if (!args.ok()) return fail(args.status());
  if (args->positional.size() > 1) return fail(Status::InvalidArgument("nearest takes at most one LABEL"));
  if (!args->has("--x") || !args->has("--y")) return fail(Status::InvalidArgument("nearest needs --x X --y Y"));
  auto x = parseNumber(args->get("--x"), "--x");
  auto y = parseNumber(args->get("--y"), "--y");
  if (!x.ok()) return fail(x.status());
  if (!y.ok()) return fail(y.status());
  auto k = parseCount(args->get("-k", args->get("--k", "1")), "-k");
  if (!k.ok()) return fail(k.status());
  v1::ObjectFilter filter =
      client::labelFilter(args->positional.empty() ? std::vector<std::string>{} : splitLabels(args->positional[0]));
  if (Status s = applyMinLikelihood(*args, {&filter}); !s.ok()) return fail(s);
  auto connected = connect(*args);
  if (!connected.ok()) return fail(connected.status());
  auto response = connected->nearest(*x, *y, static_cast<std::uint32_t>(*k), filter);
  if (!response.ok()) return fail(response.status());
  if (args->flags.count("--json")) {
    printJson(toJson(*response));
    return 0;
  }
  std::printf("%s  DISTANCE m\n", kObjectHeader);
  for (const v1::Neighbour& n : response->neighbours()) {
    std::printf("%s  %.3f\n", objectRow(n.object()).c_str(), n.distance_m());
  }
  return 0;
}

int runNear(int argc, char** argv) {
  auto args = parseArgs(argc, argv, 2, with({"--to", "--within", "--min-likelihood"}), {"--json"});
  if (!args.ok()) return fail(args.status());
  if (args->positional.size() != 1 || !args->has("--to") || !args->has("--within")) {
    return fail(Status::InvalidArgument("usage: near LABEL --to LABEL --within METRES"));
  }
  auto within = parseNumber(args->get("--within"), "--within");
  if (!within.ok()) return fail(within.status());
  v1::ObjectFilter subject = client::labelFilter(splitLabels(args->positional[0]));
  v1::ObjectFilter reference = client::labelFilter(splitLabels(args->get("--to")));
  if (Status s = applyMinLikelihood(*args, {&subject, &reference}); !s.ok()) return fail(s);
  auto connected = connect(*args);
  if (!connected.ok()) return fail(connected.status());
  auto response = connected->near(subject, reference, *within);
  if (!response.ok()) return fail(response.status());
  return printPairs(*response, "near", "distance", args->flags.count("--json") > 0);
}

int runOn(int argc, char** argv) {
  auto args = parseArgs(argc, argv, 2, with({"--support", "--min-likelihood"}), {"--json"});
  if (!args.ok()) return fail(args.status());
  if (args->positional.size() > 1 || !args->has("--support")) {
    return fail(Status::InvalidArgument("usage: on [LABEL] --support LABEL|ID"));
  }
  v1::ObjectFilter subject =
      client::labelFilter(args->positional.empty() ? std::vector<std::string>{} : splitLabels(args->positional[0]));
  v1::ObjectFilter support = labelOrIdFilter(args->get("--support"));
  if (Status s = applyMinLikelihood(*args, {&subject, &support}); !s.ok()) return fail(s);
  auto connected = connect(*args);
  if (!connected.ok()) return fail(connected.status());
  auto response = connected->on(subject, support);
  if (!response.ok()) return fail(response.status());
  return printPairs(*response, "on", "gap", args->flags.count("--json") > 0);
}

void printEvent(const v1::ChangeEvent& e, bool json) {
  if (json) {
    std::printf("%s\n", toJson(e).dump().c_str());
    return;
  }
  std::printf("v%-6llu %-8s %5llu  %-16s  L %.2f  (%.2f, %.2f)  by %s\n",
              static_cast<unsigned long long>(e.map_version()), v1::ChangeEvent::Kind_Name(e.kind()).c_str(),
              static_cast<unsigned long long>(e.object_id()), e.object().label().c_str(),
              e.object().likelihood().value(), e.object().centroid_2d().x(), e.object().centroid_2d().y(),
              e.robot_id().c_str());
}

int runSubscriptionWatch(const Args& args);

int runWatch(int argc, char** argv) {
  auto args = parseArgs(argc, argv, 2,
                        with({"--label", "--after-version", "--count", "--on", "--near", "--within", "--name",
                              "--subscription"}),
                        {"--json", "--include-tentative", "--inside"});
  if (!args.ok()) return fail(args.status());
  if (args->has("--on") || args->has("--near") || args->has("--subscription")) {
    if (args->flags.count("--include-tentative")) {
      return fail(Status::InvalidArgument("watch --on / --near follows confirmed objects; --include-tentative is for "
                                          "the change stream"));
    }
    return runSubscriptionWatch(*args);
  }
  if (args->has("--within") || args->has("--name") || args->flags.count("--inside")) {
    return fail(Status::InvalidArgument("--within, --name and --inside are for watch --on / --near / --subscription"));
  }
  v1::WatchRequest request;
  request.set_map(args->get("--map"));
  *request.mutable_filter() = client::labelFilter(splitLabels(args->get("--label")));
  request.mutable_filter()->set_include_tentative(args->flags.count("--include-tentative") > 0);
  if (args->has("--after-version")) {
    auto v = parseCount(args->get("--after-version"), "--after-version");
    if (!v.ok()) return fail(v.status());
    request.set_after_map_version(*v);
  }
  std::uint64_t limit = 0, seen = 0;
  if (args->has("--count")) {
    auto n = parseCount(args->get("--count"), "--count");
    if (!n.ok()) return fail(n.status());
    limit = *n;
  }
  const bool json = args->flags.count("--json") > 0;
  auto connected = connect(*args);
  if (!connected.ok()) return fail(connected.status());
  const Status ended = connected->watch(request, [&](const v1::ChangeEvent& e) {
    printEvent(e, json);
    std::fflush(stdout);
    return limit == 0 || ++seen < limit;
  });
  return ended.ok() ? 0 : fail(ended);
}

// A subscription name made of the query ("Mug-on-Table", "any-near-Box-0.3m"):
// the same command names the same subscription.
std::string subscriptionNameOf(const std::string& label, const std::string& relation, const std::string& reference,
                               const std::string& within) {
  std::string name = (label.empty() ? "any" : label) + "-" + relation + "-" + reference;
  if (!within.empty()) name += "-" + within + "m";
  for (char& c : name) {
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.';
    if (!ok) c = '_';  // the case stays: labels "Mug" and "mug" make different definitions
  }
  return name.substr(0, 64);
}

// The subscription --on / --near describe, created on the server (or found,
// if it exists with the same query): its name.
StatusOr<std::string> subscriptionOf(const Args& args, const client::Client& client) {
  if (args.has("--subscription")) {
    if (args.has("--on") || args.has("--near") || args.has("--label") || args.has("--name")) {
      return Status::InvalidArgument("watch --subscription NAME follows a stored subscription: it takes no --on, "
                                     "--near, --label or --name");
    }
    return args.get("--subscription");
  }
  if (args.has("--on") == args.has("--near")) {
    return Status::InvalidArgument("watch: give one of --on SUPPORT and --near REFERENCE --within METRES");
  }
  if (args.has("--near") != args.has("--within")) {
    return Status::InvalidArgument("watch --near needs --within METRES (and --within needs --near)");
  }
  v1::StandingQuery query;
  *query.mutable_subject() = client::labelFilter(splitLabels(args.get("--label")));
  const bool on = args.has("--on");
  const std::string reference = on ? args.get("--on") : args.get("--near");
  query.set_relation(on ? v1::StandingQuery::ON : v1::StandingQuery::NEAR);
  *query.mutable_reference() = labelOrIdFilter(reference);
  if (!on) {
    SEMMAP_ASSIGN_OR_RETURN(const double within, parseNumber(args.get("--within"), "--within"));
    query.set_within_m(within);
  }
  const std::string name =
      args.has("--name") ? args.get("--name")
                         : subscriptionNameOf(args.get("--label"), on ? "on" : "near", reference, args.get("--within"));
  SEMMAP_RETURN_IF_ERROR(client.createSubscription(name, query).status());
  return name;
}

void printTransition(const v1::SubscriptionEvent& e, bool json) {
  if (json) {
    std::printf("%s\n", toJson(e).dump().c_str());
    return;
  }
  const auto unsigned_long = [](std::uint64_t v) { return static_cast<unsigned long long>(v); };
  if (e.kind() == v1::SubscriptionEvent::SYNCED) {
    std::printf("v%-6llu SYNCED   (resume with --after-version %llu)\n", unsigned_long(e.map_version()),
                unsigned_long(e.map_version()));
    return;
  }
  std::printf("v%-6llu %-8s %5llu  %-16s (%.2f, %.2f)", unsigned_long(e.map_version()),
              v1::SubscriptionEvent::Kind_Name(e.kind()).c_str(), unsigned_long(e.subject().id()),
              e.subject().label().c_str(), e.subject().centroid_2d().x(), e.subject().centroid_2d().y());
  if (e.has_reference()) {
    std::printf("  with %llu %s", unsigned_long(e.reference().id()), e.reference().label().c_str());
  }
  if (!e.robot_id().empty()) std::printf("  by %s", e.robot_id().c_str());
  std::printf("\n");
}

int runSubscriptionWatch(const Args& args) {
  auto connected = connect(args);
  if (!connected.ok()) return fail(connected.status());
  auto name = subscriptionOf(args, *connected);
  if (!name.ok()) return fail(name.status());
  v1::SubscribeRequest request;
  request.set_name(*name);
  request.set_inside(args.flags.count("--inside") > 0);
  if (args.has("--after-version")) {
    auto v = parseCount(args.get("--after-version"), "--after-version");
    if (!v.ok()) return fail(v.status());
    request.set_after_map_version(*v);
  }
  std::uint64_t limit = 0, seen = 0;
  if (args.has("--count")) {
    auto n = parseCount(args.get("--count"), "--count");
    if (!n.ok()) return fail(n.status());
    limit = *n;
  }
  const bool json = args.flags.count("--json") > 0;
  if (!json) std::printf("subscription '%s'\n", name->c_str());
  const Status ended = connected->subscribe(request, [&](const v1::SubscriptionEvent& e) {
    printTransition(e, json);
    std::fflush(stdout);
    // --count counts INSIDE, ENTER and EXIT, not the stream's SYNCED mark.
    return limit == 0 || e.kind() == v1::SubscriptionEvent::SYNCED || ++seen < limit;
  });
  return ended.ok() ? 0 : fail(ended);
}

int runSubscriptions(int argc, char** argv) {
  auto args = parseArgs(argc, argv, 2, with({}), {"--json"});
  if (!args.ok()) return fail(args.status());
  auto connected = connect(*args);
  if (!connected.ok()) return fail(connected.status());
  if (std::string(argv[1]) == "unsubscribe") {
    if (args->positional.size() != 1) return fail(Status::InvalidArgument("unsubscribe needs one subscription name"));
    if (Status s = connected->deleteSubscription(args->positional[0]); !s.ok()) return fail(s);
    std::printf("deleted subscription %s\n", args->positional[0].c_str());
    return 0;
  }
  auto listed = connected->listSubscriptions();
  if (!listed.ok()) return fail(listed.status());
  if (args->flags.count("--json")) {
    nlohmann::json array = nlohmann::json::array();
    for (const v1::Subscription& s : listed->subscriptions()) array.push_back(toJson(s));
    printJson(array);
    return 0;
  }
  std::printf("%-32s %-8s %8s %10s\n", "SUBSCRIPTION", "RELATION", "MATCHES", "SINCE v");
  for (const v1::Subscription& s : listed->subscriptions()) {
    std::string relation = v1::StandingQuery::Relation_Name(s.query().relation());
    std::transform(relation.begin(), relation.end(), relation.begin(), [](unsigned char c) { return std::tolower(c); });
    std::printf("%-32s %-8s %8u %10llu\n", s.name().c_str(), relation.c_str(), s.match_count(),
                static_cast<unsigned long long>(s.created_map_version()));
  }
  return 0;
}

int runChanges(int argc, char** argv) {
  auto args = parseArgs(argc, argv, 2, with({"--after-version", "--after-time", "--label", "--limit"}),
                        {"--json", "--include-tentative"});
  if (!args.ok()) return fail(args.status());
  if (args->has("--after-version") == args->has("--after-time")) {
    return fail(Status::InvalidArgument("changes needs one of --after-version V or --after-time UNIX_S"));
  }
  v1::ObjectFilter filter = client::labelFilter(splitLabels(args->get("--label")));
  filter.set_include_tentative(args->flags.count("--include-tentative") > 0);
  if (args->has("--limit")) {
    auto n = parseCount(args->get("--limit"), "--limit");
    if (!n.ok()) return fail(n.status());
    filter.set_limit(static_cast<std::uint32_t>(*n));
  }
  auto connected = connect(*args);
  if (!connected.ok()) return fail(connected.status());
  const client::Client& client = *connected;
  StatusOr<v1::ListChangesResponse> changes = Status::Internal("unreachable");
  if (args->has("--after-version")) {
    auto v = parseCount(args->get("--after-version"), "--after-version");
    if (!v.ok()) return fail(v.status());
    changes = client.changesAfterVersion(*v, filter);
  } else {
    auto t = parseNumber(args->get("--after-time"), "--after-time");
    if (!t.ok()) return fail(t.status());
    changes = client.changesAfterTime(*t, filter);
  }
  if (!changes.ok()) return fail(changes.status());
  const bool json = args->flags.count("--json") > 0;
  if (json) {  // one JSON array, as objects --json
    nlohmann::json array = nlohmann::json::array();
    for (const v1::ChangeEvent& e : changes->events()) array.push_back(toJson(e));
    printJson(array);
  } else {
    for (const v1::ChangeEvent& e : changes->events()) printEvent(e, false);
  }
  if (!json) {
    std::printf("%d change%s; map version %llu\n", changes->events_size(), changes->events_size() == 1 ? "" : "s",
                static_cast<unsigned long long>(changes->map_version()));
  }
  if (changes->truncated()) {  // on stderr too with --json, whose stdout is the events
    std::fprintf(json ? stderr : stdout, "more changes follow: --after-version %llu\n",
                 static_cast<unsigned long long>(changes->resume_after_map_version()));
  }
  return 0;
}

int runRobots(int argc, char** argv) {
  auto args = parseArgs(argc, argv, 2, with({}), {"--json"});
  if (!args.ok()) return fail(args.status());
  auto connected = connect(*args);
  if (!connected.ok()) return fail(connected.status());
  auto info = connected->getMap(args->get("--map"));
  if (!info.ok()) return fail(info.status());
  if (args->flags.count("--json")) {
    nlohmann::json array = nlohmann::json::array();
    for (const v1::RobotStats& r : info->robots()) array.push_back(toJson(r));
    printJson(array);
    return 0;
  }
  std::printf("%-20s %8s %8s %14s %10s\n", "ROBOT", "FRAMES", "REJECTED", "LAST FRAME s", "LAG s");
  for (const v1::RobotStats& r : info->robots()) {
    // No lag for frames not stamped with Unix time (RobotStats.lag_s).
    char lag[32] = "-";
    if (r.has_lag_s()) std::snprintf(lag, sizeof lag, "%.3f", r.lag_s());
    std::printf("%-20s %8llu %8llu %14.3f %10s\n", r.robot_id().c_str(),
                static_cast<unsigned long long>(r.frames_applied()),
                static_cast<unsigned long long>(r.frames_rejected()), r.last_frame_timestamp_s(), lag);
  }
  std::printf("%d robot%s in map '%s'\n", info->robots_size(), info->robots_size() == 1 ? "" : "s",
              info->name().c_str());
  return 0;
}

int runExport(int argc, char** argv) {
  auto args = parseArgs(argc, argv, 2, with({"--out", "--format"}), {"--local-frame"});
  if (!args.ok()) return fail(args.status());
  if (!args->has("--out")) return fail(Status::InvalidArgument("export needs --out FILE"));
  const std::string format = args->get("--format", "geojson");
  if (format == "sqlite") {
    if (args->flags.count("--local-frame")) {
      return fail(Status::InvalidArgument("--local-frame is for --format geojson (a backup holds the maps as stored)"));
    }
    auto connected = connect(*args);
    if (!connected.ok()) return fail(connected.status());
    auto bytes = connected->backupDatabase(args->get("--out"));
    if (!bytes.ok()) return fail(bytes.status());
    std::printf("backed up the server's database (%llu bytes, every map) to %s\n",
                static_cast<unsigned long long>(*bytes), args->get("--out").c_str());
    return 0;
  }
  if (format != "geojson") return fail(Status::InvalidArgument("export --format: geojson or sqlite"));
  auto connected = connect(*args);
  if (!connected.ok()) return fail(connected.status());
  auto response = connected->exportMap(args->get("--map"), args->flags.count("--local-frame") > 0);
  if (!response.ok()) return fail(response.status());
  const nlohmann::json geojson = nlohmann::json::parse(response->geojson());
  Status written = storage::writeJsonFile(args->get("--out"), geojson);
  if (!written.ok()) return fail(written);
  const bool wgs84 = geojson.value("frame", "") == storage::kWgs84Frame;
  std::printf("exported map at version %llu to %s (%s)\n", static_cast<unsigned long long>(response->map_version()),
              args->get("--out").c_str(), wgs84 ? "WGS84 longitude/latitude" : "map-frame metres");
  return 0;
}

// --origin LAT,LON[,ALT] and --heading DEG as a georeference.
StatusOr<v1::Georeference> georeferenceFromArgs(const Args& args) {
  if (!args.has("--origin")) return Status::InvalidArgument("--heading needs --origin LAT,LON[,ALT]");
  SEMMAP_ASSIGN_OR_RETURN(const std::vector<double> values,
                          text::numbers(args.get("--origin"), "--origin", "LAT,LON or LAT,LON,ALT (degrees, metres)"));
  if (values.size() != 2 && values.size() != 3) {
    return Status::InvalidArgument("--origin: expected LAT,LON or LAT,LON,ALT (degrees, metres), got " +
                                   std::to_string(values.size()) + " numbers");
  }
  v1::Georeference g;
  g.set_latitude_deg(values[0]);
  g.set_longitude_deg(values[1]);
  g.set_altitude_m(values.size() == 3 ? values[2] : 0.0);
  if (args.has("--heading")) {
    SEMMAP_ASSIGN_OR_RETURN(const double heading, parseNumber(args.get("--heading"), "--heading"));
    g.set_x_axis_heading_deg(heading);
  }
  return g;
}

std::string georeferenceText(const v1::MapInfo& m) {
  if (!m.has_georeference()) return "-";
  const v1::Georeference& g = m.georeference();
  char text[96];
  std::snprintf(text, sizeof text, "%.7f,%.7f,%.2f@%.1f", g.latitude_deg(), g.longitude_deg(), g.altitude_m(),
                g.x_axis_heading_deg());
  return text;
}

int runGeoreference(int argc, char** argv) {
  auto args = parseArgs(argc, argv, 2, with({"--origin", "--heading"}), {"--clear"});
  if (!args.ok()) return fail(args.status());
  if (args->positional.size() != 1) return fail(Status::InvalidArgument("georeference needs one map name"));
  const bool clear = args->flags.count("--clear") > 0;
  if (clear == args->has("--origin") || (clear && args->has("--heading"))) {
    return fail(Status::InvalidArgument("georeference: give --origin LAT,LON[,ALT] [--heading DEG], or --clear"));
  }
  std::optional<v1::Georeference> georeference;
  if (!clear) {
    auto g = georeferenceFromArgs(*args);
    if (!g.ok()) return fail(g.status());
    georeference = *g;
  }
  auto connected = connect(*args);
  if (!connected.ok()) return fail(connected.status());
  auto info = connected->setGeoreference(args->positional[0], georeference);
  if (!info.ok()) return fail(info.status());
  std::printf("map '%s' georeference %s\n", info->name().c_str(),
              clear ? "removed: a local map" : georeferenceText(*info).c_str());
  return 0;
}

int runMaps(int argc, char** argv) {
  const std::string command = argv[1];
  const std::set<std::string> valued = command == "create-map" ? with({"--origin", "--heading"}) : with({});
  auto args = parseArgs(argc, argv, 2, valued, {"--json"});
  if (!args.ok()) return fail(args.status());
  auto connected = connect(*args);
  if (!connected.ok()) return fail(connected.status());
  const client::Client& client = *connected;
  if (command == "create-map" || command == "delete-map") {
    if (args->positional.size() != 1) return fail(Status::InvalidArgument(command + " needs one map name"));
    if (command == "create-map") {
      std::optional<v1::Georeference> georeference;
      if (args->has("--origin") || args->has("--heading")) {
        auto g = georeferenceFromArgs(*args);
        if (!g.ok()) return fail(g.status());
        georeference = *g;
      }
      auto info = client.createMap(args->positional[0], georeference);
      if (!info.ok()) return fail(info.status());
    } else if (Status s = client.deleteMap(args->positional[0]); !s.ok()) {
      return fail(s);
    }
    std::printf("%s %s\n", command == "create-map" ? "created" : "deleted", args->positional[0].c_str());
    return 0;
  }
  auto maps = client.listMaps();
  if (!maps.ok()) return fail(maps.status());
  if (args->flags.count("--json")) {
    printJson(toJson(*maps));
    return 0;
  }
  // CLOUDS: "loading" while semmapd still reads a reloaded map's point
  // clouds into memory, else "ready".
  // GEOREFERENCE: LAT,LON,ALT@HEADING of a georeferenced map, "-" for a local one.
  std::printf("%-20s %8s %8s %8s %8s %6s %8s  %s\n", "MAP", "OBJECTS", "FRAMES", "REJECTED", "VERSION", "QUEUE",
              "CLOUDS", "GEOREFERENCE");
  for (const v1::MapInfo& m : maps->maps()) {
    std::printf("%-20s %8llu %8llu %8llu %8llu %6u %8s  %s\n", m.name().c_str(),
                static_cast<unsigned long long>(m.object_count()), static_cast<unsigned long long>(m.frames_applied()),
                static_cast<unsigned long long>(m.frames_rejected()), static_cast<unsigned long long>(m.map_version()),
                m.queue_depth(), m.loading_point_clouds() ? "loading" : "ready", georeferenceText(m).c_str());
  }
  return 0;
}

}  // namespace

bool isRemoteCommand(const std::string& command) {
  static const std::set<std::string> kCommands = {
      "replay",     "objects",    "get",     "nearest", "near",          "on",          "watch",       "export", "maps",
      "create-map", "delete-map", "changes", "robots",  "subscriptions", "unsubscribe", "georeference"};
  return kCommands.count(command) > 0;
}

int runRemoteCommand(int argc, char** argv) {
  const std::string command = argv[1];
  if (command == "replay") return runReplayRemote(argc, argv);
  if (command == "objects") return runObjects(argc, argv);
  if (command == "get") return runGet(argc, argv);
  if (command == "nearest") return runNearest(argc, argv);
  if (command == "near") return runNear(argc, argv);
  if (command == "on") return runOn(argc, argv);
  if (command == "watch") return runWatch(argc, argv);
  if (command == "export") return runExport(argc, argv);
  if (command == "changes") return runChanges(argc, argv);
  if (command == "robots") return runRobots(argc, argv);
  if (command == "subscriptions" || command == "unsubscribe") return runSubscriptions(argc, argv);
  if (command == "georeference") return runGeoreference(argc, argv);
  return runMaps(argc, argv);
}

}  // namespace semmap::tools
