#include "replay.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <sstream>

namespace semmap::tools {

StatusOr<ReplaySummary> replayDataset(const Dataset& dataset, Mapper& mapper, const ReplayOptions& options) {
  ReplaySummary s;
  const std::size_t stride = std::max<std::size_t>(1, options.stride);
  std::size_t total = (dataset.frames.size() + stride - 1) / stride;
  if (options.max_frames) total = std::min(total, options.max_frames);
  for (std::size_t n = 0; n < total; ++n) {
    const auto t0 = std::chrono::steady_clock::now();
    StatusOr<Frame> frame = loadFrame(dataset, n * stride);
    if (!frame.ok()) return frame.status();
    s.load_ms_total += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    StatusOr<FrameResult> result = mapper.apply(*frame);
    ++s.frames;
    if (!result.ok()) {
      if (s.rejected++ == 0) s.first_error = result.status().toString();
    } else {
      s.observations += result->observations;
      s.timings.push_back(result->timings);
    }
    if (options.progress) options.progress(n + 1, total);
  }
  return s;
}

std::string timingTable(const ReplaySummary& s) {
  struct Row {
    const char* name;
    double StageTimings::*field;
  };
  const Row rows[] = {{"transform", &StageTimings::transform_ms},
                      {"preprocessing", &StageTimings::preprocess_ms},
                      {"  voxel grid", &StageTimings::voxel_ms},
                      {"  planes", &StageTimings::planes_ms},
                      {"  outlier removal", &StageTimings::outliers_ms},
                      {"segmentation", &StageTimings::segmentation_ms},
                      {"assignment + shapes", &StageTimings::assignment_ms},
                      {"association + update", &StageTimings::association_ms},
                      {"likelihood", &StageTimings::likelihood_ms},
                      {"whole frame", &StageTimings::total_ms}};
  std::ostringstream out;
  char line[160];
  std::snprintf(line, sizeof line, "%zu frames applied, %zu rejected, %zu observations\n\n", s.timings.size(),
                s.rejected, s.observations);
  out << line << "stage                  | mean ms | median ms | p95 ms\n"
      << "-----------------------|---------|-----------|-------\n";
  for (const Row& r : rows) {
    std::vector<double> v;
    for (const StageTimings& t : s.timings) v.push_back(t.*r.field);
    if (v.empty()) break;
    std::sort(v.begin(), v.end());
    double mean = 0.0;
    for (double x : v) mean += x;
    mean /= static_cast<double>(v.size());
    std::snprintf(line, sizeof line, "%-22s | %7.2f | %9.2f | %6.2f\n", r.name, mean, v[v.size() / 2],
                  v[std::min(v.size() - 1, v.size() * 95 / 100)]);
    out << line;
  }
  double association = 0.0;
  for (const StageTimings& t : s.timings) association += t.association_ms;
  if (s.observations) {
    std::snprintf(line, sizeof line, "association + update per object: %.3f ms\n", association / s.observations);
    out << line;
  }
  return out.str();
}

}  // namespace semmap::tools
