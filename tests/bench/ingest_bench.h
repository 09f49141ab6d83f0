// `semmap-bench ingest`: ingest throughput of a semmapd child process (fresh
// database, gRPC on loopback). For each stream count, that many Ingest
// streams start together, each replaying the same first `frames` frames of
// the dataset with their depth PNGs as they are (loaded into memory first,
// so disk reads do not count), at most `window` frames ahead of their
// replies, as `semmapctl replay` does. By default each stream feeds its own
// map (maps are applied in parallel, one writer each); with --shared-map all
// streams of a run feed one map as different robots.
//
// Sustained frames/s = frames answered OK / (last reply - first send); ack
// latency = send to reply per frame, measured by the client (it includes the
// wait in the map's queue and the database commit).
//
// With --db URL the server keeps its maps in that PostgreSQL database
// (schema), which should be empty; by default in a fresh SQLite file.
//
// JSON: {"benchmark": "ingest", "dataset", "frames_per_stream", "window", "maps": "one per stream" | "shared",
//        "database": "sqlite" | "postgresql",
//        "streams": {"<n>": {"frames", "rejected", "seconds", "frames_per_s",
//                             "ack_latency_ms": {"median", "p95", "p99", ...},
//                             "server_ms": {"decode" | "queue" | "pipeline" | "commit": {...}}}}}
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "bench_common.h"

namespace semmap::bench {

struct IngestBenchOptions {
  static constexpr std::size_t kDefaultFramesPerStream = 50;
  static constexpr std::size_t kDefaultWindow = 4;  // as semmapctl replay

  std::string data_dir;
  std::size_t frames_per_stream = kDefaultFramesPerStream;
  std::vector<std::size_t> streams = {1, 2, 4};
  std::size_t window = kDefaultWindow;
  bool shared_map = false;
  std::string db;       // a postgresql:// URL; empty: a fresh SQLite file
  std::string semmapd;  // the binary
};

StatusOr<BenchReport> runIngestBench(const IngestBenchOptions& options);

}  // namespace semmap::bench
