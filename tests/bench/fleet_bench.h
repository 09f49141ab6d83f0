// `semmap-bench fleet --db URL`: two semmapd sharing one PostgreSQL database
// (server.fleet_address, server.fleet_poll_s at its default), on loopback.
//
// Follower staleness: frames of the dataset go to the map's writer over one
// stream, `window` ahead (as semmapctl replay); a second client polls the
// follower's GetMap back to back. Staleness of a map version = the first time
// the follower answered with it or later, minus the time the writer's durable
// ack for it arrived (negative: the follower answered before the ack reached
// the client).
//
// Takeover: `kills` times, the writer is SIGKILLed right after the acks of a
// few frames; takeover = from the kill to the first frame the other instance
// applies durably (it is probed every 20 ms). The killed instance is started
// again and is the next writer's follower.
//
// JSON: {"benchmark": "fleet", "frames", "window", "poll_s", "staleness_ms": {"median", "p95", "max", ...},
//        "kills", "takeover_ms": {"median", "max", ...}, "durable_frames_lost"}
#pragma once

#include <cstddef>
#include <string>

#include "bench_common.h"

namespace semmap::bench {

struct FleetBenchOptions {
  static constexpr std::size_t kDefaultFrames = 100;
  static constexpr std::size_t kDefaultKills = 10;
  static constexpr std::size_t kDefaultWindow = 4;  // as semmapctl replay

  std::string db;  // a postgresql:// URL of an empty database (schema)
  std::string data_dir;
  std::size_t frames = kDefaultFrames;
  std::size_t kills = kDefaultKills;
  std::size_t window = kDefaultWindow;
  std::string semmapd;  // the binary
};

StatusOr<BenchReport> runFleetBench(const FleetBenchOptions& options);

}  // namespace semmap::bench
