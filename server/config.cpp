#include "config.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <toml++/toml.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string_view>
#include <system_error>
#include <utility>

#include "flags.h"
#include "semmap/storage/sql.h"
#include "utf8.h"

namespace semmap::server {
namespace {

constexpr std::string_view kPerClassTable = "mapper.existence.per_class";
constexpr std::string_view kPerClassPrefix = "mapper.existence.per_class.";
constexpr std::string_view kLabelsTable = "labels";
constexpr std::string_view kTokensTable = "auth.tokens";
constexpr std::array<std::string_view, 6> kLogLevels = {"trace", "debug", "info", "warn", "error", "off"};  // spdlog's
constexpr long long kMaxPort = 65535;
constexpr std::size_t kMaxGrpcMessageBytes = INT_MAX;  // grpc::ServerBuilder takes the message size limits as int
constexpr std::size_t kMaxSuggestionDistance = 3;      // edits from a mistyped name to the one suggested
constexpr const char* kSeeHelp = "see semmapd --help";

// ---------------------------------------------------------------------------
// Values as text

std::string tomlString(std::string_view s) {
  std::string out = "\"";
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    switch (c) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\t':
        out += "\\t";
        break;
      case '\r':
        out += "\\r";
        break;
      default:
        if (c < 0x20 || c == 0x7f) {
          char escape[8];
          std::snprintf(escape, sizeof escape, "\\u%04X", static_cast<unsigned>(c));
          out += escape;
        } else {
          out += ch;
        }
    }
  }
  return out + "\"";
}

// A TOML key: bare when it can be, quoted otherwise ("Coffee cup").
std::string tomlKey(std::string_view key) {
  const bool bare = !key.empty() && std::all_of(key.begin(), key.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-';
  });
  return bare ? std::string(key) : tomlString(key);
}

// Shortest text that reads back as the same double; always a TOML float.
std::string formatValue(double v) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, v);
  std::string s(buffer, result.ptr);
  if (s.find_first_of(".en") == std::string::npos) s += ".0";
  return s;
}
std::string formatValue(int v) { return std::to_string(v); }
std::string formatValue(std::size_t v) { return std::to_string(v); }
std::string formatValue(bool v) { return v ? "true" : "false"; }
std::string formatValue(const std::string& v) { return tomlString(v); }

const char* typeName(double) { return "NUM"; }
const char* typeName(int) { return "INT"; }
const char* typeName(std::size_t) { return "UINT"; }
const char* typeName(bool) { return "BOOL"; }
const char* typeName(const std::string&) { return "STRING"; }

std::string describeNode(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::string:
      return "string " + tomlString(n.as_string()->get());
    case toml::node_type::integer:
      return "integer " + std::to_string(n.as_integer()->get());
    case toml::node_type::floating_point:
      return "float " + formatValue(n.as_floating_point()->get());
    case toml::node_type::boolean:
      return "boolean " + formatValue(n.as_boolean()->get());
    case toml::node_type::array:
      return "an array";
    case toml::node_type::table:
      return "a table";
    case toml::node_type::date:
      return "a date";
    case toml::node_type::time:
      return "a time";
    case toml::node_type::date_time:
      return "a date-time";
    case toml::node_type::none:
      break;
  }
  return "nothing";
}

std::string lineOf(const toml::node& n) {
  const auto line = n.source().begin.line;
  return line > 0 ? "line " + std::to_string(line) : std::string();
}

// " (line 3)", " (line 3; see ...)", " (see ...)".
std::string parenthetical(const std::string& line, const std::string& more = {}) {
  if (line.empty() && more.empty()) return {};
  return " (" + line + (line.empty() || more.empty() ? "" : "; ") + more + ")";
}

// ---------------------------------------------------------------------------
// Parsing one value, from a TOML node or a flag's text. The result is the
// problem with the value (nullopt when it was stored).

using Problem = std::optional<std::string>;

Problem parseValue(const toml::node& n, std::string& out) {
  if (!n.is_string()) return "expected a string, got " + describeNode(n);
  out = n.as_string()->get();
  return std::nullopt;
}

Problem parseValue(const toml::node& n, double& out) {
  double v = 0.0;
  if (n.is_floating_point()) {
    v = n.as_floating_point()->get();
  } else if (n.is_integer()) {
    v = static_cast<double>(n.as_integer()->get());
  } else {
    return "expected a number, got " + describeNode(n);
  }
  if (!std::isfinite(v)) return "expected a finite number, got " + describeNode(n);
  out = v;
  return std::nullopt;
}

Problem parseValue(const toml::node& n, int& out) {
  if (!n.is_integer()) return "expected an integer, got " + describeNode(n);
  const std::int64_t v = n.as_integer()->get();
  if (v < INT_MIN || v > INT_MAX) {
    return describeNode(n) + " is out of range " + std::to_string(INT_MIN) + ".." + std::to_string(INT_MAX);
  }
  out = static_cast<int>(v);
  return std::nullopt;
}

Problem parseValue(const toml::node& n, std::size_t& out) {
  if (!n.is_integer() || n.as_integer()->get() < 0) return "expected a non-negative integer, got " + describeNode(n);
  out = static_cast<std::size_t>(n.as_integer()->get());
  return std::nullopt;
}

Problem parseValue(const toml::node& n, bool& out) {
  if (!n.is_boolean()) return "expected true or false, got " + describeNode(n);
  out = n.as_boolean()->get();
  return std::nullopt;
}

Problem parseValue(std::string_view text, std::string& out) {
  // A file (and --print-config's output) can only hold UTF-8 text.
  if (!isUtf8(text)) return "expected UTF-8 text; the value has bytes that are not UTF-8";
  out = std::string(text);
  return std::nullopt;
}

// Integers and numbers from text: the whole text must be the number.
template <typename T>
std::errc fromChars(std::string_view text, T& out) {
  const char* end = text.data() + text.size();
  const auto result = std::from_chars(text.data(), end, out);
  if (result.ec == std::errc() && (text.empty() || result.ptr != end)) return std::errc::invalid_argument;
  return result.ec;
}

Problem parseValue(std::string_view text, double& out) {
  double v = 0.0;
  const std::errc ec = fromChars(text, v);
  if (ec == std::errc::result_out_of_range) return "number " + tomlString(text) + " is out of range";
  if (ec != std::errc()) return "expected a number, got " + tomlString(text);
  if (!std::isfinite(v)) return "expected a finite number, got " + tomlString(text);
  out = v;
  return std::nullopt;
}

Problem parseValue(std::string_view text, int& out) {
  int v = 0;
  const std::errc ec = fromChars(text, v);
  if (ec == std::errc::result_out_of_range) {
    return "integer " + tomlString(text) + " is out of range " + std::to_string(INT_MIN) + ".." +
           std::to_string(INT_MAX);
  }
  if (ec != std::errc()) return "expected an integer, got " + tomlString(text);
  out = v;
  return std::nullopt;
}

Problem parseValue(std::string_view text, std::size_t& out) {
  std::size_t v = 0;
  const std::errc ec = text.starts_with('-') ? std::errc::invalid_argument : fromChars(text, v);
  if (ec == std::errc::result_out_of_range) return "integer " + tomlString(text) + " is out of range";
  if (ec != std::errc()) return "expected a non-negative integer, got " + tomlString(text);
  out = static_cast<std::size_t>(v);
  return std::nullopt;
}

Problem parseValue(std::string_view text, bool& out) {
  if (text != "true" && text != "false") return "expected true or false, got " + tomlString(text);
  out = text == "true";
  return std::nullopt;
}

// ---------------------------------------------------------------------------
// The parameter table. visitParams() calls visit(site, field, description)
// for every parameter of `c`, in help order; `field` is a reference into `c`
// (const when `c` is), so the same list reads, writes and documents.

struct ParamSite {
  std::string name;   // dotted name, as a flag: "mapper.existence.per_class.Coffee cup.scale"
  std::string table;  // TOML table header: mapper.existence.per_class."Coffee cup"
  std::string key;    // within the table: scale
};

template <typename Likelihood, typename Visit>  // Likelihood: [const] LikelihoodConfig
void visitLikelihood(Likelihood& l, const std::string& name_prefix, const std::string& table, Visit&& visit) {
  const auto param = [&](const char* key, auto& field, std::string_view description) {
    visit(ParamSite{name_prefix + key, table, key}, field, description);
  };
  param("window_size", l.window_size, "observations in the reported likelihood's sliding window (paper: 30)");
  param("scale", l.scale, "factor a of the reported likelihood L = a * hits / (1 / n + n) (paper: 1)");
  param("detection_probability", l.detection_probability,
        "existence filter: P(observed | exists) in a frame that should see the object; at most the detector's recall");
  param("false_alarm_probability", l.false_alarm_probability,
        "existence filter: P(observed | does not exist), a wrong box or stray cluster repeating at one place");
  param("birth_probability", l.birth_probability, "existence prior of a new object before its first observation");
  param("confirm_above", l.confirm_above, "an object whose existence reaches this is confirmed (shown by default)");
  param("delete_below", l.delete_below, "an object whose existence falls below this is deleted, 0..1");
  param("max_probability", l.max_probability, "existence is capped here, so that a gone object is dropped in time");
}

// Rows of the parameter table: param(key, field, description) names a
// parameter of the current section.
template <typename Visit>
class ParamRows {
 public:
  explicit ParamRows(Visit& visit) : visit_(visit) {}
  void section(std::string table) { table_ = std::move(table); }
  template <typename Field>
  void operator()(const char* key, Field& field, std::string_view description) {
    visit_(ParamSite{table_ + "." + key, table_, key}, field, description);
  }

 private:
  Visit& visit_;
  std::string table_;
};

template <typename Config, typename Rows>  // Config: [const] ServerConfig
void visitServerParams(Config& c, Rows& param) {
  param.section("server");
  param("grpc_address", c.grpc_address, "gRPC listen address HOST:PORT ([::]:PORT for IPv6; port 0 picks a free one)");
  param("log_level", c.log_level, "trace, debug, info, warn, error or off");
  param("max_message_bytes", c.max_message_bytes, "largest gRPC message received or sent, bytes");
  param("grpc_memory_bytes", c.grpc_memory_bytes,
        "memory gRPC may hold for connections, all together (0 = 4 x max_message_bytes; else at least 2 x); "
        "past it gRPC resets streams until it fits");
  param("keepalive_time_s", c.keepalive_time_s, "ping a connection idle this long, seconds");
  param("keepalive_timeout_s", c.keepalive_timeout_s, "drop a connection whose ping is unanswered this long, seconds");
  param("queue_capacity", c.queue_capacity, "frames waiting per map");
  param("queue_full_policy", c.queue_full_policy,
        "a frame finding its map's queue full: block (the stream waits), drop_oldest or reject (RESOURCE_EXHAUSTED)");
  param("watch_history_events", c.watch_history_events, "change events kept per map so that a watcher can resume");
  param("shutdown_grace_s", c.shutdown_grace_s, "time left to frames in flight at SIGINT/SIGTERM, seconds");
  param("default_map", c.default_map, "the map that requests without a map name use");
  param("db_path", c.db_path,
        "where every map is stored: an SQLite file, or a PostgreSQL database as postgresql://[user@]host[:port]/db "
        "(libpq's URL; the password from PGPASSWORD or PGPASSFILE, never the URL) (\"\" = in memory only, lost at "
        "exit)");
  param("commit_batch_frames", c.commit_batch_frames,
        "most frames per transaction: frames already queued are committed (and acknowledged) together");
  param("frame_threads", c.frame_threads,
        "threads, of all maps together, that preprocess the frames of those batches in parallel; the map updates "
        "stay in order (0 = one per core)");
  param("change_log_retention", c.change_log_retention, "change-log entries kept per map in the database");
  param("http_address", c.http_address, "HTTP/JSON API and dashboard listen address HOST:PORT, or \"off\"");
  param("http_threads", c.http_threads, "threads serving HTTP (asynchronous: open event streams hold none)");
  param("sse_keepalive_s", c.sse_keepalive_s, "send a comment on idle Server-Sent Event streams this often, seconds");
  param("max_maps", c.max_maps, "most maps the server holds; creating more is RESOURCE_EXHAUSTED (stored maps load)");
  param("create_maps_on_ingest", c.create_maps_on_ingest,
        "a frame naming a map that does not exist creates it; false: NOT_FOUND (a typo cannot start a new map)");
  param("max_robots_per_map", c.max_robots_per_map,
        "most robots a map keeps counters for; a frame from one more is RESOURCE_EXHAUSTED");
  param("max_subscriptions_per_map", c.max_subscriptions_per_map,
        "most standing queries (subscriptions) a map keeps; each is evaluated after every frame");
  param("fleet_address", c.fleet_address,
        "this semmapd's gRPC address HOST:PORT as clients and the other instances reach it; set, with a "
        "postgresql:// db_path, several semmapd share the database: each map is written by the instance that leases "
        "it, the others serve follower copies and name it in their ingest replies (\"\" = this one alone writes the "
        "database)");
  param("fleet_maps", c.fleet_maps,
        "the maps, comma-separated, this instance writes when no other does (\"\" = any: the first instance to "
        "start, or to find a map without a writer, takes it)");
  param("fleet_poll_s", c.fleet_poll_s,
        "how often a follower looks for maps no instance writes and catches up without a notification, seconds");

  param.section("query_limits");
  param("max_labels", c.query_limits.max_labels, "most query terms (labels) in one filter");
  param("max_ids", c.query_limits.max_ids, "most object ids in one filter");
  param("max_region_vertices", c.query_limits.max_region_vertices, "most vertices of a query's region polygon");
  param("max_term_length", c.query_limits.max_term_length, "longest label or robot id in a query, bytes");

  param.section("auth");
  param("allow_insecure_remote", c.auth.allow_insecure_remote,
        "serve non-loopback addresses without [auth.tokens] or tls.client_ca_file (anyone who can connect may read "
        "and change maps)");

  param.section("tls");
  param("cert_file", c.tls.cert_file,
        "PEM certificate chain (leaf first) that both APIs serve over TLS; \"\" = plaintext");
  param("key_file", c.tls.key_file, "PEM private key of tls.cert_file (unencrypted; keep it readable by semmapd only)");
  param("client_ca_file", c.tls.client_ca_file,
        "PEM CA certificates; set: every client must present a certificate they signed (mutual TLS)");
}

template <typename Mapper, typename Rows>  // Mapper: [const] MapperConfig
void visitFrameParams(Mapper& m, Rows& param) {
  param.section("mapper.limits");
  param("max_image_side", m.limits.max_image_side, "largest image width or height accepted, pixels");
  param("rigid_tolerance", m.limits.rigid_tolerance, "largest entry of |R^T R - I| accepted in a camera pose");
  param("max_camera_distance_m", m.limits.max_camera_distance_m,
        "farthest camera position from the map origin accepted, m (at most 1e6)");
  param("max_detections", m.limits.max_detections, "most detections accepted per frame");
  param("max_label_length", m.limits.max_label_length, "longest detection label (and robot id) accepted, bytes");

  param.section("mapper.preprocess");
  param("min_range_m", m.preprocess.min_range_m, "depth measurements closer than this are dropped, m");
  param("max_range_m", m.preprocess.max_range_m, "depth measurements farther than this are dropped, m");
  param("voxel_leaf_m", m.preprocess.voxel_leaf_m, "voxel grid leaf size, m");
  auto& planes = m.preprocess.planes;
  param.section("mapper.preprocess.planes");
  param("distance_threshold_m", planes.distance_threshold_m, "RANSAC inlier band around a plane, m");
  param("max_iterations", planes.max_iterations, "RANSAC draws per plane");
  param("axis_tolerance_deg", planes.axis_tolerance_deg, "how far a plane may tilt from horizontal or vertical, deg");
  param("floor_max_height_m", planes.floor_max_height_m, "a horizontal plane below this height is the floor, m");
  param("min_floor_points", planes.min_floor_points, "voxels the floor's largest surface piece needs");
  param("min_support_points", planes.min_support_points,
        "voxels a support surface's (table top's) largest surface piece needs");
  param("min_wall_points", planes.min_wall_points, "voxels a wall's largest surface piece needs");
  param("max_planes", planes.max_planes, "planes removed per orientation and frame");
  param("ransac_sample_points", planes.ransac_sample_points,
        "score RANSAC hypotheses on this many random points, inliers then among all (0 = all points, faster when set)");
  param("random_seed", planes.random_seed, "seed of those random points (the same frame always gives the same planes)");
  param("component_tolerance_m", planes.component_tolerance_m, "gap that splits a plane's inliers into pieces, m");
  param("min_piece_points", planes.min_piece_points, "voxels a further piece needs to go with its plane");
  param("min_piece_width_m", planes.min_piece_width_m, "narrow side a further piece needs to go with its plane, m");
  param("min_piece_fill", planes.min_piece_fill, "share of its outline a piece's voxels must fill, 0..1");
  param.section("mapper.preprocess.outliers");
  param("enabled", m.preprocess.outliers.enabled, "remove statistical outliers");
  param("mean_k", m.preprocess.outliers.mean_k, "neighbours per point in the outlier statistics");
  param("stddev_mul", m.preprocess.outliers.stddev_mul, "outliers lie beyond mean + this many standard deviations");
  param("statistic_cell_m", m.preprocess.outliers.statistic_cell_m,
        "the points of one cell of this edge share its first point's outlier statistic, m (0 = each its own, as PCL)");

  param.section("mapper.clustering");
  param("tolerance_m", m.clustering.tolerance_m, "largest gap between points of one cluster, m");
  param("min_points", m.clustering.min_points, "smallest cluster kept, points");
  param("max_points", m.clustering.max_points, "largest cluster kept, points");

  param.section("mapper.assignment");
  param("min_inside_fraction", m.assignment.min_inside_fraction,
        "share of a cluster's points inside a box for the cluster to be preferred, 0..1");
  param("min_observation_points", m.assignment.min_observation_points, "in-box points an observation needs");
  param("piece_depth_margin_m", m.assignment.piece_depth_margin_m,
        "depth gap within which a further cluster joins an observation, m");
  param("min_front_coverage", m.assignment.min_front_coverage,
        "a cluster spanning this share of the box makes those far behind it background, 0..1");
  param("background_gap_m", m.assignment.background_gap_m,
        "clusters this far behind a front cluster that spans the box are background, m");
}

template <typename Mapper, typename Rows>
void visitObjectParams(Mapper& m, Rows& param) {
  param.section("mapper.association");
  param("merge_voxel_leaf_m", m.association.merge_voxel_leaf_m, "voxel leaf size of merged object clouds, m");
  param("min_merge_cover", m.association.min_merge_cover,
        "another overlapping object merges into the best match only when the observation covers this share of it");

  param.section("mapper.flat_objects");
  param("enabled", m.flat_objects.enabled,
        "a detection without points of its own gets its box's rays on a mapped table top (books, magazines)");
  param("min_plane_fraction", m.flat_objects.min_plane_fraction,
        "share of those plane samples whose depth must agree with the plane (nothing stands in the box), 0..1");
  param("max_height_m", m.flat_objects.max_height_m,
        "so does a detection whose points all lie on a mapped table top at most this high above it, m");

  param.section("mapper.walls");
  param("enabled", m.walls.enabled,
        "remember the walls earlier frames removed and take their band out of later observations");
  param("seen_through_frames", m.walls.seen_through_frames,
        "a remembered wall is forgotten after this many frames in a row see through it");
  param("seen_through_margin_m", m.walls.seen_through_margin_m,
        "depth this far beyond a remembered wall sees through it, m");
  param("max_walls", m.walls.max_walls, "walls remembered per map at most; the one found longest ago goes first");
  param("behind_bands", m.walls.behind_bands,
        "a wall's points reach this many bands behind it; a cluster with at least half its points on or that "
        "far behind a remembered wall is a strip of it");

  param.section("mapper.evidence");
  param("min_observation_fraction", m.evidence.min_observation_fraction,
        "observations a voxel needs, as a share of those of the object's best-observed voxel, 0..1");
  param("min_support_ratio", m.evidence.min_support_ratio,
        "observations / (observations + contradictions) a voxel needs, 0..1");
  param("surface_tolerance_m", m.evidence.surface_tolerance_m, "a measured depth this close to a voxel sees it, m");

  param.section("mapper.refinement");
  param("enabled", m.refinement.enabled, "re-cluster objects merged too often, undoing wrong merges");
  param("max_merges", m.refinement.max_merges, "merges after which an object is re-clustered (paper: K = 5)");
  param.section("mapper.refinement.clustering");
  param("tolerance_m", m.refinement.clustering.tolerance_m, "largest gap between points of one part, m");
  param("min_points", m.refinement.clustering.min_points, "smallest part kept, points");
  param("max_points", m.refinement.clustering.max_points, "largest part kept, points");
}

template <typename Config, typename Visit>  // Config: [const] ServerConfig
void visitParams(Config& c, Visit&& visit) {
  ParamRows param(visit);
  visitServerParams(c, param);
  auto& m = c.mapper;
  visitFrameParams(m, param);
  visitObjectParams(m, param);
  visitLikelihood(m.existence.defaults, "mapper.existence.", "mapper.existence", visit);
  for (auto& [label, likelihood] : m.existence.per_class) {
    visitLikelihood(likelihood, std::string(kPerClassPrefix) + label + ".",
                    std::string(kPerClassPrefix) + tomlKey(label), visit);
  }

  param.section("mapper.visibility");
  param("occlusion_margin_m", m.visibility.occlusion_margin_m,
        "a point is hidden where the measured depth is closer by more than this, m");
  param("min_visible_fraction", m.visibility.min_visible_fraction,
        "share of an object's points in view for a missing detection to count as a miss, 0..1");
  param("max_samples", m.visibility.max_samples, "points tested per object");

  param.section("on");
  param("min_footprint_inside", c.on.min_footprint_inside, "share of A's footprint inside B's for \"A on B\", 0..1");
  param("max_gap_m", c.on.max_gap_m, "largest gap between A's bottom and B's top for \"A on B\", m");
}

bool isLikelihoodKey(std::string_view key) {
  bool found = false;
  LikelihoodConfig probe;
  visitLikelihood(probe, "", "", [&](const ParamSite& site, auto&, std::string_view) { found |= site.key == key; });
  return found;
}

std::vector<std::string> fixedNames() {
  const ServerConfig defaults;
  std::vector<std::string> names;
  visitParams(defaults, [&](const ParamSite& site, const auto&, std::string_view) { names.push_back(site.name); });
  return names;
}

// "mapper.existence.per_class.Coffee cup.scale" -> {"Coffee cup", "scale"}.
std::optional<std::pair<std::string, std::string>> splitPerClass(std::string_view name) {
  if (!name.starts_with(kPerClassPrefix)) return std::nullopt;
  const std::string_view rest = name.substr(kPerClassPrefix.size());
  const std::size_t dot = rest.rfind('.');
  if (dot == std::string_view::npos) return std::nullopt;
  return std::pair{std::string(rest.substr(0, dot)), std::string(rest.substr(dot + 1))};
}

bool isParamName(std::string_view name) {
  if (const auto per_class = splitPerClass(name)) return isLikelihoodKey(per_class->second);
  const std::vector<std::string> names = fixedNames();
  return std::find(names.begin(), names.end(), name) != names.end();
}

// A table that holds parameters: "mapper", "mapper.preprocess", a class's overrides.
bool isSection(std::string_view name) {
  if (name == kPerClassTable) return true;
  if (name.starts_with(kPerClassPrefix)) return !splitPerClass(name).has_value();
  const std::string prefix = std::string(name) + ".";
  for (const std::string& n : fixedNames()) {
    if (n.starts_with(prefix)) return true;
  }
  return false;
}

// The parameter a mistyped name probably meant (flags::closestWord), the
// class's overrides among the candidates for a per-class name.
std::optional<std::string> closestName(std::string_view name) {
  std::vector<std::string> candidates = fixedNames();
  if (const auto per_class = splitPerClass(name)) {
    LikelihoodConfig probe;
    visitLikelihood(probe, std::string(kPerClassPrefix) + per_class->first + ".", "",
                    [&](const ParamSite& site, auto&, std::string_view) { candidates.push_back(site.name); });
  }
  return flags::closestWord(name, candidates, kMaxSuggestionDistance);
}

// The existing override for `label` (labels compare after normalization), or
// a new one that starts from the defaults as they stand.
LikelihoodConfig& perClassEntry(ExistenceConfig& existence, const std::string& label) {
  const std::string normalized = LabelPolicy::normalize(label);
  for (auto& [name, likelihood] : existence.per_class) {
    if (LabelPolicy::normalize(name) == normalized) return likelihood;
  }
  return existence.per_class.emplace(label, existence.defaults).first->second;
}

struct SetOutcome {
  bool known = false;  // `name` is a parameter
  Problem problem;     // what was wrong with the value
};

// Sets parameter `name` of `config` from `value` (a toml::node or a flag's text).
template <typename Value>
SetOutcome setParam(ServerConfig& config, std::string_view name, const Value& value) {
  SetOutcome out;
  if (const auto per_class = splitPerClass(name)) {
    const std::string& label = per_class->first;
    const std::string& key = per_class->second;
    if (!isLikelihoodKey(key)) return out;
    out.known = true;
    if (LabelPolicy::normalize(label).empty()) {
      out.problem = "the class name is empty";
      return out;
    }
    visitLikelihood(perClassEntry(config.mapper.existence, label), "", "",
                    [&](const ParamSite& site, auto& field, std::string_view) {
                      if (site.key == key) out.problem = parseValue(value, field);
                    });
    return out;
  }
  visitParams(config, [&](const ParamSite& site, auto& field, std::string_view) {
    if (!out.known && site.name == name) {
      out.known = true;
      out.problem = parseValue(value, field);
    }
  });
  return out;
}

// Per-class overrides are applied after everything else of a source, so the
// keys a class omits come from mapper.existence as that source sets it. A
// comparator for a stable sort.
bool appliedBefore(std::string_view a, std::string_view b) {
  return !a.starts_with(kPerClassPrefix) && b.starts_with(kPerClassPrefix);
}

// ---------------------------------------------------------------------------
// TOML documents

struct Leaf {
  std::string name;  // dotted
  const toml::node* node = nullptr;
};

// The values of `table` with their dotted names; non-empty tables are
// descended into, empty ones are leaves. The [labels] table is left out.
void collectLeaves(const toml::table& table, const std::string& prefix, std::vector<Leaf>& out) {
  for (const auto& [key, node] : table) {
    std::string name = prefix.empty() ? std::string(key.str()) : prefix + "." + std::string(key.str());
    if (name == kLabelsTable || name == kTokensTable) continue;
    const toml::table* sub = node.as_table();
    if (sub != nullptr && !sub->empty()) {
      collectLeaves(*sub, name, out);
    } else {
      out.push_back({std::move(name), &node});
    }
  }
}

// Keys earlier releases had, with what replaced them.
std::optional<std::string> removedKeyHint(const std::string& name) {
  const std::string_view key = std::string_view(name).substr(name.rfind('.') + 1);
  if (name.starts_with("mapper.existence.") && key == "min_observations") {
    return "removed: the existence filter decides deletion now (mapper.existence.delete_below is an existence "
           "probability, default 0.1; see detection_probability and semmapd --help)";
  }
  return std::nullopt;
}

Status unknownKey(const std::string& source, const Leaf& leaf) {
  const auto meant = closestName(leaf.name);
  const auto removed = removedKeyHint(leaf.name);
  const std::string hint = removed ? *removed : meant ? "did you mean '" + *meant + "'? " + kSeeHelp : kSeeHelp;
  return Status::InvalidArgument(source + ": unknown key '" + leaf.name + "'" +
                                 parenthetical(lineOf(*leaf.node), hint));
}

Status applyLeaf(const std::string& source, const Leaf& leaf, ServerConfig& config) {
  const toml::node& node = *leaf.node;
  if (isSection(leaf.name)) {
    if (node.is_table()) return Status::Ok();  // an empty [section]
    return Status::InvalidArgument(source + ": " + leaf.name + ": expected a table, got " + describeNode(node) +
                                   parenthetical(lineOf(node)));
  }
  const SetOutcome outcome = setParam(config, leaf.name, node);
  if (!outcome.known) return unknownKey(source, leaf);
  if (outcome.problem) {
    return Status::InvalidArgument(source + ": " + leaf.name + ": " + *outcome.problem + parenthetical(lineOf(node)));
  }
  return Status::Ok();
}

// Two spellings of one class ("Chair", "chair") setting the same key in one
// document would leave the result to key order.
Status checkPerClassRepeats(const std::string& source, const std::vector<Leaf>& leaves) {
  std::map<std::string, std::string> seen;  // normalized class + key -> name as written
  for (const Leaf& leaf : leaves) {
    const auto per_class = splitPerClass(leaf.name);
    if (!per_class) continue;
    const std::string id = LabelPolicy::normalize(per_class->first) + "\n" + per_class->second;
    const auto [it, inserted] = seen.emplace(id, leaf.name);
    if (!inserted) {
      return Status::InvalidArgument(source + ": " + leaf.name + " repeats " + it->second +
                                     " (class names compare case-insensitively)" + parenthetical(lineOf(*leaf.node)));
    }
  }
  return Status::Ok();
}

StatusOr<std::vector<std::string>> parseLabelList(const std::string& source, const std::string& key,
                                                  const toml::node& node) {
  const toml::array* array = node.as_array();
  if (array == nullptr) {
    return Status::InvalidArgument(source + ": " + key + ": expected an array of labels, got " + describeNode(node) +
                                   parenthetical(lineOf(node)));
  }
  std::vector<std::string> labels;
  for (std::size_t i = 0; i < array->size(); ++i) {
    const toml::node& item = *array->get(i);
    if (!item.is_string() || LabelPolicy::normalize(item.as_string()->get()).empty()) {
      return Status::InvalidArgument(source + ": " + key + "[" + std::to_string(i) + "]: expected a label, got " +
                                     describeNode(item) + parenthetical(lineOf(item)));
    }
    labels.push_back(item.as_string()->get());
  }
  return labels;
}

StatusOr<std::vector<AuthToken>> parseTokens(const std::string& source, const toml::node& node) {
  const std::string shape = "expected a table of NAME = { token = \"...\", roles = [\"read\", \"ingest\", \"admin\"] }";
  const toml::table* table = node.as_table();
  if (table == nullptr) {
    return Status::InvalidArgument(source + ": auth.tokens: " + shape + ", got " + describeNode(node) +
                                   parenthetical(lineOf(node)));
  }
  std::vector<AuthToken> tokens;
  for (const auto& [name, entry] : *table) {
    const std::string key = std::string(kTokensTable) + "." + std::string(name.str());
    const toml::table* fields = entry.as_table();
    const toml::node* token = fields ? fields->get("token") : nullptr;
    const toml::array* roles = fields && fields->get("roles") ? fields->get("roles")->as_array() : nullptr;
    if (!fields || !token || !token->is_string() || !roles || fields->size() != 2) {
      return Status::InvalidArgument(source + ": " + key + ": expected { token = \"...\", roles = [...] }, got " +
                                     describeNode(entry) + parenthetical(lineOf(entry)));
    }
    AuthToken t;
    t.name = std::string(name.str());
    t.token = token->as_string()->get();
    for (const toml::node& role : *roles) {
      const std::optional<std::string> r = role.value<std::string>();
      if (r == "read") {
        t.roles.push_back(Role::kRead);
      } else if (r == "ingest") {
        t.roles.push_back(Role::kIngest);
      } else if (r == "admin") {
        t.roles.push_back(Role::kAdmin);
      } else {
        return Status::InvalidArgument(source + ": " + key + ".roles: " + describeNode(role) +
                                       " is not a role (read, ingest or admin)" + parenthetical(lineOf(role)));
      }
    }
    tokens.push_back(std::move(t));
  }
  return tokens;
}

// size_limits = { Mug = [0.3, 0.4] }: label = [max_extent_m, max_height_m].
StatusOr<std::map<std::string, SizeLimit>> parseSizeLimits(const std::string& source, const std::string& key,
                                                           const toml::node& node) {
  const toml::table* table = node.as_table();
  if (table == nullptr) {
    return Status::InvalidArgument(source + ": " + key + ": expected a table of label = [max_extent_m, max_height_m], got " +
                                   describeNode(node) + parenthetical(lineOf(node)));
  }
  std::map<std::string, SizeLimit> out;
  for (const auto& [label, limit] : *table) {
    const std::string label_key = key + "." + tomlKey(label.str());
    const toml::array* pair = limit.as_array();
    const auto number = [&](std::size_t i) -> std::optional<double> {
      if (pair == nullptr || pair->size() != 2) return std::nullopt;
      const std::optional<double> v = pair->get(i)->value<double>();
      if (!v || !(*v > 0.0) || !std::isfinite(*v)) return std::nullopt;
      return v;
    };
    const std::optional<double> extent = number(0), height = number(1);
    if (!extent || !height) {
      return Status::InvalidArgument(source + ": " + label_key +
                                     ": expected [max_extent_m, max_height_m], two numbers > 0, got " +
                                     describeNode(limit) + parenthetical(lineOf(limit)));
    }
    out[std::string(label.str())] = SizeLimit{*extent, *height};
  }
  return out;
}

StatusOr<LabelTable> parseLabels(const std::string& source, const toml::node& node) {
  const toml::table* table = node.as_table();
  if (table == nullptr) {
    return Status::InvalidArgument(source + ": labels: expected a table, got " + describeNode(node) +
                                   parenthetical(lineOf(node)));
  }
  LabelTable out;
  for (const auto& [k, value] : *table) {
    const std::string key = std::string(kLabelsTable) + "." + std::string(k.str());
    if (k == "association_groups") {
      const toml::array* groups = value.as_array();
      if (groups == nullptr) {
        return Status::InvalidArgument(source + ": " + key + ": expected an array of arrays of labels, got " +
                                       describeNode(value) + parenthetical(lineOf(value)));
      }
      for (std::size_t i = 0; i < groups->size(); ++i) {
        auto group = parseLabelList(source, key + "[" + std::to_string(i) + "]", *groups->get(i));
        if (!group.ok()) return group.status();
        out.association_groups.push_back(std::move(group).value());
      }
    } else if (k == "synonyms") {
      const toml::table* synonyms = value.as_table();
      if (synonyms == nullptr) {
        return Status::InvalidArgument(source + ": " + key + ": expected a table of term = [labels], got " +
                                       describeNode(value) + parenthetical(lineOf(value)));
      }
      for (const auto& [term, labels_node] : *synonyms) {
        const std::string term_key = key + "." + tomlKey(term.str());
        if (LabelPolicy::normalize(std::string(term.str())).empty()) {
          return Status::InvalidArgument(source + ": " + term_key + ": the query term is empty" +
                                         parenthetical(lineOf(labels_node)));
        }
        auto labels = parseLabelList(source, term_key, labels_node);
        if (!labels.ok()) return labels.status();
        out.synonyms[std::string(term.str())] = std::move(labels).value();
      }
    } else if (k == "support_classes") {
      auto labels = parseLabelList(source, key, value);
      if (!labels.ok()) return labels.status();
      out.support_classes = std::move(labels).value();
    } else if (k == "size_limits") {
      auto limits = parseSizeLimits(source, key, value);
      if (!limits.ok()) return limits.status();
      out.size_limits = std::move(limits).value();
    } else {
      return unknownKey(source, Leaf{key, &value});
    }
  }
  return out;
}

// ---------------------------------------------------------------------------
// Validation

// Core messages start with the component's own name ("preprocess: voxel_leaf_m
// must be > 0"); the key path takes its place.
Status atKey(const Status& status, const std::string& key) {
  if (status.ok()) return status;
  std::string_view message = status.message();
  const std::string own = key.substr(key.rfind('.') + 1) + ": ";
  if (message.starts_with(own)) message.remove_prefix(own.size());
  return Status(status.code(), key + ": " + std::string(message));
}

Status checkAddress(const std::string& address, const std::string& key = "server.grpc_address",
                    int example_port = 50051) {
  const std::string p = std::to_string(example_port);
  const Status malformed = Status::InvalidArgument(key + ": " + tomlString(address) + " is not HOST:PORT (e.g. 127.0.0.1:" +
                                                   p + ", 0.0.0.0:" + p + ", [::]:" + p + "; port 0 picks a free port)");
  const std::string_view a = address;
  std::string_view host, port;
  if (a.starts_with('[')) {
    const std::size_t close = a.find(']');
    if (close == std::string_view::npos || close + 1 >= a.size() || a[close + 1] != ':') return malformed;
    host = a.substr(1, close - 1);
    port = a.substr(close + 2);
  } else {
    const std::size_t colon = a.rfind(':');
    if (colon == std::string_view::npos) return malformed;
    host = a.substr(0, colon);
    port = a.substr(colon + 1);
    if (host.find(':') != std::string_view::npos) return malformed;  // IPv6 needs brackets
  }
  const auto is_space = [](char c) { return std::isspace(static_cast<unsigned char>(c)) != 0; };
  const auto is_digit = [](char c) { return std::isdigit(static_cast<unsigned char>(c)) != 0; };
  if (host.empty() || std::any_of(host.begin(), host.end(), is_space)) return malformed;
  if (port.empty() || !std::all_of(port.begin(), port.end(), is_digit)) return malformed;
  long long number = 0;
  if (fromChars(port, number) != std::errc() || number > kMaxPort) {
    return Status::InvalidArgument(key + ": port " + std::string(port) + " is outside 0.." +
                                   std::to_string(kMaxPort) + " (0 picks a free port)");
  }
  return Status::Ok();
}

Status checkPositive(double value, const char* key) {
  if (value > 0.0 && std::isfinite(value)) return Status::Ok();
  return Status::InvalidArgument(std::string(key) + " must be > 0 seconds, got " + formatValue(value));
}

Status checkNonZero(std::size_t value, const char* key) {
  if (value > 0) return Status::Ok();
  return Status::InvalidArgument(std::string(key) + " must be > 0");
}

bool isLoopbackAddress(const sockaddr* address) {
  if (address->sa_family == AF_INET) {
    return (ntohl(reinterpret_cast<const sockaddr_in*>(address)->sin_addr.s_addr) >> 24) == 127;
  }
  if (address->sa_family != AF_INET6) return false;
  const in6_addr& a = reinterpret_cast<const sockaddr_in6*>(address)->sin6_addr;
  return IN6_IS_ADDR_LOOPBACK(&a) || (IN6_IS_ADDR_V4MAPPED(&a) && a.s6_addr[12] == 127);
}

// The host part of a checked HOST:PORT: loopback means only this machine
// can connect, i.e. every address the host resolves to is a loopback one
// (a name such as "127.example.org" is not, whatever its text says).
bool isLoopback(const std::string& address) {
  std::string host = address.substr(0, address.rfind(':'));
  if (host.size() >= 2 && host.front() == '[') host = host.substr(1, host.size() - 2);
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  if (host.empty() || getaddrinfo(host.c_str(), nullptr, &hints, &found) != 0) return false;
  bool loopback = found != nullptr;
  for (const addrinfo* a = found; a != nullptr; a = a->ai_next) loopback = loopback && isLoopbackAddress(a->ai_addr);
  freeaddrinfo(found);
  return loopback;
}

Status checkTls(const TlsConfig& tls) {
  if (tls.cert_file.empty() != tls.key_file.empty()) {
    return Status::InvalidArgument(std::string(tls.cert_file.empty() ? "tls.cert_file" : "tls.key_file") +
                                   " is empty: give both tls.cert_file and tls.key_file, or neither (plaintext)");
  }
  if (!tls.client_ca_file.empty() && !tls.enabled()) {
    return Status::InvalidArgument(
        "tls.client_ca_file needs tls.cert_file and tls.key_file: client certificates are checked over TLS only");
  }
  return Status::Ok();
}

Status checkAuth(const AuthConfig& auth, const TlsConfig& tls, const std::string& grpc_address,
                 const std::string& http_address) {
  std::set<std::string> secrets;
  for (const AuthToken& t : auth.tokens) {
    const std::string key = std::string(kTokensTable) + "." + t.name;
    if (t.token.size() < AuthToken::kMinLength) {
      return Status::InvalidArgument(key + ": the token has " + std::to_string(t.token.size()) +
                                     " characters; use at least " + std::to_string(AuthToken::kMinLength) +
                                     " random ones (e.g. openssl rand -hex 32)");
    }
    if (t.roles.empty()) return Status::InvalidArgument(key + ".roles: give at least one of read, ingest, admin");
    if (!secrets.insert(t.token).second) return Status::InvalidArgument(key + ": the same token is given twice");
  }
  // Client certificates identify clients as well as tokens do.
  if (!auth.tokens.empty() || !tls.client_ca_file.empty() || auth.allow_insecure_remote) return Status::Ok();
  for (const auto& [key, address] : {std::pair<const char*, std::string>{"server.grpc_address", grpc_address},
                                     {"server.http_address", http_address}}) {
    if (address == "off" || isLoopback(address)) continue;
    return Status::InvalidArgument(std::string(key) + ": " + address +
                                   " is reachable from other machines, and no [auth.tokens] (or tls.client_ca_file) "
                                   "are configured: anyone who can connect could read and change the maps. "
                                   "Configure tokens (see "
                                   "docs/OPERATIONS.md), listen on 127.0.0.1, or set auth.allow_insecure_remote = "
                                   "true on a network you trust");
  }
  return Status::Ok();
}

std::string logLevelList() {
  std::string out;
  for (const std::string_view level : kLogLevels) out += (out.empty() ? "" : ", ") + std::string(level);
  return out;
}

// ---------------------------------------------------------------------------
// Command line

StatusOr<std::string> readFile(const std::string& path) {
  const std::string at = "--config " + path + ": ";
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) return Status::InvalidArgument(at + "is a directory, not a TOML file");
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return Status::InvalidArgument(at + "cannot read the file (" +
                                   std::error_code(errno, std::generic_category()).message() + ")");
  }
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return Status::InvalidArgument(at + "reading the file failed");
  return text.str();
}

struct FlagSetting {
  std::string flag;  // as written, for messages: "--grpc"
  std::string name;  // the parameter: "server.grpc_address"
  std::string value;
};

std::optional<std::string> shortFlagTarget(std::string_view name) {
  if (name == "grpc") return "server.grpc_address";
  if (name == "log-level") return "server.log_level";
  if (name == "db") return "server.db_path";
  if (name == "http") return "server.http_address";
  return std::nullopt;
}

struct HelpRow {
  std::string flag, fallback, description;
};

// One help section: a header line, rows in aligned columns, an optional note.
void appendSection(std::ostringstream& out, const std::string& header, const std::vector<HelpRow>& rows,
                   const std::string& note) {
  std::size_t flag_width = 0, fallback_width = 0;
  for (const HelpRow& r : rows) {
    flag_width = std::max(flag_width, r.flag.size());
    fallback_width = std::max(fallback_width, r.fallback.size());
  }
  out << "\n" << header << "\n";
  for (const HelpRow& r : rows) {
    out << "  " << r.flag << std::string(flag_width - r.flag.size() + 2, ' ') << r.fallback
        << std::string(fallback_width - r.fallback.size() + (r.fallback.empty() ? 0 : 2), ' ') << r.description << "\n";
  }
  out << note;
}

std::string sectionNote(std::string_view section) {
  if (!section.starts_with(kPerClassPrefix)) return {};
  return "  Overrides for one class; labels compare case-insensitively, names with spaces are quoted in the\n"
         "  file: [mapper.existence.per_class.\"Coffee cup\"]. Keys a class leaves out take mapper.existence's.\n";
}

}  // namespace

std::string_view roleName(Role role) {
  switch (role) {
    case Role::kRead:
      return "read";
    case Role::kIngest:
      return "ingest";
    case Role::kAdmin:
      return "admin";
  }
  return "unknown";
}

LabelPolicy LabelTable::toPolicy() const {
  LabelPolicy policy;
  for (const auto& group : association_groups) policy.addAssociationGroup(group);
  for (const auto& [term, labels] : synonyms) policy.addSynonyms(term, labels);
  for (const auto& label : support_classes) policy.setSupportClass(label, true);
  for (const auto& [label, limit] : size_limits) policy.setSizeLimit(label, limit);
  return policy;
}

std::vector<std::string> ServerConfig::fleetMaps() const {
  std::vector<std::string> names;
  if (fleet_maps.empty()) return names;
  std::size_t start = 0;
  for (;;) {
    const std::size_t comma = fleet_maps.find(',', start);
    std::string name = fleet_maps.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    name.erase(0, name.find_first_not_of(' '));
    name.erase(name.find_last_not_of(' ') + 1);
    names.push_back(std::move(name));
    if (comma == std::string::npos) return names;
    start = comma + 1;
  }
}

Status ServerConfig::validateFleet() const {
  SEMMAP_RETURN_IF_ERROR(checkPositive(fleet_poll_s, "server.fleet_poll_s"));
  if (!fleet_address.empty()) {
    SEMMAP_RETURN_IF_ERROR(checkAddress(fleet_address, "server.fleet_address"));
    if (!storage::isPostgresUrl(db_path)) {
      return Status::InvalidArgument(
          "server.fleet_address: instances share maps through PostgreSQL only: set "
          "server.db_path to a postgresql:// URL (it is " +
          tomlString(db_path) + ")");
    }
  }
  for (const std::string& name : fleetMaps()) {
    if (name.empty()) return Status::InvalidArgument("server.fleet_maps: an empty name in " + tomlString(fleet_maps));
  }
  return Status::Ok();
}

Status ServerConfig::validate() const {
  SEMMAP_RETURN_IF_ERROR(checkAddress(grpc_address));
  if (std::find(kLogLevels.begin(), kLogLevels.end(), log_level) == kLogLevels.end()) {
    return Status::InvalidArgument("server.log_level: " + tomlString(log_level) + " is not one of " + logLevelList());
  }
  if (max_message_bytes == 0 || max_message_bytes > kMaxGrpcMessageBytes) {
    return Status::InvalidArgument("server.max_message_bytes must be in 1.." + std::to_string(kMaxGrpcMessageBytes) +
                                   " (gRPC's limit is an int), got " + std::to_string(max_message_bytes));
  }
  if (grpc_memory_bytes != 0 && grpc_memory_bytes / kMinGrpcMemoryMessages < max_message_bytes) {
    return Status::InvalidArgument("server.grpc_memory_bytes must be 0 (" + std::to_string(kDefaultGrpcMemoryMessages) +
                                   " x max_message_bytes) or at least " + std::to_string(kMinGrpcMemoryMessages) +
                                   " x server.max_message_bytes (" +
                                   std::to_string(kMinGrpcMemoryMessages * max_message_bytes) +
                                   "), so that a largest message fits, got " + std::to_string(grpc_memory_bytes));
  }
  SEMMAP_RETURN_IF_ERROR(checkPositive(keepalive_time_s, "server.keepalive_time_s"));
  SEMMAP_RETURN_IF_ERROR(checkPositive(keepalive_timeout_s, "server.keepalive_timeout_s"));
  SEMMAP_RETURN_IF_ERROR(checkNonZero(queue_capacity, "server.queue_capacity"));
  if (queue_full_policy != "block" && queue_full_policy != "drop_oldest" && queue_full_policy != "reject") {
    return Status::InvalidArgument("server.queue_full_policy: " + tomlString(queue_full_policy) +
                                   " is not one of block, drop_oldest, reject");
  }
  SEMMAP_RETURN_IF_ERROR(checkNonZero(watch_history_events, "server.watch_history_events"));
  SEMMAP_RETURN_IF_ERROR(checkPositive(shutdown_grace_s, "server.shutdown_grace_s"));
  if (default_map.empty()) return Status::InvalidArgument("server.default_map must not be empty");
  SEMMAP_RETURN_IF_ERROR(checkNonZero(commit_batch_frames, "server.commit_batch_frames"));
  SEMMAP_RETURN_IF_ERROR(checkNonZero(change_log_retention, "server.change_log_retention"));
  if (http_address != "off") SEMMAP_RETURN_IF_ERROR(checkAddress(http_address, "server.http_address", 8080));
  SEMMAP_RETURN_IF_ERROR(checkTls(tls));
  SEMMAP_RETURN_IF_ERROR(checkAuth(auth, tls, grpc_address, http_address));
  SEMMAP_RETURN_IF_ERROR(checkNonZero(query_limits.max_labels, "query_limits.max_labels"));
  SEMMAP_RETURN_IF_ERROR(checkNonZero(query_limits.max_ids, "query_limits.max_ids"));
  SEMMAP_RETURN_IF_ERROR(checkNonZero(query_limits.max_region_vertices, "query_limits.max_region_vertices"));
  SEMMAP_RETURN_IF_ERROR(checkNonZero(query_limits.max_term_length, "query_limits.max_term_length"));
  SEMMAP_RETURN_IF_ERROR(checkNonZero(http_threads, "server.http_threads"));
  SEMMAP_RETURN_IF_ERROR(checkPositive(sse_keepalive_s, "server.sse_keepalive_s"));
  SEMMAP_RETURN_IF_ERROR(checkNonZero(max_maps, "server.max_maps"));
  SEMMAP_RETURN_IF_ERROR(checkNonZero(max_robots_per_map, "server.max_robots_per_map"));
  SEMMAP_RETURN_IF_ERROR(checkNonZero(max_subscriptions_per_map, "server.max_subscriptions_per_map"));
  SEMMAP_RETURN_IF_ERROR(validateFleet());

  const MapperConfig& m = mapper;
  SEMMAP_RETURN_IF_ERROR(atKey(m.limits.validate(), "mapper.limits"));
  SEMMAP_RETURN_IF_ERROR(atKey(m.preprocess.validate(), "mapper.preprocess"));
  SEMMAP_RETURN_IF_ERROR(atKey(m.clustering.validate(), "mapper.clustering"));
  SEMMAP_RETURN_IF_ERROR(atKey(m.assignment.validate(), "mapper.assignment"));
  SEMMAP_RETURN_IF_ERROR(atKey(m.association.validate(), "mapper.association"));
  SEMMAP_RETURN_IF_ERROR(atKey(m.flat_objects.validate(), "mapper.flat_objects"));
  SEMMAP_RETURN_IF_ERROR(atKey(m.walls.validate(), "mapper.walls"));
  SEMMAP_RETURN_IF_ERROR(atKey(m.evidence.validate(), "mapper.evidence"));
  SEMMAP_RETURN_IF_ERROR(atKey(m.refinement.validate(), "mapper.refinement"));
  SEMMAP_RETURN_IF_ERROR(atKey(m.existence.defaults.validate(), "mapper.existence"));
  for (const auto& [label, likelihood] : m.existence.per_class) {
    SEMMAP_RETURN_IF_ERROR(atKey(likelihood.validate(), std::string(kPerClassPrefix) + label));
  }
  SEMMAP_RETURN_IF_ERROR(atKey(m.visibility.validate(), "mapper.visibility"));
  SEMMAP_RETURN_IF_ERROR(atKey(m.labels.validate(), std::string(kLabelsTable)));
  SEMMAP_RETURN_IF_ERROR(atKey(m.validate(), "mapper"));  // anything MapperConfig checks beyond its parts
  return atKey(on.validate(), "on");
}

Status applyToml(const std::string& toml_text, const std::string& source_name, ServerConfig& config) {
  toml::table document;
  try {
    document = toml::parse(toml_text, source_name);
  } catch (const toml::parse_error& e) {
    const toml::source_position& at = e.source().begin;
    return Status::InvalidArgument(source_name + ": TOML syntax error at line " + std::to_string(at.line) +
                                   ", column " + std::to_string(at.column) + ": " + std::string(e.description()));
  }
  std::vector<Leaf> leaves;
  collectLeaves(document, "", leaves);
  SEMMAP_RETURN_IF_ERROR(checkPerClassRepeats(source_name, leaves));
  // In file order, so that the first error reported is the first in the file.
  std::stable_sort(leaves.begin(), leaves.end(), [](const Leaf& a, const Leaf& b) {
    return a.node->source().begin.line < b.node->source().begin.line;
  });
  std::stable_sort(leaves.begin(), leaves.end(),
                   [](const Leaf& a, const Leaf& b) { return appliedBefore(a.name, b.name); });

  ServerConfig next = config;
  for (const Leaf& leaf : leaves) SEMMAP_RETURN_IF_ERROR(applyLeaf(source_name, leaf, next));
  if (const toml::node* labels = document.get(kLabelsTable)) {
    auto table = parseLabels(source_name, *labels);
    if (!table.ok()) return table.status();
    next.mapper.labels = table->toPolicy();
    next.label_table = std::move(table).value();
  }
  if (const toml::node* tokens = document.at_path(kTokensTable).node()) {
    auto parsed = parseTokens(source_name, *tokens);
    if (!parsed.ok()) return parsed.status();
    next.auth.tokens = std::move(parsed).value();
  }
  config = std::move(next);
  return Status::Ok();
}

namespace {

// The flags semmapd knows: every parameter, the per-class overrides that argv
// names (their classes are the user's), the short forms, --config and --print-config.
flags::FlagSpec semmapdFlags(int argc, const char* const* argv) {
  flags::FlagSpec spec;
  spec.valued = {"--config", "--grpc", "--log-level", "--db", "--http"};
  for (const std::string& name : fixedNames()) spec.valued.push_back("--" + name);
  for (int i = 1; i < argc; ++i) {
    const std::string_view arg = argv[i];
    if (!arg.starts_with("--")) continue;
    const std::string flag(arg.substr(0, arg.find('=')));
    const std::string name = flag.substr(2);
    if (splitPerClass(name) && isParamName(name) && name.find(',') == std::string::npos &&
        std::find(spec.valued.begin(), spec.valued.end(), flag) == spec.valued.end()) {
      spec.valued.push_back(flag);
    }
  }
  spec.switches = {"--print-config"};
  return spec;
}

std::optional<std::string> semmapdUnknownFlag(const std::string& flag) {
  const std::string name = flag.substr(std::min(flag.find_first_not_of('-'), flag.size()));
  if (name == kLabelsTable || name.starts_with(std::string(kLabelsTable) + ".")) {
    return std::string("the label policy is set in the config file only ([labels]; ") + kSeeHelp + ")";
  }
  if (name == kTokensTable || name.starts_with(std::string(kTokensTable) + ".")) {
    return std::string(
               "tokens are set in the config file only ([auth.tokens], so that they do not show in the "
               "process list; ") +
           kSeeHelp + ")";
  }
  if (std::optional<std::string> removed = removedKeyHint(name)) return removed;
  if (splitPerClass(name) && isParamName(name)) {  // a class name with a comma: no flag can carry it
    return "a class name with a comma is set in the config file only ([" + std::string(kPerClassPrefix) + "\"...\"]; " +
           kSeeHelp + ")";
  }
  const std::optional<std::string> meant = closestName(name);
  return "unknown flag (" + (meant ? "did you mean --" + *meant + "? " : std::string()) + kSeeHelp + ")";
}

// The settings of the file, then of the flags in order, into `config`.
Status applySources(const std::optional<std::string>& config_path, std::vector<FlagSetting> settings,
                    ServerConfig& config) {
  if (config_path) {
    auto text = readFile(*config_path);
    if (!text.ok()) return text.status();
    SEMMAP_RETURN_IF_ERROR(applyToml(*text, *config_path, config));
  }
  std::stable_sort(settings.begin(), settings.end(),
                   [](const FlagSetting& a, const FlagSetting& b) { return appliedBefore(a.name, b.name); });
  for (const FlagSetting& s : settings) {
    const SetOutcome outcome = setParam(config, s.name, std::string_view(s.value));
    if (outcome.problem) return Status::InvalidArgument(s.flag + ": " + *outcome.problem);
  }
  return Status::Ok();
}

}  // namespace

StatusOr<CommandLine> parseCommandLine(int argc, const char* const* argv) {
  CommandLine out;
  for (int i = 1; i < argc; ++i) {
    const std::string_view arg = argv[i];
    out.show_help |= arg == "--help" || arg == "-h";
    out.show_version |= arg == "--version";
  }
  if (out.show_help || out.show_version) return out;

  auto parsed = flags::parseFlags(argc, argv, 1, semmapdFlags(argc, argv), {kSeeHelp, semmapdUnknownFlag});
  if (!parsed.ok()) return parsed.status();
  if (!parsed->positional.empty()) {
    return Status::InvalidArgument("unexpected argument " + tomlString(parsed->positional.front()) +
                                   ": semmapd takes only flags (" + kSeeHelp + ")");
  }
  std::optional<std::string> config_path;
  std::vector<FlagSetting> settings;
  for (const flags::ParsedFlag& f : parsed->flags) {
    const std::string name = f.flag.substr(2);
    if (name == "print-config") {
      out.print_config = true;
    } else if (name == "config") {
      if (config_path) return Status::InvalidArgument("--config: given more than once; merge the files into one");
      config_path = f.value;
    } else {
      settings.push_back({f.flag, shortFlagTarget(name).value_or(name), f.value});
    }
  }
  SEMMAP_RETURN_IF_ERROR(applySources(config_path, std::move(settings), out.config));
  SEMMAP_RETURN_IF_ERROR(out.config.validate());
  return out;
}

std::vector<ParamInfo> listParameters(const ServerConfig& config) {
  std::vector<ParamInfo> out;
  visitParams(config, [&](const ParamSite& site, const auto& field, std::string_view description) {
    out.push_back({site.name, typeName(field), formatValue(field), std::string(description)});
  });
  return out;
}

std::string helpText() {
  std::ostringstream out;
  out << "Usage: semmapd [--config FILE] [--grpc HOST:PORT] [--http HOST:PORT|off] [--db FILE|URL] [--log-level "
         "LEVEL]\n"
         "               [--NAME=VALUE | --NAME VALUE]...\n"
         "\n"
         "semmapd keeps semantic object maps and serves them over gRPC and HTTP. Settings come from the defaults,\n"
         "then the TOML file of --config (wherever the flag stands), then the other flags in order (a later flag\n"
         "wins).\n"
         "\n"
         "Options:\n"
         "  --config FILE      read this TOML file before applying the other flags\n"
         "  --grpc HOST:PORT   same as --server.grpc_address\n"
         "  --http HOST:PORT   same as --server.http_address (\"off\": no HTTP API and dashboard)\n"
         "  --db FILE|URL      same as --server.db_path: an SQLite file or a postgresql:// URL\n";
  out << "  --log-level LEVEL  same as --server.log_level (" << logLevelList() << ")\n";
  out << "  --print-config     print the resulting configuration as TOML and exit\n"
         "  --version          print the version and exit\n"
         "  -h, --help         print this help and exit\n"
         "\n"
         "Parameters. Each NAME is a flag (--NAME=VALUE or --NAME VALUE) and a key of the TOML file, where the\n"
         "part before the last dot is the table: --mapper.preprocess.voxel_leaf_m=0.01 is voxel_leaf_m = 0.01\n"
         "under [mapper.preprocess]. Types: NUM a number, INT an integer, UINT an integer >= 0, BOOL true or\n"
         "false, STRING text (quoted in the file).\n";

  // A stand-in class documents the per-class override keys in place.
  ServerConfig documented;
  documented.mapper.existence.per_class.emplace("<CLASS>", documented.mapper.existence.defaults);
  std::string section;
  std::vector<HelpRow> rows;
  visitParams(documented, [&](const ParamSite& site, const auto& field, std::string_view description) {
    const std::string site_section = site.name.substr(0, site.name.size() - site.key.size() - 1);
    if (site_section != section && !rows.empty()) {
      appendSection(out, "[" + section + "]", rows, sectionNote(section));
      rows.clear();
    }
    section = site_section;
    const bool per_class = site.name.starts_with(kPerClassPrefix);
    rows.push_back({"--" + site.name + "=" + typeName(field),
                    per_class ? "(default: as mapper.existence)" : "(default " + formatValue(field) + ")",
                    std::string(description)});
  });
  appendSection(out, "[" + section + "]", rows, sectionNote(section));

  appendSection(out, "[labels]  (file only)",
                {{"association_groups = [[\"Couch\", \"Chair\"], ...]", "", "labels that may merge into one object"},
                 {"synonyms = { cup = [\"Mug\", \"Coffee cup\"] }", "", "a query term and the labels it finds"},
                 {"support_classes = [\"Table\"]", "", "classes whose points come from horizontal planes"},
                 {"size_limits = { Mug = [0.3, 0.4] }", "",
                  "how large an object of a class can be: longest footprint side, height, m"}},
                "  A [labels] table replaces the built-in label policy as a whole: keys it leaves out are empty.\n");
  appendSection(out, "[auth.tokens]  (file only)",
                {{"NAME = { token = \"SECRET\", roles = [\"read\"] }", "", "a bearer token and what it may do"}},
                "  Roles: read (queries, events, exports, metrics), ingest (frames), admin (everything, also creating\n"
                "  and deleting maps and backups). With tokens, every call but health checks needs one: gRPC metadata\n"
                "  or HTTP header \"authorization: Bearer SECRET\" (HTTP also ?access_token=SECRET, for EventSource).\n"
                "  Tokens have at least 16 characters. Without tokens semmapd listens on loopback addresses only\n"
                "  (unless auth.allow_insecure_remote). --print-config does not print them.\n");
  return out.str();
}

namespace {

// The [labels] part of toToml(): the table as a file would give it, or a
// comment when the built-in policy is in use.
std::string labelsToml(const std::optional<LabelTable>& table) {
  std::ostringstream out;
  const auto list = [](const std::vector<std::string>& labels) {
    std::string s = "[";
    for (const std::string& l : labels) s += (s.size() > 1 ? ", " : "") + tomlString(l);
    return s + "]";
  };
  if (!table) {
    out << "# [labels]: the built-in label policy; a [labels] table (association_groups, synonyms,\n"
           "# support_classes, size_limits; see semmapd --help) replaces it.\n";
    return out.str();
  }
  const LabelTable& labels = *table;
  std::string groups = "[";
  for (const auto& group : labels.association_groups) groups += (groups.size() > 1 ? ", " : "") + list(group);
  out << "\n[labels]\n"
         "# labels that may merge into one object\n"
         "association_groups = "
      << groups
      << "]\n"
         "# classes whose points come from horizontal planes\n"
         "support_classes = "
      << list(labels.support_classes) << "\n";
  if (!labels.synonyms.empty()) {
    out << "\n[labels.synonyms]\n# a query term = the labels it finds\n";
    for (const auto& [term, found] : labels.synonyms) out << tomlKey(term) << " = " << list(found) << "\n";
  }
  if (!labels.size_limits.empty()) {
    out << "\n[labels.size_limits]\n# a label = [longest footprint side, height], m\n";
    for (const auto& [label, limit] : labels.size_limits) {
      out << tomlKey(label) << " = [" << formatValue(limit.max_extent_m) << ", " << formatValue(limit.max_height_m)
          << "]\n";
    }
  }
  return out.str();
}

}  // namespace

std::string toToml(const ServerConfig& config) {
  std::ostringstream out;
  out << "# semmapd configuration: every parameter with its value (semmapd --print-config).\n"
         "# Each key is also a flag: voxel_leaf_m under [mapper.preprocess] is --mapper.preprocess.voxel_leaf_m.\n";
  const ServerConfig defaults;
  const std::vector<ParamInfo> default_params = listParameters(defaults);
  const auto defaultOf = [&](const std::string& name) -> std::string {
    for (const ParamInfo& p : default_params) {
      if (p.name == name) return p.value;
    }
    return "as [mapper.existence]";  // a per-class override
  };
  std::string table;
  visitParams(config, [&](const ParamSite& site, const auto& field, std::string_view description) {
    if (site.table != table) {
      table = site.table;
      out << "\n[" << table << "]\n";
    }
    out << "# " << description << " [" << typeName(field) << ", default " << defaultOf(site.name) << "]\n"
        << tomlKey(site.key) << " = " << formatValue(field) << "\n";
  });
  out << "# [auth.tokens]: "
      << (config.auth.tokens.empty() ? std::string("none")
                                     : std::to_string(config.auth.tokens.size()) + " in the config file (secrets are not printed)")
      << "; NAME = { token = \"SECRET\", roles = [\"read\", \"ingest\", \"admin\"] } (see semmapd --help).\n";
  if (config.mapper.existence.per_class.empty()) {
    out << "\n# Per-class existence overrides: [mapper.existence.per_class.Chair] with the keys of "
           "[mapper.existence].\n";
  }

  out << labelsToml(config.label_table);
  return out.str();
}

}  // namespace semmap::server
