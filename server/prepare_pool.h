// The threads that prepare frames (Mapper::prepare: all of a frame's work
// but the map update) for every map of a registry. A map's writer prepares
// its batch's frames itself and, while fewer than `threads` of all maps are
// preparing, with helpers: one map taking several robots' frames uses the
// cores that other maps leave idle, and maps that keep every core busy add
// no threads that would only take turns with them.
#pragma once

#include <atomic>
#include <cstddef>
#include <functional>
#include <string>

namespace semmap::server {

class PreparePool {
 public:
  explicit PreparePool(std::size_t threads) : threads_(threads == 0 ? 1 : threads) {}
  PreparePool(const PreparePool&) = delete;
  PreparePool& operator=(const PreparePool&) = delete;

  // Calls work(i) once for every i in [0, n), on the calling thread and the
  // helpers the budget leaves room for; returns when every call has.
  // `owner` names the caller in a warning when no helper thread can be had.
  void forEach(std::size_t n, const std::function<void(std::size_t)>& work, const std::string& owner);

  std::size_t threads() const { return threads_; }

 private:
  const std::size_t threads_;
  std::atomic<std::size_t> busy_{0};  // threads preparing now, callers and helpers
};

}  // namespace semmap::server
