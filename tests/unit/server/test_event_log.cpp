// The change history behind Watch: whole frames in order, bounded, resumable
// while held, and clear errors when not.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>

#include "event_log.h"

namespace semmap::server {
namespace {

using ::testing::HasSubstr;

std::vector<ChangeEvent> frameEvents(std::initializer_list<std::uint64_t> ids) {
  std::vector<ChangeEvent> out;
  for (std::uint64_t id : ids) {
    ChangeEvent e;
    e.object_id = ObjectId{id};
    out.push_back(e);
  }
  return out;
}

std::vector<std::pair<std::uint64_t, std::uint64_t>> versionsAndIds(const std::vector<ChangeEvent>& events) {
  std::vector<std::pair<std::uint64_t, std::uint64_t>> out;
  for (const auto& e : events) out.emplace_back(e.map_version, e.object_id.value);
  return out;
}

TEST(EventLog, ReadsWholeFramesAfterAVersion) {
  EventLog log(100);
  log.append(1, frameEvents({1, 2}));
  log.append(2, frameEvents({3}));
  log.append(3, frameEvents({1, 3, 4}));
  auto all = log.readAfter(0, 100);
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(versionsAndIds(*all), (std::vector<std::pair<std::uint64_t, std::uint64_t>>{
                                      {1, 1}, {1, 2}, {2, 3}, {3, 1}, {3, 3}, {3, 4}}));
  auto later = log.readAfter(2, 100);
  ASSERT_TRUE(later.ok());
  EXPECT_EQ(later->size(), 3u);
  // A batch limit never splits a frame: 2 events asked, frame 1 has 2, so
  // only frame 1; a limit of 1 still returns all of frame 3.
  EXPECT_EQ(log.readAfter(0, 2)->size(), 2u);
  EXPECT_EQ(log.readAfter(2, 1)->size(), 3u);
  EXPECT_TRUE(log.readAfter(3, 100)->empty()) << "nothing new yet";
  EXPECT_EQ(log.lastVersion(), 3u);
}

TEST(EventLog, EvictsOldFramesAndSaysWhenAResumeIsNoLongerPossible) {
  EventLog log(3);
  log.append(1, frameEvents({1, 2}));
  log.append(2, frameEvents({3}));
  log.append(3, frameEvents({4, 5}));  // 5 events > 3: frame 1 goes
  EXPECT_EQ(log.size(), 3u) << "frames 2 and 3 are held";
  EXPECT_TRUE(log.readAfter(1, 10).ok()) << "everything after version 1 is still held";
  auto too_old = log.readAfter(0, 10);
  EXPECT_EQ(too_old.status().code(), StatusCode::kOutOfRange);
  EXPECT_THAT(too_old.status().message(), HasSubstr("starts after map version 1"));
  auto future = log.readAfter(7, 10);
  EXPECT_EQ(future.status().code(), StatusCode::kOutOfRange);
  EXPECT_THAT(future.status().message(), HasSubstr("in the future"));
}

std::vector<SubscriptionTransition> transitionsOf(std::initializer_list<std::pair<std::uint64_t, std::uint64_t>> ids) {
  std::vector<SubscriptionTransition> out;
  for (const auto& [subscription, object] : ids) {
    SubscriptionTransition t;
    t.subscription = subscription;
    t.subject = ObjectId{object};
    out.push_back(t);
  }
  return out;
}

std::vector<std::pair<std::uint64_t, std::uint64_t>> versionsAndSubjects(
    const std::vector<SubscriptionTransition>& transitions) {
  std::vector<std::pair<std::uint64_t, std::uint64_t>> out;
  for (const auto& t : transitions) out.emplace_back(t.map_version, t.subject.value);
  return out;
}

TEST(EventLog, HoldsEachSubscriptionsTransitionsWithTheirFramesAndEndsThemWhenDeleted) {
  EventLog log(4);
  log.append(1, frameEvents({1}), transitionsOf({{7, 1}}));
  log.append(2, frameEvents({2}), transitionsOf({{8, 2}}));
  log.append(3, frameEvents({1, 2}), transitionsOf({{7, 1}, {7, 2}, {8, 1}}));
  using Pairs = std::vector<std::pair<std::uint64_t, std::uint64_t>>;
  auto seven = log.readTransitionsAfter(7, 0, 100);
  ASSERT_TRUE(seven.ok());
  EXPECT_EQ(versionsAndSubjects(seven->transitions), (Pairs{{1, 1}, {3, 1}, {3, 2}}));
  EXPECT_EQ(seven->through, 3u);
  EXPECT_EQ(versionsAndSubjects(log.readTransitionsAfter(7, 1, 1)->transitions), (Pairs{{3, 1}, {3, 2}}))
      << "whole versions";
  auto cut = log.readTransitionsAfter(8, 0, 1);
  EXPECT_EQ(versionsAndSubjects(cut->transitions), (Pairs{{2, 2}}));
  EXPECT_EQ(cut->through, 2u) << "cut by the limit: the next read goes on after version 2";
  auto quiet = log.readTransitionsAfter(8, 3, 100);
  EXPECT_TRUE(quiet->transitions.empty());
  EXPECT_EQ(quiet->through, 3u) << "nothing new, read through the log's version";
  EXPECT_TRUE(log.readTransitionsAfter(8, 4, 100)->transitions.empty())
      << "a version a snapshot showed before its events came";
  log.append(4, frameEvents({3}), transitionsOf({{8, 3}}));  // 5 events > 4: frame 1 goes, with 7's transition
  EXPECT_EQ(log.readTransitionsAfter(7, 0, 100).status().code(), StatusCode::kOutOfRange)
      << "7's transition of version 1 is gone";
  EXPECT_EQ(versionsAndSubjects(log.readTransitionsAfter(8, 0, 100)->transitions), (Pairs{{2, 2}, {3, 1}, {4, 3}}))
      << "8 lost nothing with frame 1: it resumes from before it";
  log.endSubscription(8, "near-the-box");
  auto ended = log.readTransitionsAfter(8, 1, 100);
  EXPECT_EQ(ended.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(ended.status().message(), HasSubstr("'near-the-box' was deleted"));
  EXPECT_TRUE(log.readTransitionsAfter(7, 2, 100).ok()) << "another subscription goes on";
}

TEST(EventLog, AReloadedLogResumesSubscriptionsOnlyWithinWhatItReloaded) {
  EventLog log(100);
  std::vector<ChangeEvent> held = frameEvents({1});
  held[0].map_version = 10;
  std::vector<SubscriptionTransition> transitions = transitionsOf({{7, 1}});
  transitions[0].map_version = 10;
  log.restore(std::move(held), std::move(transitions), 12);
  EXPECT_EQ(log.readTransitionsAfter(7, 8, 100).status().code(), StatusCode::kOutOfRange)
      << "versions before the reloaded history may have had transitions";
  auto read = log.readTransitionsAfter(7, 9, 100);
  ASSERT_TRUE(read.ok());
  EXPECT_EQ(read->transitions.size(), 1u);
  EXPECT_EQ(read->through, 12u);
}

TEST(EventLog, AFrameLargerThanTheCapacityIsKeptWhole) {
  EventLog log(2);
  log.append(1, frameEvents({1, 2, 3, 4}));
  EXPECT_EQ(log.size(), 4u);
  auto read = log.readAfter(0, 10);
  ASSERT_TRUE(read.ok());
  EXPECT_EQ(read->size(), 4u);
}

TEST(EventLog, WakesSubscribersUntilDisarmedAndReportsClosing) {
  EventLog log(10);
  std::atomic<int> wakes{0};
  auto waker = std::make_shared<Waker>([&] { ++wakes; });
  log.subscribe(waker);
  log.append(1, frameEvents({1}));
  EXPECT_EQ(wakes, 1);
  waker->disarm();
  log.append(2, frameEvents({2}));
  EXPECT_EQ(wakes, 1);
  log.unsubscribe(waker);

  log.close(Status::NotFound("map 'x' was deleted"));
  auto held = log.readAfter(0, 10);
  ASSERT_TRUE(held.ok()) << "held events are still delivered after closing";
  EXPECT_EQ(held->size(), 2u);
  auto ended = log.readAfter(2, 10);
  EXPECT_EQ(ended.status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace semmap::server
