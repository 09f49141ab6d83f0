// The prepare pool the maps of a registry share: every item runs once, on
// the caller and helpers, and all callers together stay within its threads.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <future>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

#include "prepare_pool.h"

namespace semmap::server {
namespace {

// Records how many calls of `work` run at once and on which threads.
struct Concurrency {
  std::atomic<int> now{0}, most{0};
  std::mutex mutex;
  std::set<std::thread::id> threads;

  void enter() {
    const int n = ++now;
    for (int m = most.load(); n > m && !most.compare_exchange_weak(m, n);) {
    }
    std::lock_guard lock(mutex);
    threads.insert(std::this_thread::get_id());
  }
  void leave() { --now; }

  // `n` items through `pool`, each only recorded.
  void recordEach(PreparePool& pool, std::size_t n) {
    pool.forEach(
        n,
        [&](std::size_t) {
          enter();
          leave();
        },
        "test");
  }
};

TEST(PreparePool, EveryItemRunsOnceAndTheCallerTakesPart) {
  PreparePool pool(3);
  std::vector<std::atomic<int>> runs(50);
  Concurrency c;
  pool.forEach(
      runs.size(),
      [&](std::size_t i) {
        c.enter();
        ++runs[i];
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
        c.leave();
      },
      "test");
  for (const auto& r : runs) EXPECT_EQ(r.load(), 1);
  EXPECT_LE(c.most.load(), 3);
  EXPECT_LE(c.threads.size(), 3u);
  EXPECT_EQ(c.threads.count(std::this_thread::get_id()), 1u) << "the caller prepares too";
  pool.forEach(
      0, [](std::size_t) { ADD_FAILURE() << "no items, no calls"; }, "test");
}

TEST(PreparePool, ACallerAddsNoHelperWhileOthersUseItsThreads) {
  PreparePool pool(2);
  // Writer A's two frames take both threads (A and one helper) and wait.
  std::atomic<int> started{0};
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::thread a([&] {
    pool.forEach(
        2,
        [&](std::size_t) {
          ++started;
          released.wait();
        },
        "a");
  });
  while (started.load() < 2) std::this_thread::yield();
  // Writer B still prepares its frames, all on its own thread.
  Concurrency b;
  b.recordEach(pool, 5);
  EXPECT_EQ(b.threads.size(), 1u);
  EXPECT_EQ(b.threads.count(std::this_thread::get_id()), 1u);
  release.set_value();
  a.join();
}

TEST(PreparePool, WithOneThreadTheCallerDoesEverything) {
  PreparePool pool(1);
  Concurrency c;
  c.recordEach(pool, 8);
  EXPECT_EQ(c.threads.size(), 1u);
  EXPECT_EQ(c.threads.count(std::this_thread::get_id()), 1u);
}

}  // namespace
}  // namespace semmap::server
