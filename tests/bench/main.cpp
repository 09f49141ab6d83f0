// semmap-bench: the performance benchmarks of issue 7. Each subcommand
// prints a table, or with --json one JSON object whose keys name the figures
// (documented in the subcommand's header). They measure and report; they
// never fail because something is slow. Exit codes: 0 done, 1 a run failed
// (a dataset or semmapd missing, a query erroring), 2 bad arguments.
#include <iostream>
#include <set>
#include <string>

#include "bench_common.h"
#include "cli_args.h"
#include "fleet_bench.h"
#include "frame_bench.h"
#include "ingest_bench.h"
#include "query_bench.h"
#include "reload_bench.h"
#include "semmap/storage/sql.h"
#include "subscription_bench.h"

namespace {

using semmap::Status;
using semmap::StatusOr;
using semmap::bench::BenchReport;
namespace tools = semmap::tools;

constexpr const char* kDefaultData = SEMMAP_BENCH_DEFAULT_DATA;
constexpr const char* kDefaultSemmapd = SEMMAP_BENCH_SEMMAPD;

std::string usage() {
  std::string s =
      "Usage: semmap-bench SUBCOMMAND [OPTIONS] [--json]\n"
      "\n"
      "Subcommands (each prints a table; --json prints one JSON object instead):\n"
      "  frame    semmap's engine against the PCL reference pipeline, per stage, on one thread\n"
      "  ingest   frames/s and ack latency over gRPC with 1, 2, 4 concurrent Ingest streams\n"
      "  query    near / nearest / region / label queries in process; near / nearest (and GetMap, the\n"
      "           setup's ceiling) qps and CPU per call over gRPC\n"
      "  reload   bytes per object (with and without clouds) and reload time of a stored map\n"
      "  subscriptions  frame time of a served map with and without standing queries\n"
      "  fleet    two semmapd on one PostgreSQL database: follower staleness, takeover after SIGKILL\n"
      "\n"
      "frame [--data DIR] [--frames N] [--detections FILE] [--pin-cpu CPU] [--retain-freed-memory]\n"
      "      [--seeds N]\n"
      "  --data DIR         dataset folder (default ";
  s += kDefaultData;
  s += ")\n"
       "  --frames N         first N frames only (default 0 = all)\n"
       "  --detections FILE  detections .jsonl instead of DIR/detections.jsonl\n"
       "  --pin-cpu CPU      pin the process to one CPU (default: not pinned; both pipelines are\n"
       "                     single-threaded either way)\n"
       "  --retain-freed-memory  keep freed memory in the process (no page faults for buffers\n"
       "                     re-allocated every frame); default: the heap as the process\n"
       "                     was started (semmapd sets GLIBC_TUNABLES of its own)\n"
       "  --seeds N          then map again (untimed) with plane-sample seeds 1..N, for the\n"
       "                     mapping metrics' spread (default 4; 0 = none), and with every\n"
       "                     outlier removal on, every point its own statistic (N > 0 only)\n"
       "\n"
       "ingest [--data DIR] [--frames N] [--streams LIST] [--window N] [--shared-map] [--db URL] [--semmapd PATH]\n"
       "  --frames N         frames per stream (default 50)\n"
       "  --streams LIST     concurrent stream counts to run (default 1,2,4)\n"
       "  --window N         frames in flight per stream (default 4, as semmapctl replay)\n"
       "  --shared-map       all streams of a run into one map (default: one map per stream)\n"
       "  --db URL           keep the maps in this empty PostgreSQL database (schema) instead of a fresh SQLite file\n"
       "\n"
       "query [--objects LIST] [--seconds S] [--clients N] [--in-flight N] [--no-grpc] [--semmapd PATH]\n"
       "  --objects LIST     synthetic map sizes (default 1000,10000,100000)\n"
       "  --seconds S        per query kind and map size (default 2)\n"
       "  --clients N        gRPC client threads, each with its own connection (default 2)\n"
       "  --in-flight N      calls each client thread keeps in flight (default 8)\n"
       "  --no-grpc          in-process queries only\n"
       "\n"
       "reload [--objects N] [--data DIR] [--no-server] [--semmapd PATH]\n"
       "  --objects N        objects in the synthetic map (default 100000)\n"
       "  --data DIR         dataset whose first frame semmapd gets right after its start\n"
       "  --no-server        skip timing semmapd's start with the map\n"
       "\n"
       "subscriptions [--data DIR] [--frames N] [--objects N] [--subscriptions N]\n"
       "  --frames N         first N frames only (default 0 = all)\n"
       "  --objects N        objects of the synthetic map both maps start from (default 1000)\n"
       "  --subscriptions N  standing queries on the second map (default 100)\n"
       "\n"
       "fleet --db URL [--data DIR] [--frames N] [--kills N] [--semmapd PATH]\n"
       "  --db URL           an empty PostgreSQL database (schema) the two instances share\n"
       "  --frames N         frames to the writer while the follower is polled (default 100)\n"
       "  --kills N          SIGKILLs of the writer, each timed to the other's takeover (default 10)\n"
       "\n"
       "  --semmapd PATH     the server binary (default ";
  s += kDefaultSemmapd;
  s += ")\n"
       "  --json             one JSON object on stdout (keys: see tests/bench/*_bench.h)\n"
       "  --help             this text\n";
  return s;
}

int usageError(const std::string& message) {
  std::cerr << "semmap-bench: " << message << "\n(see semmap-bench --help)\n";
  return 2;
}

template <typename T>
bool take(const StatusOr<T>& parsed, T& out, Status& error) {
  if (!parsed.ok()) {
    error = parsed.status();
    return false;
  }
  out = *parsed;
  return true;
}

// Parses the subcommand's options and runs it. Sets `usage_error` for bad
// arguments (exit code 2) as opposed to failed runs (1).
StatusOr<BenchReport> run(const std::string& command, const tools::Args& args, bool& usage_error) {
  usage_error = true;
  Status error;
  const std::string semmapd = args.get("--semmapd", kDefaultSemmapd);
  if (command == "frame") {
    semmap::bench::FrameBenchOptions o;
    o.data_dir = args.get("--data", kDefaultData);
    o.detections_path = args.get("--detections");
    std::uint64_t frames = 0;
    if (args.has("--frames") && !take(tools::parseCount(args.get("--frames"), "--frames"), frames, error)) return error;
    o.max_frames = frames;
    if (args.has("--pin-cpu")) {
      std::uint64_t cpu = 0;
      if (!take(tools::parseCount(args.get("--pin-cpu"), "--pin-cpu"), cpu, error)) return error;
      o.pin_cpu = static_cast<int>(cpu);
    }
    o.retain_freed_memory = args.flags.count("--retain-freed-memory") > 0;
    if (args.has("--seeds")) {
      std::uint64_t seeds = 0;
      if (!take(tools::parseCount(args.get("--seeds"), "--seeds"), seeds, error)) return error;
      o.seeds = seeds;
    }
    usage_error = false;
    return semmap::bench::runFrameBench(o);
  }
  if (command == "ingest") {
    semmap::bench::IngestBenchOptions o;
    o.data_dir = args.get("--data", kDefaultData);
    o.semmapd = semmapd;
    o.shared_map = args.flags.count("--shared-map") > 0;
    o.db = args.get("--db");
    if (!o.db.empty() && !semmap::storage::isPostgresUrl(o.db)) {
      return Status::InvalidArgument("--db takes a postgresql:// URL (without it: a fresh SQLite file)");
    }
    std::uint64_t n = 0;
    if (args.has("--frames")) {
      if (!take(tools::parseCount(args.get("--frames"), "--frames"), n, error)) return error;
      if (n == 0) return Status::InvalidArgument("--frames needs at least 1 frame per stream");
      o.frames_per_stream = n;
    }
    if (args.has("--window")) {
      if (!take(tools::parseCount(args.get("--window"), "--window"), n, error)) return error;
      if (n == 0) return Status::InvalidArgument("--window needs at least 1");
      o.window = n;
    }
    if (args.has("--streams") &&
        !take(semmap::bench::parseCountList(args.get("--streams"), "--streams"), o.streams, error)) {
      return error;
    }
    usage_error = false;
    return semmap::bench::runIngestBench(o);
  }
  if (command == "query") {
    semmap::bench::QueryBenchOptions o;
    o.semmapd = semmapd;
    o.grpc = args.flags.count("--no-grpc") == 0;
    if (args.has("--objects") &&
        !take(semmap::bench::parseCountList(args.get("--objects"), "--objects"), o.objects, error)) {
      return error;
    }
    if (args.has("--seconds") &&
        !take(semmap::bench::parseSeconds(args.get("--seconds"), "--seconds"), o.seconds, error)) {
      return error;
    }
    if (args.has("--clients")) {
      std::uint64_t n = 0;
      if (!take(tools::parseCount(args.get("--clients"), "--clients"), n, error)) return error;
      if (n == 0) return Status::InvalidArgument("--clients needs at least 1");
      o.clients = n;
    }
    if (args.has("--in-flight")) {
      std::uint64_t n = 0;
      if (!take(tools::parseCount(args.get("--in-flight"), "--in-flight"), n, error)) return error;
      if (n == 0) return Status::InvalidArgument("--in-flight needs at least 1");
      o.in_flight = n;
    }
    usage_error = false;
    return semmap::bench::runQueryBench(o);
  }
  if (command == "subscriptions") {
    semmap::bench::SubscriptionBenchOptions o;
    o.data_dir = args.get("--data", kDefaultData);
    std::uint64_t n = 0;
    if (args.has("--frames")) {
      if (!take(tools::parseCount(args.get("--frames"), "--frames"), n, error)) return error;
      o.max_frames = n;
    }
    if (args.has("--objects")) {
      if (!take(tools::parseCount(args.get("--objects"), "--objects"), n, error)) return error;
      o.objects = n;
    }
    if (args.has("--subscriptions")) {
      if (!take(tools::parseCount(args.get("--subscriptions"), "--subscriptions"), n, error)) return error;
      o.subscriptions = n;
    }
    usage_error = false;
    return semmap::bench::runSubscriptionBench(o);
  }
  if (command == "reload") {
    semmap::bench::ReloadBenchOptions o;
    o.semmapd = semmapd;
    o.data_dir = args.get("--data", kDefaultData);
    o.server = args.flags.count("--no-server") == 0;
    if (args.has("--objects")) {
      std::uint64_t n = 0;
      if (!take(tools::parseCount(args.get("--objects"), "--objects"), n, error)) return error;
      if (n == 0) return Status::InvalidArgument("--objects needs at least 1");
      o.objects = n;
    }
    usage_error = false;
    return semmap::bench::runReloadBench(o);
  }
  if (command == "fleet") {
    semmap::bench::FleetBenchOptions o;
    o.db = args.get("--db");
    o.data_dir = args.get("--data", kDefaultData);
    o.semmapd = semmapd;
    if (o.db.empty()) return Status::InvalidArgument("fleet needs --db postgresql://... (an empty database or schema)");
    std::uint64_t n = 0;
    if (args.has("--frames")) {
      if (!take(tools::parseCount(args.get("--frames"), "--frames"), n, error)) return error;
      if (n == 0) return Status::InvalidArgument("--frames needs at least 1");
      o.frames = n;
    }
    if (args.has("--kills")) {
      if (!take(tools::parseCount(args.get("--kills"), "--kills"), n, error)) return error;
      o.kills = n;
    }
    usage_error = false;
    return semmap::bench::runFleetBench(o);
  }
  return Status::InvalidArgument("unknown subcommand '" + command + "'");
}

// The options each subcommand accepts; anything else is a usage error.
struct Accepted {
  std::set<std::string> valued, flags;
};
const Accepted* acceptedOptions(const std::string& command) {
  static const Accepted frame{{"--data", "--frames", "--detections", "--pin-cpu", "--seeds"},
                              {"--json", "--help", "--retain-freed-memory"}};
  static const Accepted ingest{{"--data", "--frames", "--streams", "--window", "--db", "--semmapd"},
                               {"--json", "--help", "--shared-map"}};
  static const Accepted query{{"--objects", "--seconds", "--clients", "--in-flight", "--semmapd"}, {"--json", "--help", "--no-grpc"}};
  static const Accepted reload{{"--objects", "--data", "--semmapd"}, {"--json", "--help", "--no-server"}};
  static const Accepted subscriptions{{"--data", "--frames", "--objects", "--subscriptions"}, {"--json", "--help"}};
  static const Accepted fleet{{"--db", "--data", "--frames", "--kills", "--semmapd"}, {"--json", "--help"}};
  if (command == "frame") return &frame;
  if (command == "subscriptions") return &subscriptions;
  if (command == "ingest") return &ingest;
  if (command == "query") return &query;
  if (command == "reload") return &reload;
  if (command == "fleet") return &fleet;
  return nullptr;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) return usageError("missing subcommand (frame, ingest, query, reload, subscriptions or fleet)");
  const std::string command = argv[1];
  if (command == "--help" || command == "-h" || command == "help") {
    std::cout << usage();
    return 0;
  }
  const Accepted* accepted = acceptedOptions(command);
  if (!accepted)
    return usageError("unknown subcommand '" + command + "' (frame, ingest, query, reload, subscriptions or fleet)");
  StatusOr<tools::Args> args = tools::parseArgs(argc, argv, 2, accepted->valued, accepted->flags);
  if (!args.ok()) return usageError(command + ": " + args.status().message());
  if (args->flags.count("--help")) {
    std::cout << usage();
    return 0;
  }
  if (!args->positional.empty()) {
    return usageError(command + ": unexpected argument '" + args->positional.front() + "' (options start with --)");
  }
  bool usage_error = false;
  StatusOr<BenchReport> report = run(command, *args, usage_error);
  if (!report.ok()) {
    if (usage_error) return usageError(command + ": " + report.status().message());
    std::cerr << "semmap-bench " << command << ": " << report.status().message() << "\n";
    return 1;
  }
  if (args->flags.count("--json")) {
    std::string invocation = "semmap-bench";
    for (int i = 1; i < argc; ++i) invocation += std::string(" ") + argv[i];
    report->json["command"] = invocation;
    std::cout << report->json.dump(2) << "\n";
  } else {
    std::cout << report->table;
  }
  return 0;
}
