// `semmap-bench query`: queries on synthetic maps (synthetic_map.h) of each
// requested size.
//   In process: core's query functions on the ObjectMap, one thread, each
//   kind for `seconds`:
//     near     nearPairs: objects of a class term within 1 m of one object (by id)
//     nearest  nearestObjects: the 3 nearest objects of a class term to a point
//     region   findObjects: objects whose centroid lies in a 2 m circle
//     label    findObjects: every object of a class term
//   Over gRPC: the map stored with MapStore (without clouds) and served by a
//   semmapd child process; `clients` threads, each with its own connection,
//   keep `in_flight` asynchronous Near / Nearest calls (same inputs as above)
//   in flight for `seconds` each; queries per second over all threads, and
//   the CPU time per answered call of semmapd and of the client threads
//   (microseconds; -1 if unreadable). Then the same load on MapService.GetMap
//   (next to no work: gRPC's, loopback's and the clients' own cost).
//
// JSON: {"benchmark": "query", "clients", "in_flight", "seconds",
//        "maps": {"<objects>": {"build_s", "floor_side_m",
//            "in_process_ms": {"near" | "nearest" | "region" | "label":
//                              {"median", "p95", "p99", "mean", "max", "count", "mean_results"}},
//            "grpc": {"near" | "nearest" | "get_map": {"qps", "errors", "latency_ms": {...},
//                     "server_cpu_us_per_call", "client_cpu_us_per_call"}},
//            "semmapd_start_s"}}}
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "bench_common.h"

namespace semmap::bench {

struct QueryBenchOptions {
  // 16 calls at once: a few planners, dashboards and robots asking.
  static constexpr std::size_t kDefaultClients = 2;
  static constexpr std::size_t kDefaultInFlight = 8;
  static constexpr double kDefaultSeconds = 2.0;

  std::vector<std::size_t> objects = {1'000, 10'000, 100'000};
  double seconds = kDefaultSeconds;  // per query kind and map size, in process and over gRPC
  std::size_t clients = kDefaultClients;
  std::size_t in_flight = kDefaultInFlight;  // calls each client keeps in flight
  bool grpc = true;
  std::string semmapd;  // the binary
};

StatusOr<BenchReport> runQueryBench(const QueryBenchOptions& options);

}  // namespace semmap::bench
