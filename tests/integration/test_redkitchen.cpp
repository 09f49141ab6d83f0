// End-to-end on real data: replays redkitchen through the engine and scores
// the map with the paper's metrics. The bundled 63-frame sample runs on any
// clone; the full 500 frames come from ../shared/data (the test fails with a
// clear message if that folder is missing).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <optional>

#include "dataset.h"
#include "eval.h"
#include "semmap/storage/geojson.h"
#include "noise.h"
#include "replay.h"
#include "semmap/core/mapper.h"
#include "semmap/core/queries.h"

namespace semmap {
namespace {

struct RunResult {
  tools::EvalResult eval;
  tools::ReplaySummary summary;
  std::size_t objects = 0;
  ObjectMap map;
};

// The map object matched to a ground-truth id as a true positive, if any.
std::optional<ObjectId> matchOf(const tools::EvalResult& eval, const std::string& gt_id) {
  for (const auto& m : eval.matches) {
    if (m.gt_id == gt_id && m.tp) return ObjectId{std::stoull(m.map_id)};
  }
  return std::nullopt;
}

// The polygon IoU of the map object matched to a ground-truth id (0 if none).
double iouOf(const tools::EvalResult& eval, const std::string& gt_id) {
  for (const auto& m : eval.matches) {
    if (m.gt_id == gt_id) return m.polygon_iou;
  }
  return 0.0;
}

RunResult replayAndScore(const std::string& dir, const tools::DetectorNoise* noise = nullptr) {
  RunResult r;
  auto dataset = tools::loadDataset(dir);
  EXPECT_TRUE(dataset.ok()) << dataset.status();
  if (!dataset.ok()) return r;
  if (noise) dataset->detections = tools::addDetectorNoise(dataset->detections, dataset->intrinsics, *noise);
  auto mapper = Mapper::create(MapperConfig{});
  EXPECT_TRUE(mapper.ok()) << mapper.status();
  auto summary = tools::replayDataset(*dataset, *mapper);
  EXPECT_TRUE(summary.ok()) << summary.status();
  r.summary = *summary;
  r.objects = mapper->objects().size();
  r.map = mapper->objects();

  // Score through the same GeoJSON file the CLI writes and eval reads.
  const std::string path = std::string(::testing::TempDir()) + "/redkitchen-map.geojson";
  EXPECT_TRUE(storage::writeJsonFile(path, storage::mapToGeoJson(mapper->objects())).ok());
  auto features = storage::readMapGeoJson(path);
  auto gt = tools::readGroundTruth(dir + "/ground_truth.json");
  EXPECT_TRUE(features.ok() && gt.ok());
  r.eval = tools::evaluate(*gt, *features, LabelPolicy::defaults());
  std::printf("%s\n%s", tools::evalToTable(r.eval).c_str(), tools::timingTable(r.summary).c_str());
  return r;
}

TEST(RedkitchenSample, ReplayBuildsAScoredMap) {
  const RunResult r = replayAndScore(SEMMAP_SAMPLE_DIR);
  EXPECT_EQ(r.summary.frames, 63u);
  EXPECT_EQ(r.summary.rejected, 0u) << r.summary.first_error;
  EXPECT_GT(r.objects, 5u);
  // A sparse sample (every 8th frame) still finds most well-observed objects
  // (13 of 16 when this floor was set), the table among them.
  EXPECT_GE(r.eval.tp, 11) << tools::evalToTable(r.eval);
  EXPECT_TRUE(matchOf(r.eval, "table_1").has_value()) << tools::evalToTable(r.eval);
}

// Queries a task planner asks, on the map replayed from real frames (called from
// the eval test so one full replay, a minute and a half, serves both).
void expectKitchenQueries(const RunResult& r) {
  const LabelPolicy labels = LabelPolicy::defaults();
  const auto table = matchOf(r.eval, "table_1"), mug = matchOf(r.eval, "mug_2"), box = matchOf(r.eval, "box_1"),
             chair = matchOf(r.eval, "chair_1");
  ASSERT_TRUE(table && mug && box && chair) << tools::evalToTable(r.eval);

  // "cups on the table": the mug standing on it, found through the synonym.
  ObjectFilter cups;
  cups.labels = {"cup"};
  ObjectFilter tables;
  tables.labels = {"table"};
  auto on = onPairs(r.map, labels, cups, tables);
  ASSERT_TRUE(on.ok()) << on.status();
  EXPECT_TRUE(std::any_of(on->begin(), on->end(), [&](const ObjectPair& p) { return p.a == *mug && p.b == *table; }));

  // "cups near the box within 0.5 m": mug_2 stands about 15 cm from box_1.
  ObjectFilter boxes;
  boxes.labels = {"Box"};
  auto near = nearPairs(r.map, labels, cups, boxes, 0.5);
  ASSERT_TRUE(near.ok()) << near.status();
  EXPECT_TRUE(std::any_of(near->begin(), near->end(), [&](const ObjectPair& p) { return p.a == *mug && p.b == *box; }));
  EXPECT_TRUE(std::is_sorted(near->begin(), near->end(),
                             [](const ObjectPair& x, const ObjectPair& y) { return x.distance_m < y.distance_m; }));

  // "nearest chair to me", standing at the west end of the table.
  ObjectFilter chairs;
  chairs.labels = {"chair"};
  auto nearest = nearestObjects(r.map, labels, {-1.3, 1.4}, 1, chairs);
  ASSERT_TRUE(nearest.ok()) << nearest.status();
  ASSERT_EQ(nearest->size(), 1u);
  EXPECT_EQ(nearest->front().id, *chair);
}

// The two wall-mounted screens touch; each must be its own object (merging
// every overlapping object made one object of 3x tv_1's area). Strips of the
// wall below and above them, left where a frame's RANSAC missed the wall,
// made them twice as deep as they are: the remembered wall removes them.
void expectTheTwoScreensApart(const tools::EvalResult& eval) {
  std::map<std::string, const tools::EvalMatch*> tv;
  for (const auto& m : eval.matches) tv[m.gt_id] = &m;
  ASSERT_TRUE(tv.count("tv_1") && tv.count("tv_2")) << tools::evalToTable(eval);
  EXPECT_NE(tv["tv_1"]->map_id, tv["tv_2"]->map_id);
  EXPECT_GE(tv["tv_1"]->polygon_iou, 0.5) << tools::evalToTable(eval);
  EXPECT_GE(tv["tv_2"]->polygon_iou, 0.35) << tools::evalToTable(eval);
}

TEST(RedkitchenFull, ReplayEvalAndQueries) {
  const std::string dir = SEMMAP_SHARED_DATA_DIR "/redkitchen";
  ASSERT_TRUE(std::filesystem::exists(dir + "/detections.jsonl"))
      << "the full redkitchen set is expected at " << dir << " (a checkout of the project with ../shared beside it)";
  const RunResult r = replayAndScore(dir);
  EXPECT_EQ(r.summary.frames, 500u);
  EXPECT_EQ(r.summary.rejected, 0u) << r.summary.first_error;
  // Regression floor, below the figures the README reports for this run
  // (headline: over all matched pairs; beside it over the TPs only); the
  // issue's goals (TP >= 14, IoU >= 0.65, ...) are tracked there.
  EXPECT_GE(r.eval.tp, SEMMAP_REDKITCHEN_MIN_TP) << tools::evalToTable(r.eval);
  EXPECT_LE(r.eval.fp, 2) << tools::evalToTable(r.eval);
  EXPECT_GE(r.eval.polygon.iou.mean, 0.68);
  EXPECT_LE(r.eval.polygon.hausdorff_m.mean, 0.12);
  EXPECT_LE(r.eval.polygon.com_m.mean, 0.06);
  EXPECT_GE(r.eval.polygon_tp.iou.mean, 0.68);
  expectKitchenQueries(r);
  expectTheTwoScreensApart(r.eval);
  // mug_1 took table points in frames whose RANSAC missed the table (the
  // mapped table's band removes them now); book_2 lies 1 cm above the table
  // and its footprint comes from its boxes on the table's plane.
  EXPECT_TRUE(matchOf(r.eval, "mug_1").has_value()) << tools::evalToTable(r.eval);
  EXPECT_TRUE(matchOf(r.eval, "book_2").has_value()) << tools::evalToTable(r.eval);
  // book_1's thickest leaflets show 1-4 cm above the table: its boxes on the
  // plane, not those patches, give its footprint (0.38 IoU from the patches,
  // 0.51 from the plane when this was written).
  EXPECT_GE(iouOf(r.eval, "book_1"), 0.45) << tools::evalToTable(r.eval);
  // Strips of the TV wall that a frame's RANSAC missed go whole with the
  // remembered wall (tv_2 0.46 without); the keyboard, flush with the
  // counter front and seen over its edge, stays: the counter front is
  // remembered as low as it is there (0.63 with the strips behind it, 0.41
  // when the counter front's wall reached as high as the cabinet beside it).
  EXPECT_GE(iouOf(r.eval, "tv_2"), 0.5) << tools::evalToTable(r.eval);
  EXPECT_GE(iouOf(r.eval, "keyboard_1"), 0.8) << tools::evalToTable(r.eval);
}

TEST(RedkitchenFull, NoisyDetectorStillGivesAUsableMap) {
  // A detector that misses 20 % of the boxes, jitters every edge by 8 px,
  // confuses 10 % with a similar class (Book/Box, Chair/Couch, ...) and
  // hallucinates 0.1 boxes per frame (seed fixed: the run is repeatable).
  const std::string dir = SEMMAP_SHARED_DATA_DIR "/redkitchen";
  ASSERT_TRUE(std::filesystem::exists(dir + "/detections.jsonl")) << "the full redkitchen set is expected at " << dir;
  const tools::DetectorNoise noise;
  const RunResult r = replayAndScore(dir, &noise);
  EXPECT_EQ(r.summary.rejected, 0u) << r.summary.first_error;
  EXPECT_GE(r.eval.tp, SEMMAP_REDKITCHEN_NOISY_MIN_TP) << tools::evalToTable(r.eval);
  EXPECT_GE(r.eval.polygon.iou.mean, 0.60);
}

TEST(RedkitchenFull, HeavyNoiseServesFewGhosts) {
  // Issue 26's heavy detector: 40 % of boxes dropped, 15 px jitter, label
  // swaps, one hallucinated box a frame scored like true ones, miss bursts.
  // Ghosts seen once are pruned before they are confirmed (the paper's rule
  // kept 44 of them for this seed, waiting for 10 observations each).
  const std::string dir = SEMMAP_SHARED_DATA_DIR "/redkitchen";
  ASSERT_TRUE(std::filesystem::exists(dir + "/detections.jsonl")) << "the full redkitchen set is expected at " << dir;
  auto noise = tools::DetectorNoise::profile("heavy");
  ASSERT_TRUE(noise.ok()) << noise.status();
  const RunResult r = replayAndScore(dir, &*noise);
  EXPECT_EQ(r.summary.rejected, 0u) << r.summary.first_error;
  EXPECT_LE(r.eval.fp, 6) << tools::evalToTable(r.eval);
  EXPECT_GE(r.eval.tp, 11) << tools::evalToTable(r.eval);
  // Jittered boxes over tv_1 and the cabinet below it overlapped the screen's
  // footprint and merged into it (0.32 IoU); together they are taller than a
  // screen can be, so they are another object now (0.58).
  EXPECT_GE(iouOf(r.eval, "tv_1"), 0.5) << tools::evalToTable(r.eval);
  std::size_t tentative = 0;
  for (const auto& [id, o] : r.map.objects()) tentative += o.belief.confirmed() ? 0 : 1;
  EXPECT_EQ(r.objects - tentative, static_cast<std::size_t>(r.eval.tp + r.eval.fp)) << "eval scores confirmed objects";
}

}  // namespace
}  // namespace semmap
