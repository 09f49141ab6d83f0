// `semmap-bench frame`: semmap's engine (semmap::Mapper, stage times from its
// FrameResult) and the reference pipeline (reference_pipeline.h) applied to
// the same frames of a dataset folder, in the same process, one after the
// other on the same thread. Frame loading (PNG decoding) is not timed.
//
// JSON: {"benchmark": "frame", "dataset", "frames", "rejected", "pinned_cpu", "retain_freed_memory",
//        "ours_ms": {"median", "p95", "p99", "mean", "max", "count"}, "reference_ms": {...},
//        "ratio_median",   // reference / ours, whole frame
//        "stages": {"transform" | "preprocessing" | "segmentation" | "assignment" |
//                   "association" | "likelihood" | "frame":
//                   {"ours_ms": {...}, "reference_ms": {...}, "ratio_median"}},
//        "reference_components_ms": {"voxel_grid" | "planes" | "outlier_removal" | "visible_area_hull": {...}},
//        "components_ms": {"voxel_grid" | "planes" | "outlier_removal": {...}},   // ours' same steps
//        "maps": {"ours" | "reference": {"objects", "eval"},   // eval null without ground_truth.json
//                 "ours_other_seeds": [{"seed", "objects", "eval"}],   // with ground truth and --seeds
//                 "ours_exact_outliers": {"objects", "eval", "frame_ms": {...}, "outlier_removal_ms": {...},
//                                         "default_frame_ms": {...}, "default_outlier_removal_ms": {...}}}}
//                    // with ground truth and --seeds: ours with every point's own outlier statistic, and the
//                    // default configuration's times in the same run (the two take every frame in turn)
#pragma once

#include <cstddef>
#include <string>

#include "bench_common.h"

namespace semmap::bench {

struct FrameBenchOptions {
  std::string data_dir;
  std::string detections_path;  // empty = DIR/detections.jsonl
  std::size_t max_frames = 0;   // 0 = every frame of the folder
  int pin_cpu = -1;             // pin the process to this CPU; -1 = leave it to the scheduler
  // Keep freed memory in the process (mallopt: no trimming, no mmap for
  // blocks below 32 MiB), so that buffers re-allocated every frame do not
  // page-fault again: shows how much of a stage is the allocator's and the
  // kernel's rather than the pipeline's. Off = glibc's default heap, as the
  // process was started (semmapd itself re-execs with heap tunables, server/main.cpp).
  bool retain_freed_memory = false;
  // After the timed run, ours again (untimed) with plane-sample seeds 1 ..
  // seeds instead of the default (PlaneRemovalConfig::random_seed): how far
  // the mapping metrics move with the random subset alone, i.e. what a
  // change of one or two in TP or FP means. Only with ground truth. Then,
  // at the default seed, ours with the paper's statistical outlier removal
  // on, every point its own statistic (OutlierRemovalConfig: enabled,
  // statistic_cell_m 0, PCL's rule), taking every frame in turn with the
  // default configuration: the map and frame time of the stage the
  // default leaves out, both timed alike (in the timed run, each of ours'
  // frames follows a reference frame).
  static constexpr std::size_t kDefaultSeeds = 4;
  std::size_t seeds = kDefaultSeeds;
};

StatusOr<BenchReport> runFrameBench(const FrameBenchOptions& options);

}  // namespace semmap::bench
