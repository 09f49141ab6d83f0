// semmapd's Prometheus metrics, rendered in the text exposition format
// (version 0.0.4) for GET /metrics. Frame stage times and query latencies
// are histograms observed as they happen; per-map figures (frames, objects,
// queue depth) are read from the maps when scraped. Thread-safe: observing
// takes a mutex for a few additions, negligible next to a frame or a query.
#pragma once

#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include "live_map.h"
#include "semmap/core/mutex.h"

namespace semmap::server {

class Histogram {
 public:
  explicit Histogram(std::vector<double> upper_bounds_s);
  void observe(double seconds);
  // `name{labels,le="..."}` lines, cumulative, then _sum and _count.
  void render(const std::string& name, const std::string& labels, std::string& out) const;

 private:
  std::vector<double> upper_bounds_;
  std::vector<std::uint64_t> counts_;  // per bucket, not cumulative; last = +Inf
  double sum_ = 0.0;
  std::uint64_t count_ = 0;
};

// The stages of StageTimings, in the order they are rendered.
inline constexpr std::string_view kFrameStages[] = {"decode",     "transform",   "preprocess", "segmentation",
                                                    "assignment", "association", "likelihood", "total",
                                                    "queue",      "commit"};

class Metrics {
 public:
  Metrics();

  // Milliseconds per stage of one applied frame, in kFrameStages order.
  void observeFrame(const std::vector<double>& stage_ms);
  void observeQuery(std::string_view method, std::string_view transport, double seconds);
  void countHttpResponse(int status);
  void streamOpened(std::string_view transport);
  void streamClosed(std::string_view transport);

  // Every metric, with `maps` giving the per-map series.
  std::string render(const std::vector<std::pair<std::string, MapStats>>& maps) const;

 private:
  mutable Mutex mutex_;
  std::vector<Histogram> frame_stages_ SEMMAP_GUARDED_BY(mutex_);                               // kFrameStages order
  std::map<std::pair<std::string, std::string>, Histogram> queries_ SEMMAP_GUARDED_BY(mutex_);  // (method, transport)
  std::map<int, std::uint64_t> http_responses_ SEMMAP_GUARDED_BY(mutex_);                       // by status code
  std::map<std::string, std::int64_t> open_streams_ SEMMAP_GUARDED_BY(mutex_);                  // by transport
};

}  // namespace semmap::server
