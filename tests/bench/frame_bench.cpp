#include "frame_bench.h"

#include <malloc.h>
#include <sched.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <limits>
#include <optional>
#include <sstream>

#include "dataset.h"
#include "eval.h"
#include "reference_pipeline.h"
#include "semmap/core/mapper.h"

namespace semmap::bench {
namespace {

// The stages both pipelines have, in pipeline order; "frame" is the whole.
struct StageColumn {
  const char* name;
  double StageTimings::*ours;
  double ReferenceTimings::*reference;
};
constexpr StageColumn kStages[] = {
    {"transform", &StageTimings::transform_ms, &ReferenceTimings::transform_ms},
    {"preprocessing", &StageTimings::preprocess_ms, &ReferenceTimings::preprocess_ms},
    {"segmentation", &StageTimings::segmentation_ms, &ReferenceTimings::segmentation_ms},
    {"assignment", &StageTimings::assignment_ms, &ReferenceTimings::assignment_ms},
    {"association", &StageTimings::association_ms, &ReferenceTimings::association_ms},
    {"likelihood", &StageTimings::likelihood_ms, &ReferenceTimings::likelihood_ms},
    {"frame", &StageTimings::total_ms, &ReferenceTimings::total_ms},
};

// The PCL components the issue names, timed inside the reference, beside
// ours where ours has the same step (the visible-area hull has no
// counterpart: ours tests visibility per object against the depth image).
struct ComponentColumn {
  const char* name;
  const char* title;
  double ReferenceTimings::*reference;
  double StageTimings::*ours;  // null: no counterpart
};
constexpr ComponentColumn kReferenceComponents[] = {
    {"voxel_grid", "pcl::VoxelGrid", &ReferenceTimings::voxel_grid_ms, &StageTimings::voxel_ms},
    {"planes", "RANSAC planes + ExtractIndices", &ReferenceTimings::planes_ms, &StageTimings::planes_ms},
    {"outlier_removal", "pcl::StatisticalOutlierRemoval", &ReferenceTimings::outliers_ms, &StageTimings::outliers_ms},
    {"visible_area_hull", "visible-area pcl::ConvexHull", &ReferenceTimings::visible_area_ms, nullptr},
};

// A long run says how far it got on stderr (stdout carries the report).
constexpr std::size_t kProgressEveryFrames = 50;

double ratio(double reference, double ours) { return ours > 0.0 ? reference / ours : 0.0; }

Status pinToCpu(int cpu) {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  if (sched_setaffinity(0, sizeof set, &set) != 0) {
    return Status::InvalidArgument("--pin-cpu " + std::to_string(cpu) + ": " + std::strerror(errno));
  }
  return Status::Ok();
}

struct MapScore {
  std::size_t objects = 0;
  nlohmann::json eval;  // null without ground truth
  std::string summary;  // one line for the table
};

MapScore scoreMap(const std::vector<storage::MapFeature>& features,
                  const std::optional<std::vector<tools::GroundTruthObject>>& gt) {
  MapScore s;
  s.objects = features.size();
  s.summary = std::to_string(features.size()) + " objects";
  if (!gt) return s;
  const tools::EvalResult r = tools::evaluate(*gt, features, LabelPolicy::defaults());
  s.eval = tools::evalToJson(r);
  // Per-object scores ("matches") stay: PERFORMANCE.md compares shapes over
  // the ground-truth objects matched by both this map and the baseline's.
  s.summary += ", TP " + std::to_string(r.tp) + "/" + std::to_string(r.gt) + ", FP " + std::to_string(r.fp);
  if (r.tp > 0) {  // shape scores are over the matches
    s.summary += ", polygon IoU " + fixed(r.polygon.iou.mean, 3) + ", Hausdorff " +
                 fixed(r.polygon.hausdorff_m.mean, 3) + " m, CoM " + fixed(r.polygon.com_m.mean, 3) + " m";
  }
  return s;
}

// The map features of `mapper`'s objects, for scoring.
std::vector<storage::MapFeature> featuresOf(const Mapper& mapper) {
  std::vector<storage::MapFeature> features;
  for (const auto& [id, o] : mapper.objects().objects()) {
    features.push_back({std::to_string(id.value), o.label, o.shapes.footprint, o.shapes.obb, o.likelihood});
  }
  return features;
}

struct MapRun {
  std::vector<storage::MapFeature> features;
  std::vector<StageTimings> timings;  // of the applied frames
};

// Ours with each of `configs` over the first `total` frames (rejected ones
// skipped): every frame goes through each mapper in turn, the order
// reversed every other frame, so that their stage times see the same phase
// of the machine and the same caches.
StatusOr<std::vector<MapRun>> mapAlternating(const std::vector<MapperConfig>& configs, const tools::Dataset& dataset,
                                             std::size_t total) {
  std::vector<Mapper> mappers;
  for (const MapperConfig& config : configs) {
    SEMMAP_ASSIGN_OR_RETURN(Mapper mapper, Mapper::create(config));
    mappers.push_back(std::move(mapper));
  }
  std::vector<MapRun> runs(configs.size());
  for (std::size_t n = 0; n < total; ++n) {
    SEMMAP_ASSIGN_OR_RETURN(const Frame frame, tools::loadFrame(dataset, n));
    for (std::size_t turn = 0; turn < mappers.size(); ++turn) {
      const std::size_t m = n % 2 == 0 ? turn : mappers.size() - 1 - turn;
      StatusOr<FrameResult> result = mappers[m].apply(frame);
      if (result.ok()) runs[m].timings.push_back(result->timings);  // a refused frame was refused in the timed run too
    }
  }
  for (std::size_t m = 0; m < mappers.size(); ++m) runs[m].features = featuresOf(mappers[m]);
  return runs;
}

// One stage's times over the frames (ours' StageTimings or the reference's).
template <typename Timings>
LatencySummary summarizeStage(const std::vector<Timings>& timings, double Timings::*stage) {
  std::vector<double> v;
  for (const Timings& t : timings) v.push_back(t.*stage);
  return summarize(std::move(v));
}

Status retainFreedMemory() {
  // glibc's largest mmap threshold on 64-bit: blocks below it come from the
  // heap, which with trimming off is never handed back to the kernel.
  constexpr int kMaxMmapThresholdBytes = 32 << 20;
  if (mallopt(M_MMAP_THRESHOLD, kMaxMmapThresholdBytes) != 1 ||
      mallopt(M_TRIM_THRESHOLD, std::numeric_limits<int>::max()) != 1) {
    return Status::Internal("--retain-freed-memory: mallopt refused the thresholds");
  }
  return Status::Ok();
}

}  // namespace

StatusOr<BenchReport> runFrameBench(const FrameBenchOptions& options) {
  if (options.pin_cpu >= 0) SEMMAP_RETURN_IF_ERROR(pinToCpu(options.pin_cpu));
  if (options.retain_freed_memory) SEMMAP_RETURN_IF_ERROR(retainFreedMemory());
  StatusOr<tools::Dataset> dataset = tools::loadDataset(options.data_dir, options.detections_path);
  if (!dataset.ok()) return dataset.status();
  if (dataset->frames.empty()) return Status::InvalidArgument("dataset " + options.data_dir + " has no frames");
  std::optional<std::vector<tools::GroundTruthObject>> ground_truth;
  const std::string gt_path = (std::filesystem::path(options.data_dir) / "ground_truth.json").string();
  if (std::filesystem::exists(gt_path)) {
    StatusOr<std::vector<tools::GroundTruthObject>> gt = tools::readGroundTruth(gt_path);
    if (!gt.ok()) return gt.status();
    ground_truth = std::move(*gt);
  }

  const MapperConfig defaults;  // the engine as semmapd runs it by default
  StatusOr<Mapper> mapper = Mapper::create(defaults);
  if (!mapper.ok()) return mapper.status();
  ReferencePipeline reference;

  const std::size_t total =
      options.max_frames ? std::min(options.max_frames, dataset->frames.size()) : dataset->frames.size();
  std::vector<StageTimings> ours;
  std::vector<ReferenceTimings> theirs;
  std::size_t rejected = 0;
  std::string first_rejection;
  for (std::size_t n = 0; n < total; ++n) {
    StatusOr<Frame> frame = tools::loadFrame(*dataset, n);
    if (!frame.ok()) return frame.status();
    StatusOr<FrameResult> result = mapper->apply(*frame);
    if (!result.ok()) {
      // validateFrame refused it: the reference has no validation and must
      // not see what ours did not.
      if (rejected++ == 0) first_rejection = result.status().toString();
      continue;
    }
    ours.push_back(result->timings);
    theirs.push_back(reference.apply(*frame));
    if ((n + 1) % kProgressEveryFrames == 0) std::cerr << "semmap-bench frame: " << (n + 1) << "/" << total << " frames\n";
  }
  if (ours.empty()) return Status::InvalidArgument("every frame was rejected; the first: " + first_rejection);

  BenchReport report;
  nlohmann::json& j = report.json;
  j["benchmark"] = "frame";
  j["dataset"] = options.data_dir;
  j["frames"] = ours.size();
  j["rejected"] = rejected;
  j["pinned_cpu"] = options.pin_cpu;
  j["retain_freed_memory"] = options.retain_freed_memory;

  TextTable stages({"stage", "ours median ms", "ours p95 ms", "reference median ms", "reference p95 ms",
                    "ratio (reference / ours, median)"});
  for (const StageColumn& stage : kStages) {
    const LatencySummary sa = summarizeStage(ours, stage.ours), sb = summarizeStage(theirs, stage.reference);
    j["stages"][stage.name] = {
        {"ours_ms", toJson(sa)}, {"reference_ms", toJson(sb)}, {"ratio_median", ratio(sb.median, sa.median)}};
    stages.addRow({stage.name, fixed(sa.median, 2), fixed(sa.p95, 2), fixed(sb.median, 2), fixed(sb.p95, 2),
                   fixed(ratio(sb.median, sa.median), 2)});
  }
  j["ours_ms"] = j["stages"]["frame"]["ours_ms"];
  j["reference_ms"] = j["stages"]["frame"]["reference_ms"];
  j["ratio_median"] = j["stages"]["frame"]["ratio_median"];

  TextTable components({"reference component", "median ms", "p95 ms", "ours median ms", "ours p95 ms",
                         "ratio (reference / ours, median)"});
  for (const ComponentColumn& c : kReferenceComponents) {
    const LatencySummary s = summarizeStage(theirs, c.reference);
    j["reference_components_ms"][c.name] = toJson(s);
    if (!c.ours) {
      components.addRow({c.title, fixed(s.median, 2), fixed(s.p95, 2), "-", "-", "-"});
      continue;
    }
    const LatencySummary so = summarizeStage(ours, c.ours);
    j["components_ms"][c.name] = toJson(so);
    components.addRow({c.title, fixed(s.median, 2), fixed(s.p95, 2), fixed(so.median, 2), fixed(so.p95, 2),
                       fixed(ratio(s.median, so.median), 2)});
  }

  const std::vector<storage::MapFeature> ours_features = featuresOf(*mapper);
  std::vector<storage::MapFeature> reference_features;
  for (const ReferenceObject& o : reference.objects()) {
    reference_features.push_back({std::to_string(o.id), o.label, o.footprint, o.obb, o.likelihood});
  }
  const MapScore ours_score = scoreMap(ours_features, ground_truth);
  const MapScore reference_score = scoreMap(reference_features, ground_truth);
  j["maps"]["ours"] = {{"objects", ours_score.objects}, {"eval", ours_score.eval}};
  j["maps"]["reference"] = {{"objects", reference_score.objects}, {"eval", reference_score.eval}};
  std::string extra_maps;  // table lines of the maps made after the timed run
  if (ground_truth && options.seeds > 0) {
    j["maps"]["ours_other_seeds"] = nlohmann::json::array();
    for (std::size_t seed = 1; seed <= options.seeds; ++seed) {
      MapperConfig config = defaults;
      config.preprocess.planes.random_seed = static_cast<int>(seed);
      StatusOr<std::vector<MapRun>> runs = mapAlternating({config}, *dataset, total);
      if (!runs.ok()) return runs.status().withContext("plane-sample seed " + std::to_string(seed));
      const MapScore score = scoreMap(runs->front().features, ground_truth);
      j["maps"]["ours_other_seeds"].push_back({{"seed", seed}, {"objects", score.objects}, {"eval", score.eval}});
      extra_maps += "                   ours, plane-sample seed " + std::to_string(seed) + ": " + score.summary + "\n";
      std::cerr << "semmap-bench frame: plane-sample seed " << seed << "/" << options.seeds << " mapped\n";
    }
    MapperConfig exact = defaults;
    exact.preprocess.outliers.enabled = true;  // the paper's stage, with PCL's exact rule
    exact.preprocess.outliers.statistic_cell_m = 0.0;
    StatusOr<std::vector<MapRun>> runs = mapAlternating({defaults, exact}, *dataset, total);
    if (!runs.ok()) return runs.status().withContext("exact outlier statistic");
    const MapRun &default_run = (*runs)[0], &exact_run = (*runs)[1];
    const MapScore score = scoreMap(exact_run.features, ground_truth);
    const LatencySummary frame_ms = summarizeStage(exact_run.timings, &StageTimings::total_ms);
    const LatencySummary outliers_ms = summarizeStage(exact_run.timings, &StageTimings::outliers_ms);
    const LatencySummary default_frame_ms = summarizeStage(default_run.timings, &StageTimings::total_ms);
    const LatencySummary default_outliers_ms = summarizeStage(default_run.timings, &StageTimings::outliers_ms);
    j["maps"]["ours_exact_outliers"] = {{"objects", score.objects},
                                        {"eval", score.eval},
                                        {"frame_ms", toJson(frame_ms)},
                                        {"outlier_removal_ms", toJson(outliers_ms)},
                                        {"default_frame_ms", toJson(default_frame_ms)},
                                        {"default_outlier_removal_ms", toJson(default_outliers_ms)}};
    extra_maps += "                   ours with outlier removal (exact statistic): " + score.summary + "; frame median " +
                  fixed(frame_ms.median, 2) + " ms, outlier removal " + fixed(outliers_ms.median, 2) +
                  " ms (the default, taking the frames in turn with it: " + fixed(default_frame_ms.median, 2) +
                  " ms, " + fixed(default_outliers_ms.median, 2) + " ms)\n";
    std::cerr << "semmap-bench frame: exact outlier statistic mapped\n";
  }

  std::ostringstream table;
  table << "frame pipeline: " << ours.size() << " frames of " << options.data_dir << " (" << rejected
        << " rejected), one thread"
        << (options.pin_cpu >= 0 ? ", pinned to CPU " + std::to_string(options.pin_cpu) : "")
        << (options.retain_freed_memory ? ", freed memory retained" : "") << "\n\n"
        << stages.render() << "\n"
        << components.render() << "\n"
        << "map after the run: ours " << ours_score.summary << "\n"
        << "                   reference " << reference_score.summary << "\n"
        << extra_maps;
  report.table = table.str();
  return report;
}

}  // namespace semmap::bench
