// semmapd's configuration: the server's own settings plus every engine
// parameter (MapperConfig), from defaults, an optional TOML file and
// command-line flags, in that order of precedence (flags win).
//
// Every parameter has one dotted name used both as a TOML key path and as a
// flag: `mapper.preprocess.voxel_leaf_m = 0.02` in the file, or
// `--mapper.preprocess.voxel_leaf_m=0.02` on the command line. The server's
// most used settings also have short flags (`--grpc`, `--log-level`,
// `--config`). helpText() lists every name with its type, default and
// meaning, generated from the same table the parser uses, so the docs cannot
// drift from the code.
//
// Pure functions; thread-safe. Parsing never throws: errors are Status values
// whose message names the file, the key and what is accepted.
#pragma once

#include <cstddef>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "semmap/core/mapper.h"
#include "semmap/core/queries.h"
#include "semmap/core/status.h"

namespace semmap::server {

// The `[labels]` table of a config file. It replaces LabelPolicy::defaults()
// as a whole (keys it omits are empty). LabelPolicy cannot list what it
// holds, so the table is kept beside the policy built from it, for toToml().
struct LabelTable {
  std::vector<std::vector<std::string>> association_groups;  // labels that may merge into one object
  std::map<std::string, std::vector<std::string>> synonyms;  // query term -> labels it finds
  std::vector<std::string> support_classes;                  // classes whose points come from horizontal planes
  std::map<std::string, SizeLimit> size_limits;              // label -> how large its objects can be

  LabelPolicy toPolicy() const;
  bool operator==(const LabelTable&) const = default;
};

// Who may do what. A token with kAdmin may do everything.
enum class Role {
  kRead,    // queries, change events, map listings and exports, metrics
  kIngest,  // stream frames
  kAdmin,   // create and delete maps, back up the database
};
std::string_view roleName(Role role);  // "read", "ingest", "admin"

// One bearer token of the `[auth.tokens]` table (config file only).
struct AuthToken {
  static constexpr std::size_t kMinLength = 16;  // shorter ones are guessable
  std::string name;   // for logs and messages: "dashboard", "robot-1"
  std::string token;  // the secret clients send: "Authorization: Bearer TOKEN"
  std::vector<Role> roles;
  bool operator==(const AuthToken&) const = default;
};

struct AuthConfig {
  // Empty: no checks, which is only allowed on loopback addresses unless
  // allow_insecure_remote.
  std::vector<AuthToken> tokens;
  bool allow_insecure_remote = false;
  bool operator==(const AuthConfig&) const = default;
};

// Bounds on what one query may ask for, so that no single request costs the
// server much more than listing a large map.
struct QueryLimits {
  static constexpr std::size_t kDefaultMaxLabels = 64;             // query terms per filter
  static constexpr std::size_t kDefaultMaxIds = 10'000;            // object ids per filter
  static constexpr std::size_t kDefaultMaxRegionVertices = 1'000;  // vertices of a region polygon
  static constexpr std::size_t kDefaultMaxTermLength = 256;        // bytes of a label or robot id
  std::size_t max_labels = kDefaultMaxLabels;
  std::size_t max_ids = kDefaultMaxIds;
  std::size_t max_region_vertices = kDefaultMaxRegionVertices;
  std::size_t max_term_length = kDefaultMaxTermLength;
  bool operator==(const QueryLimits&) const = default;
};

// TLS for both APIs (gRPC and HTTP), from PEM files. All empty: plaintext.
struct TlsConfig {
  std::string cert_file;       // the server's certificate chain, leaf first
  std::string key_file;        // its private key (unencrypted PEM)
  std::string client_ca_file;  // set: clients must present a certificate signed by these CAs (mutual TLS)
  bool enabled() const { return !cert_file.empty(); }
  bool operator==(const TlsConfig&) const = default;
};

struct ServerConfig {
  static constexpr const char* kDefaultGrpcAddress = "127.0.0.1:50051";  // loopback: safe without tokens
  static constexpr const char* kDefaultLogLevel = "info";                // trace, debug, info, warn, error, off
  static constexpr std::size_t kDefaultMaxMessageBytes = 64u << 20;      // a 640x480 float depth frame is 1.2 MB
  // Memory gRPC's transport may hold, all connections together, in units of
  // max_message_bytes when grpc_memory_bytes is 0: room for a few largest
  // messages at once. gRPC 1.51 checks a message's size only once all of it
  // has arrived (grpc/grpc#43012), so this is what bounds a client that
  // announces a huge message and keeps sending.
  static constexpr std::size_t kDefaultGrpcMemoryMessages = 4;
  static constexpr std::size_t kMinGrpcMemoryMessages = 2;               // a largest message, and the next one arriving
  static constexpr double kDefaultKeepaliveTimeS = 30.0;                 // ping idle connections (robots on Wi-Fi)
  static constexpr double kDefaultKeepaliveTimeoutS = 10.0;              // drop a connection whose ping is unanswered
  static constexpr std::size_t kDefaultQueueCapacity = 16;  // frames waiting per map
  static constexpr const char* kDefaultQueueFullPolicy = "block";  // block, drop_oldest or reject
  static constexpr std::size_t kDefaultWatchHistoryEvents = 100'000;  // change events held per map for resumption
  static constexpr double kDefaultShutdownGraceS = 5.0;               // time for frames in flight at SIGINT/SIGTERM
  static constexpr const char* kDefaultMapName = "default";
  static constexpr const char* kDefaultDbPath = "semmap.db";  // beside where semmapd runs; "" keeps maps in memory only
  static constexpr std::size_t kDefaultCommitBatchFrames = 8;  // frames queued together share one transaction
  // Threads, of all maps together, that prepare the frames of a batch (all
  // but the map update) in parallel; 0 = one per CPU core.
  static constexpr std::size_t kDefaultFrameThreads = 0;
  static constexpr std::size_t kDefaultChangeLogRetention = 100'000;  // change-log entries kept per map on disk
  static constexpr const char* kDefaultHttpAddress = "127.0.0.1:8080";  // the HTTP/JSON API and dashboard; "off" = none
  static constexpr std::size_t kDefaultHttpThreads = 2;  // asynchronous: open event streams hold no thread
  static constexpr double kDefaultSseKeepaliveS = 15.0;  // comment lines keep idle event streams open through proxies
  static constexpr std::size_t kDefaultMaxMaps = 256;    // each map has a writer thread and a frame queue
  static constexpr bool kDefaultCreateMapsOnIngest = true;  // a frame's map is created on first use
  static constexpr std::size_t kDefaultMaxRobotsPerMap = 1024;  // robot counters kept (and stored) per map
  // Each is evaluated after every frame: a bound on what clients can add to the writer's work.
  static constexpr std::size_t kDefaultMaxSubscriptionsPerMap = 1000;
  // Several semmapd on one PostgreSQL database (fleet_address set): a
  // follower looks this often for maps no instance writes (a takeover is
  // this long after PostgreSQL ends the dead writer's session) and catches
  // up on a missed notification.
  static constexpr double kDefaultFleetPollS = 0.5;

  std::string grpc_address = kDefaultGrpcAddress;
  std::string log_level = kDefaultLogLevel;
  std::size_t max_message_bytes = kDefaultMaxMessageBytes;
  std::size_t grpc_memory_bytes = 0;  // 0 = kDefaultGrpcMemoryMessages x max_message_bytes
  double keepalive_time_s = kDefaultKeepaliveTimeS;
  double keepalive_timeout_s = kDefaultKeepaliveTimeoutS;
  std::size_t queue_capacity = kDefaultQueueCapacity;
  std::string queue_full_policy = kDefaultQueueFullPolicy;
  std::size_t watch_history_events = kDefaultWatchHistoryEvents;
  double shutdown_grace_s = kDefaultShutdownGraceS;
  std::string default_map = kDefaultMapName;
  std::string db_path = kDefaultDbPath;
  std::size_t commit_batch_frames = kDefaultCommitBatchFrames;
  std::size_t frame_threads = kDefaultFrameThreads;
  std::size_t change_log_retention = kDefaultChangeLogRetention;
  std::string http_address = kDefaultHttpAddress;
  std::size_t http_threads = kDefaultHttpThreads;
  double sse_keepalive_s = kDefaultSseKeepaliveS;
  std::size_t max_maps = kDefaultMaxMaps;
  bool create_maps_on_ingest = kDefaultCreateMapsOnIngest;
  std::size_t max_robots_per_map = kDefaultMaxRobotsPerMap;
  std::size_t max_subscriptions_per_map = kDefaultMaxSubscriptionsPerMap;
  std::string fleet_address;  // "" = this semmapd alone writes its database
  std::string fleet_maps;     // comma-separated; "" = any map
  double fleet_poll_s = kDefaultFleetPollS;

  AuthConfig auth;
  TlsConfig tls;
  QueryLimits query_limits;
  MapperConfig mapper;  // every map's engine parameters
  OnConfig on;          // the "on" query
  // Set when a file had a [labels] table; mapper.labels was built from it
  // (applyToml() keeps the two in step). Unset: LabelPolicy::defaults().
  std::optional<LabelTable> label_table;

  // Checks the server fields (address HOST:PORT with port 0..65535, where 0
  // picks a free port; a known log level; sizes and times > 0), the TLS file
  // names (certificate and key together), the tokens (and that without tokens
  // or client certificates both APIs listen on loopback only, unless
  // auth.allow_insecure_remote), then every engine component; the message
  // starts with the failing key path, e.g. "mapper.preprocess: voxel_leaf_m
  // must be > 0".
  Status validate() const;
  // grpc_memory_bytes, or its default.
  // The fleet_* fields (part of validate()).
  Status validateFleet() const;
  // fleet_maps as a list; empty: any map.
  std::vector<std::string> fleetMaps() const;
  std::size_t grpcMemoryBytes() const {
    return grpc_memory_bytes != 0 ? grpc_memory_bytes : kDefaultGrpcMemoryMessages * max_message_bytes;
  }
};

struct CommandLine {
  ServerConfig config;
  bool show_help = false;
  bool show_version = false;
  bool print_config = false;  // --print-config: print toToml(config) and exit
};

// Parses argv (argv[0] is skipped): `--config FILE` is read first, then every
// other flag overrides it, in order. Unknown flags, bad values and unknown file
// keys are INVALID_ARGUMENT naming the flag or key. The result is validated.
// `--help` or `--version` anywhere returns at once (no file read, defaults).
StatusOr<CommandLine> parseCommandLine(int argc, const char* const* argv);

// Applies a TOML document to `config` (keys absent from the text keep their
// value). `source_name` is used in error messages (the file path). Checks
// types and ranges, not validate() (parseCommandLine() does that once all
// sources are in); on error `config` is unchanged.
Status applyToml(const std::string& toml_text, const std::string& source_name, ServerConfig& config);

// The full --help text.
std::string helpText();

// The configuration as a TOML document (every parameter, current values):
// `semmapd --print-config` output and the base of deploy/semmapd.toml.
std::string toToml(const ServerConfig& config);

// One parameter of the table that the parser, helpText() and toToml() share.
struct ParamInfo {
  std::string name;         // dotted key path and flag name: "mapper.preprocess.voxel_leaf_m"
  std::string type;         // STRING, NUM, INT, UINT or BOOL
  std::string value;        // in TOML syntax: 0.02, 30, true, "info"
  std::string description;  // one line
};

// Every parameter with its value in `config`, in help order. Per-class
// existence overrides appear once for each class that `config` has; the
// [labels] table, which is not a scalar, is not listed.
std::vector<ParamInfo> listParameters(const ServerConfig& config);

}  // namespace semmap::server
