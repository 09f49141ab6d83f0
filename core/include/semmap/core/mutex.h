// A mutex and its lock that Clang's thread-safety analysis understands
// (-Wthread-safety, as leveldb and Abseil annotate theirs): members marked
// SEMMAP_GUARDED_BY(m) may be touched only with m held, functions marked
// SEMMAP_REQUIRES(m) only be called with it, and the compiler checks both.
// std::mutex itself carries no annotations in libstdc++. Other compilers
// see plain std::mutex and std::unique_lock.
#pragma once

#include <chrono>
#include <condition_variable>
#include <mutex>

#if defined(__clang__)
#define SEMMAP_THREAD_ANNOTATION(x) __attribute__((x))
#else
#define SEMMAP_THREAD_ANNOTATION(x)
#endif

#define SEMMAP_CAPABILITY(x) SEMMAP_THREAD_ANNOTATION(capability(x))
#define SEMMAP_SCOPED_CAPABILITY SEMMAP_THREAD_ANNOTATION(scoped_lockable)
#define SEMMAP_GUARDED_BY(x) SEMMAP_THREAD_ANNOTATION(guarded_by(x))
#define SEMMAP_REQUIRES(...) SEMMAP_THREAD_ANNOTATION(requires_capability(__VA_ARGS__))
#define SEMMAP_EXCLUDES(...) SEMMAP_THREAD_ANNOTATION(locks_excluded(__VA_ARGS__))
#define SEMMAP_ACQUIRE(...) SEMMAP_THREAD_ANNOTATION(acquire_capability(__VA_ARGS__))
#define SEMMAP_RELEASE(...) SEMMAP_THREAD_ANNOTATION(release_capability(__VA_ARGS__))
#define SEMMAP_ASSERT_CAPABILITY(x) SEMMAP_THREAD_ANNOTATION(assert_capability(x))

namespace semmap {

class SEMMAP_CAPABILITY("mutex") Mutex {
 public:
  void lock() SEMMAP_ACQUIRE() { mutex_.lock(); }
  void unlock() SEMMAP_RELEASE() { mutex_.unlock(); }
  // For code the analysis cannot follow into (a condition variable's
  // predicate): states that the calling thread holds the mutex.
  void assertHeld() const SEMMAP_ASSERT_CAPABILITY(this) {}

 private:
  friend class MutexLock;
  std::mutex mutex_;
};

// Holds a Mutex for its scope; may let go early, take it again and wait on
// a condition variable.
class SEMMAP_SCOPED_CAPABILITY MutexLock {
 public:
  explicit MutexLock(Mutex& mutex) SEMMAP_ACQUIRE(mutex) : lock_(mutex.mutex_) {}
  ~MutexLock() SEMMAP_RELEASE() {}
  MutexLock(const MutexLock&) = delete;
  MutexLock& operator=(const MutexLock&) = delete;

  void lock() SEMMAP_ACQUIRE() { lock_.lock(); }
  void unlock() SEMMAP_RELEASE() { lock_.unlock(); }

  // Waits until `done()` (called with the mutex held; it should begin with
  // the mutex's assertHeld()).
  template <typename Done>
  void wait(std::condition_variable& cv, Done done) {
    cv.wait(lock_, done);
  }
  template <typename Rep, typename Period, typename Done>
  bool waitFor(std::condition_variable& cv, std::chrono::duration<Rep, Period> timeout, Done done) {
    return cv.wait_for(lock_, timeout, done);
  }

 private:
  std::unique_lock<std::mutex> lock_;
};

// A capability that no lock backs: the role of one thread, such as a map's
// writer. Members SEMMAP_GUARDED_BY(role) may be touched only by functions
// that SEMMAP_REQUIRES(role); the thread's entry point (or code that runs
// before the thread exists) takes the role with assume().
class SEMMAP_CAPABILITY("role") ThreadRole {
 public:
  void assume() const SEMMAP_ASSERT_CAPABILITY(this) {}
};

}  // namespace semmap
