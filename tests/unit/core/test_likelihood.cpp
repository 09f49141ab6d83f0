// Existence likelihood (paper, Sec. III-E): L = a * h / (1 / (h + m) + h + m)
// over a sliding window; deletion needs enough observations and a low L.
#include <gtest/gtest.h>

#include "semmap/core/likelihood.h"

namespace semmap {
namespace {

ExistenceHistory historyOf(int hits, int misses, int window = LikelihoodConfig::kDefaultWindowSize) {
  ExistenceHistory h;
  for (int i = 0; i < hits; ++i) h.record(true, window);
  for (int i = 0; i < misses; ++i) h.record(false, window);
  return h;
}

TEST(ExistenceLikelihood, ExactValuesOfTheFormula) {
  EXPECT_DOUBLE_EQ(existenceLikelihood(1, 0), 0.5);                          // 1 / (1 + 1)
  EXPECT_DOUBLE_EQ(existenceLikelihood(2, 0), 2.0 / 2.5);                    // 0.8
  EXPECT_DOUBLE_EQ(existenceLikelihood(2, 1), 2.0 / (1.0 / 3.0 + 3.0));      // 0.6
  EXPECT_DOUBLE_EQ(existenceLikelihood(30, 0), 30.0 / (1.0 / 30.0 + 30.0));  // 0.99889
  EXPECT_NEAR(existenceLikelihood(30, 0), 0.999, 0.001);
  EXPECT_DOUBLE_EQ(existenceLikelihood(0, 5), 0.0);
  EXPECT_DOUBLE_EQ(existenceLikelihood(0, 0), 0.0) << "no observations: no evidence";
}

TEST(ExistenceLikelihood, ScaleMultiplies) {
  EXPECT_DOUBLE_EQ(existenceLikelihood(1, 0, 2.0), 1.0);
  EXPECT_DOUBLE_EQ(existenceLikelihood(3, 2, 0.5), 0.5 * 3.0 / (0.2 + 5.0));
}

TEST(ExistenceLikelihood, MissesPullItDown) {
  double previous = existenceLikelihood(5, 0);
  for (int misses = 1; misses <= 10; ++misses) {
    const double l = existenceLikelihood(5, misses);
    EXPECT_LT(l, previous) << misses << " misses";
    previous = l;
  }
}

TEST(ExistenceHistory, CountsHitsAndMisses) {
  const ExistenceHistory h = historyOf(3, 2);
  EXPECT_EQ(h.hits(), 3);
  EXPECT_EQ(h.misses(), 2);
  EXPECT_EQ(h.observations(), 5);
  EXPECT_DOUBLE_EQ(h.likelihood(1.0), 3.0 / (0.2 + 5.0));
  const std::vector<bool> expected = {true, true, true, false, false};
  EXPECT_EQ(h.window(), expected) << "oldest first";
}

TEST(ExistenceHistory, WindowOfThirtyDropsTheOldest) {
  ExistenceHistory h;
  h.record(false, 30);  // the oldest: a miss
  for (int i = 0; i < 29; ++i) h.record(true, 30);
  EXPECT_EQ(h.observations(), 30);
  EXPECT_EQ(h.misses(), 1);
  h.record(true, 30);  // pushes the miss out
  EXPECT_EQ(h.observations(), 30);
  EXPECT_EQ(h.hits(), 30);
  EXPECT_EQ(h.misses(), 0);
  EXPECT_DOUBLE_EQ(h.likelihood(1.0), existenceLikelihood(30, 0));
  h.record(false, 30);  // drops a hit, adds a miss
  EXPECT_EQ(h.hits(), 29);
  EXPECT_EQ(h.misses(), 1);
  EXPECT_EQ(h.window().front(), true);
  EXPECT_EQ(h.window().back(), false);
}

TEST(ExistenceHistory, RebuiltFromAStoredWindowRecountsHits) {
  const ExistenceHistory h(std::vector<bool>{true, false, true, true});
  EXPECT_EQ(h.hits(), 3);
  EXPECT_EQ(h.misses(), 1);
}

TEST(ExistenceHistory, NoDeletionBeforeTenObservations) {
  const LikelihoodConfig config;
  ASSERT_EQ(config.min_observations, 10);
  ASSERT_DOUBLE_EQ(config.delete_below, 0.25);
  EXPECT_FALSE(historyOf(0, 9).shouldDelete(config)) << "L = 0 but only 9 observations";
  EXPECT_TRUE(historyOf(0, 10).shouldDelete(config));
}

TEST(ExistenceHistory, DeletionNeedsLikelihoodBelowAQuarter) {
  const LikelihoodConfig config;
  // 3 hits of 10: 3 / 10.1 = 0.297 keeps it; of 11: 3 / 11.09 = 0.271 keeps it;
  // of 12: 3 / 12.083 = 0.248 deletes it.
  EXPECT_FALSE(historyOf(3, 7).shouldDelete(config));
  EXPECT_FALSE(historyOf(3, 8).shouldDelete(config));
  EXPECT_TRUE(historyOf(3, 9).shouldDelete(config));
  // 2 hits of 10: 2 / 10.1 = 0.198.
  EXPECT_TRUE(historyOf(2, 8).shouldDelete(config));
  EXPECT_FALSE(historyOf(30, 0).shouldDelete(config));
}

TEST(ExistenceConfig, PerClassOverrideIsCaseInsensitive) {
  ExistenceConfig config;
  LikelihoodConfig mug;
  mug.window_size = 10;
  mug.min_observations = 5;
  config.per_class["Mug"] = mug;
  EXPECT_EQ(config.forLabel("Mug").window_size, 10);
  EXPECT_EQ(config.forLabel("mug").window_size, 10);
  EXPECT_EQ(config.forLabel("  MUG ").window_size, 10);
  EXPECT_EQ(config.forLabel("Chair").window_size, LikelihoodConfig::kDefaultWindowSize);
  EXPECT_TRUE(config.validate().ok());
}

TEST(ExistenceConfig, OverrideChangesWhenAnObjectIsDeleted) {
  ExistenceConfig config;
  LikelihoodConfig quick;
  quick.min_observations = 3;
  config.per_class["cup"] = quick;
  const ExistenceHistory three_misses = historyOf(0, 3);
  EXPECT_TRUE(three_misses.shouldDelete(config.forLabel("Cup")));
  EXPECT_FALSE(three_misses.shouldDelete(config.forLabel("Chair")));
}

TEST(LikelihoodConfig, ValidateRejectsBadValues) {
  LikelihoodConfig c;
  EXPECT_TRUE(c.validate().ok());
  c.window_size = 0;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c = {};
  c.scale = 0.0;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c = {};
  c.delete_below = 1.5;
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c = {};
  c.min_observations = 31;  // more than the window can hold
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);

  ExistenceConfig e;
  LikelihoodConfig bad;
  bad.window_size = -1;
  e.per_class["Mug"] = bad;
  const Status s = e.validate();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("Mug"), std::string::npos) << s;
}

}  // namespace
}  // namespace semmap
