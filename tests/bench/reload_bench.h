// `semmap-bench reload`: a synthetic map (synthetic_map.h) of N objects,
// once with point clouds and once without, written with storage::MapStore
// into its own SQLite file; then, for each file:
//   - bytes per object: the file's size / N; the in-memory size of the
//     ObjectMap estimated from its containers (allocations as glibc sizes
//     them, R-tree entries at R*-tree fill); and the resident-set growth
//     of loading it / N;
//   - in process: MapStore::open + loadAll without clouds (objects_s: what
//     semmapd reads before it serves: objects decoded, R-tree rebuilt), then
//     in another store the whole map with clouds (reload_s);
//   - semmapd with that file (unless --no-server): seconds from exec until it
//     listens and answers queries (semmapd_start_s), the load time semmapd
//     logs itself, seconds from exec until it has applied a frame sent as
//     soon as it listens (the dataset's first frame: semmapd_first_frame_s),
//     until it has answered a query for the point cloud of the object it
//     reads last, asked right after that frame (semmapd_first_cloud_s), and
//     until it logs that it has read every point cloud (semmapd_clouds_s).
//
// JSON: {"benchmark": "reload", "objects",
//        "with_clouds" | "without_clouds": {"points_per_object", "write_s", "file_bytes",
//            "file_bytes_per_object", "memory_bytes_per_object_estimate", "rss_bytes_per_object",
//            "objects_s", "open_s", "load_s", "reload_s", "semmapd_start_s", "semmapd_load_ms",
//            "semmapd_first_frame_s", "semmapd_first_cloud_s", "semmapd_clouds_s"},
//        "frame": which frame semmapd got (absent with --no-server)}
// (the semmapd_* keys are null with --no-server)
#pragma once

#include <cstddef>
#include <string>

#include "bench_common.h"

namespace semmap::bench {

struct ReloadBenchOptions {
  static constexpr std::size_t kDefaultObjects = 100'000;

  std::size_t objects = kDefaultObjects;
  bool server = true;
  std::string semmapd;   // the binary
  std::string data_dir;  // its first frame is sent to semmapd right after the start
};

StatusOr<BenchReport> runReloadBench(const ReloadBenchOptions& options);

}  // namespace semmap::bench
