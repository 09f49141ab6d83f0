// `semmap-bench subscriptions`: what standing queries add to a frame. A
// Mapper starts from a synthetic map (synthetic_map.h, 1 000 objects by
// default, laid around the dataset's first camera, so that frames change
// some of its objects as well as their own) and applies the dataset's frames;
// after each, as a map's writer does, --subscriptions standing queries (a mix
// of region, "on" and "near" queries over the synthetic classes) take the
// frame's change set. Per frame: the apply time, then the subscriptions'
// time, on one thread, so that the ratio of the medians is the growth of the
// frame pipeline's median.
//
// JSON: {"benchmark": "subscriptions", "dataset", "frames", "objects", "subscriptions",
//        "frame_ms": {"median", "p95", "p99", "mean", "max", "count"},
//        "with_subscriptions_ms": {...},   // frame + subscriptions
//        "subscriptions_ms": {...},        // the subscriptions alone
//        "ratio_median",                   // with_subscriptions / frame
//        "transitions"}                    // ENTER and EXIT events the subscriptions produced
#pragma once

#include <cstddef>
#include <string>

#include "bench_common.h"

namespace semmap::bench {

struct SubscriptionBenchOptions {
  static constexpr std::size_t kDefaultObjects = 1000;
  static constexpr std::size_t kDefaultSubscriptions = 100;

  std::string data_dir;
  std::size_t max_frames = 0;  // 0 = every frame of the folder
  std::size_t objects = kDefaultObjects;
  std::size_t subscriptions = kDefaultSubscriptions;
};

StatusOr<BenchReport> runSubscriptionBench(const SubscriptionBenchOptions& options);

}  // namespace semmap::bench
