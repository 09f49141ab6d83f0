#include "prepare_pool.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <system_error>
#include <thread>
#include <vector>

namespace semmap::server {

void PreparePool::forEach(std::size_t n, const std::function<void(std::size_t)>& work, const std::string& owner) {
  if (n == 0) return;
  std::atomic<std::size_t> next{0};
  const auto take = [&] {
    for (std::size_t i; (i = next++) < n;) work(i);
  };
  const std::size_t busy = ++busy_;  // with this one
  const std::size_t free = threads_ > busy ? threads_ - busy : 0;
  const std::size_t helper_count = std::min(free, n - 1);
  busy_ += helper_count;
  std::vector<std::thread> helpers;
  for (std::size_t t = 0; t < helper_count; ++t) {
    try {
      helpers.emplace_back([&] {
        take();
        --busy_;
      });
    } catch (const std::system_error& e) {  // no thread to be had: fewer helpers, the work still gets done
      spdlog::warn("{}: could not start a thread to prepare frames ({}); going on with {}", owner, e.what(),
                   helpers.size());
      busy_ -= helper_count - t;
      break;
    }
  }
  take();
  --busy_;
  for (std::thread& t : helpers) t.join();
}

}  // namespace semmap::server
