// Existence likelihood (paper, Sec. III-E): L = a * h / (1 / (h + m) + h + m)
// over a sliding window, reported; and the existence filter that confirms
// and deletes objects.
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

ExistenceBelief beliefOf(const std::vector<bool>& observations, const LikelihoodConfig& config = {}) {
  ExistenceBelief b = ExistenceBelief::born(config);
  for (bool hit : observations) b.update(hit, config);
  return b;
}

TEST(ExistenceBelief, ANewObjectIsTentativeAndThreeObservationsConfirmIt) {
  const LikelihoodConfig config;
  EXPECT_FALSE(ExistenceBelief::born(config).confirmed());
  EXPECT_NEAR(ExistenceBelief::born(config).probability(), 0.2, 1e-12);
  // log-odds: -1.386 + 1.609 per hit: 0.556, 0.862, 0.969.
  EXPECT_NEAR(beliefOf({true}).probability(), 0.5 / (0.5 + 0.4), 1e-9);  // 0.2 * 5 / (0.2 * 5 + 0.8)
  EXPECT_FALSE(beliefOf({true, true}).confirmed());
  EXPECT_TRUE(beliefOf({true, true, true}).confirmed());
}

TEST(ExistenceBelief, AGhostSeenOnceIsDroppedAfterFiveMisses) {
  const LikelihoodConfig config;
  EXPECT_FALSE(beliefOf({true, false, false, false, false}).shouldDelete(config));
  const ExistenceBelief ghost = beliefOf({true, false, false, false, false, false});
  EXPECT_TRUE(ghost.shouldDelete(config)) << ghost.probability();
  EXPECT_FALSE(ghost.confirmed()) << "a ghost from one hallucinated box never becomes confirmed";
}

TEST(ExistenceBelief, ConfirmationStaysAndAGoneObjectIsDroppedInBoundedTime) {
  const LikelihoodConfig config;
  ExistenceBelief b = beliefOf(std::vector<bool>(100, true));
  EXPECT_NEAR(b.probability(), config.max_probability, 1e-9) << "capped";
  int misses = 0;
  while (!b.shouldDelete(config)) {
    b.update(false, config);
    ++misses;
    EXPECT_TRUE(b.confirmed());
  }
  // (logit(0.99999) - logit(0.1)) / -log(0.5 / 0.9) = 23.3; the paper's
  // window of 30 hits falls below 0.25 on the 23rd miss.
  EXPECT_EQ(misses, 24);
}

TEST(ExistenceBelief, SurvivesWhileObservedInMoreThanAQuarterOfTheFrames) {
  const LikelihoodConfig config;
  // Break-even recall: -log(0.5 / 0.9) / (log(5) - log(0.5 / 0.9)) = 0.268.
  std::vector<bool> third, fifth;
  for (int i = 0; i < 300; ++i) third.push_back(i % 3 == 0), fifth.push_back(i % 5 == 0);
  EXPECT_FALSE(beliefOf(third).shouldDelete(config));
  ExistenceBelief b = ExistenceBelief::born(config);
  bool deleted = false;
  for (bool hit : fifth) {
    b.update(hit, config);
    deleted |= b.shouldDelete(config);
  }
  EXPECT_TRUE(deleted);
}

TEST(ExistenceBelief, MergeKeepsTheStrongerAndConfirmation) {
  ExistenceBelief weak = beliefOf({true});
  const ExistenceBelief strong = beliefOf({true, true, true, true});
  weak.mergeWith(strong);
  EXPECT_TRUE(weak.confirmed());
  EXPECT_DOUBLE_EQ(weak.logOdds(), strong.logOdds());
}

TEST(ExistenceConfig, PerClassOverrideIsCaseInsensitive) {
  ExistenceConfig config;
  LikelihoodConfig mug;
  mug.window_size = 10;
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
  quick.delete_below = 0.15;
  config.per_class["cup"] = quick;
  const ExistenceBelief four_misses = beliefOf({true, false, false, false, false});  // p = 0.106
  EXPECT_TRUE(four_misses.shouldDelete(config.forLabel("Cup")));
  EXPECT_FALSE(four_misses.shouldDelete(config.forLabel("Chair")));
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
  c.detection_probability = 0.05;  // below the false-alarm rate: a hit would be evidence against
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c = {};
  c.confirm_above = 0.1;  // below the birth prior
  EXPECT_EQ(c.validate().code(), StatusCode::kInvalidArgument);
  c = {};
  c.max_probability = 1.0;  // certainty would never be undone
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
