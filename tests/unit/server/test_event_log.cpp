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
