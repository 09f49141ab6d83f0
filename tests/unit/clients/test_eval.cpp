#include <gtest/gtest.h>

#include <cmath>

#include "eval.h"

namespace semmap::tools {
namespace {

Polygon2 square(double x0, double y0, double side) {
  return {{x0, y0}, {x0 + side, y0}, {x0 + side, y0 + side}, {x0, y0 + side}};
}

storage::MapFeature feature(const std::string& id, const std::string& label, Polygon2 footprint) {
  storage::MapFeature f;
  f.id = id;
  f.label = label;
  f.obb = minAreaRectangle(convexHull(footprint));
  f.footprint = std::move(footprint);
  return f;
}

TEST(Eval, MatchedPairGivesKnownMetrics) {
  const std::vector<GroundTruthObject> gt = {{"t", "Table", square(0, 0, 1), false}};
  // Shifted by 0.1 m in x: IoU = 0.9 / 1.1, Hausdorff = CoM distance = 0.1 m.
  const std::vector<storage::MapFeature> map = {feature("1", "Table", square(0.1, 0, 1))};
  const EvalResult r = evaluate(gt, map, LabelPolicy::defaults());
  EXPECT_EQ(r.gt, 1);
  EXPECT_EQ(r.tp, 1);
  EXPECT_EQ(r.fp, 0);
  EXPECT_NEAR(r.polygon.iou.mean, 0.9 / 1.1, 1e-9);
  EXPECT_NEAR(r.polygon.hausdorff_m.mean, 0.1, 1e-6);
  EXPECT_NEAR(r.polygon.com_m.mean, 0.1, 1e-9);
  EXPECT_NEAR(r.obb.iou.mean, 0.9 / 1.1, 1e-9);
  EXPECT_NEAR(r.obb.com_m.mean, 0.1, 1e-9);
  EXPECT_DOUBLE_EQ(r.polygon.iou.std, 0.0);
}

TEST(Eval, LabelsMustAgreeAfterTheAssociationGroups) {
  const std::vector<GroundTruthObject> gt = {{"m", "Mug", square(0, 0, 0.1), false}};
  EXPECT_EQ(evaluate(gt, {feature("1", "Box", square(0, 0, 0.1))}, LabelPolicy::defaults()).tp, 0);
  EXPECT_EQ(evaluate(gt, {feature("1", "Coffee cup", square(0, 0, 0.1))}, LabelPolicy::defaults()).tp, 1);
}

TEST(Eval, MatchingIsOneToOneAndATruePositiveNeedsIouAboveHalf) {
  const std::vector<GroundTruthObject> gt = {{"a", "Chair", square(0, 0, 1), false},
                                             {"b", "Chair", square(5, 0, 1), false}};
  // Two map chairs on top of "a" (only one can match), one far from both,
  // and one on "b" with IoU exactly 1/3 (a matched pair, not a TP).
  const std::vector<storage::MapFeature> map = {
      feature("1", "Chair", square(0, 0, 1)), feature("2", "Chair", square(0.05, 0, 1)),
      feature("3", "Chair", square(9, 9, 1)), feature("4", "Chair", square(5.5, 0, 1))};
  const EvalResult r = evaluate(gt, map, LabelPolicy::defaults());
  EXPECT_EQ(r.tp, 1);
  EXPECT_EQ(r.fp, 3);
  ASSERT_EQ(r.matches.size(), 2u);
  EXPECT_EQ(r.matches[0].map_id, "1");  // the better of the two candidates
  EXPECT_TRUE(r.matches[0].tp);
  EXPECT_EQ(r.matches[1].map_id, "4");
  EXPECT_FALSE(r.matches[1].tp);
  ASSERT_EQ(r.missed_gt.size(), 1u);
  EXPECT_EQ(r.missed_gt[0], "b");
}

TEST(Eval, HeadlineAveragesAllMatchedPairsAndTpOnlyIsBeside) {
  // As the paper's code scored: a poor same-label match (IoU 1/3) pulls the
  // headline down; the TP-only average ignores it.
  const std::vector<GroundTruthObject> gt = {{"a", "Chair", square(0, 0, 1), false},
                                             {"b", "Chair", square(5, 0, 1), false},
                                             {"c", "Mug", square(9, 0, 1), false}};
  const std::vector<storage::MapFeature> map = {feature("1", "Chair", square(0, 0, 1)),
                                                feature("2", "Chair", square(5.5, 0, 1)),
                                                feature("3", "Book", square(9, 0, 1))};
  const EvalResult r = evaluate(gt, map, LabelPolicy::defaults());
  EXPECT_EQ(r.matches.size(), 2u);  // the book is no pair for the mug
  EXPECT_NEAR(r.polygon.iou.mean, (1.0 + 1.0 / 3.0) / 2.0, 1e-9);
  EXPECT_NEAR(r.polygon_tp.iou.mean, 1.0, 1e-9);
  EXPECT_NEAR(r.polygon.com_m.mean, 0.25, 1e-9);
  EXPECT_NEAR(r.polygon_tp.com_m.mean, 0.0, 1e-9);
  const auto j = evalToJson(r);
  EXPECT_NEAR(j["polygon"]["iou"]["mean"].get<double>(), (1.0 + 1.0 / 3.0) / 2.0, 1e-9);
  EXPECT_NEAR(j["polygon_tp"]["iou"]["mean"].get<double>(), 1.0, 1e-9);
  EXPECT_EQ(j["pairs"], 2);
  EXPECT_EQ(j["tp"], 1);
  EXPECT_EQ(j["fp"], 2);
}

TEST(Eval, JsonHasThePaperMetrics) {
  const std::vector<GroundTruthObject> gt = {{"t", "Table", square(0, 0, 1), false}};
  const auto j = evalToJson(evaluate(gt, {feature("1", "Table", square(0, 0, 1))}, LabelPolicy::defaults()));
  EXPECT_EQ(j["gt"], 1);
  EXPECT_EQ(j["tp"], 1);
  EXPECT_EQ(j["fp"], 0);
  EXPECT_DOUBLE_EQ(j["polygon"]["iou"]["mean"].get<double>(), 1.0);
  EXPECT_TRUE(j["obb"]["hausdorff_m"].contains("std"));
  EXPECT_TRUE(j["polygon"]["com_m"].contains("mean"));
}

}  // namespace
}  // namespace semmap::tools
