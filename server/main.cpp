// semmapd: the semantic map server. See `semmapd --help`.
#include <absl/synchronization/mutex.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <iostream>

#include "config.h"
#include "semmap_server.h"
#include "version.h"

namespace {

// SIGINT/SIGTERM are blocked in every thread and taken by sigwait() here, so
// shutdown runs on the main thread, not in a signal handler.
int waitForSignal() {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  int received = 0;
  sigwait(&signals, &received);
  return received;
}

void blockShutdownSignals() {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
}

// semmapd keeps every object's point cloud in its heap: gigabytes for a
// large map. With 4 KiB pages, reloading such a map is mostly page faults
// (100,000 objects with clouds, 2.4 GB, measured here: 10 to 12.8 s with
// 4 KiB pages, 2 to 7 s with 2 MiB pages, depending on how fragmented free
// memory is; docs/OPERATIONS.md). glibc puts its heap on transparent huge
// pages with the tunable glibc.malloc.hugetlb=1 (glibc 2.35 and later; it
// takes effect when /sys/kernel/mm/transparent_hugepage/enabled is "madvise"
// or "always"), but only its main arena and large blocks: the arenas it
// makes for other threads grow a page at a time and never get huge pages,
// and the clouds are read on each map's writer thread (measured: 13.6 s for
// those 2.4 GB instead of 7.1 s). So one arena for all threads
// (arena_max=1); small blocks still come from each thread's cache without
// a lock, and ingest ran as fast (4 streams, 3 runs each, 67-79 frames/s
// both ways). glibc reads tunables only when a process starts: so semmapd
// starts itself once more with them. An environment that sets
// GLIBC_TUNABLES (to anything, even nothing) keeps its own allocator
// settings.
constexpr const char* kHeapTunables = "glibc.malloc.hugetlb=1:glibc.malloc.arena_max=1";

void restartWithHugePageHeap(char** argv) {
  if (std::getenv("GLIBC_TUNABLES") != nullptr) return;
  if (setenv("GLIBC_TUNABLES", kHeapTunables, 1) != 0) return;
  execv("/proc/self/exe", argv);
  unsetenv("GLIBC_TUNABLES");  // exec failed (no /proc): go on as started
}

}  // namespace

int main(int argc, char** argv) {
  using namespace semmap;
  StatusOr<server::CommandLine> args = server::parseCommandLine(argc, argv);
  if (!args.ok()) {
    std::cerr << "semmapd: " << args.status().message() << "\n(see semmapd --help)\n";
    return 2;
  }
  if (args->show_help) {
    std::cout << server::helpText();
    return 0;
  }
  if (args->show_version) {
    std::cout << "semmapd " << server::kVersion << "\n";
    return 0;
  }
  if (args->print_config) {
    std::cout << server::toToml(args->config);
    return 0;
  }
  restartWithHugePageHeap(argv);
  // Debian builds Abseil without NDEBUG, and then absl::Mutex records the
  // order of every lock it takes to detect deadlocks: gRPC's locks, on every
  // call (its graph code was ~2 % of semmapd's CPU serving queries).
  // semmapd's own locks are std::mutex; the detector is a debugging aid.
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  const server::ServerConfig& config = args->config;

  auto logger = spdlog::stderr_color_mt("semmapd");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ %v");
  spdlog::set_level(spdlog::level::from_str(config.log_level));
  const char* tunables = std::getenv("GLIBC_TUNABLES");
  spdlog::info("allocator: GLIBC_TUNABLES={}", tunables ? tunables : "(unset)");

  blockShutdownSignals();  // before any thread exists, so all inherit it
  // Past a file size limit, writes fail (and the database reports a full
  // disk) instead of the process being killed.
  std::signal(SIGXFSZ, SIG_IGN);
  StatusOr<std::unique_ptr<server::SemmapServer>> semmapd = server::SemmapServer::start(config);
  if (!semmapd.ok()) {
    spdlog::critical("cannot start: {}", semmapd.status().message());
    return 1;
  }
  const char* tls = !config.tls.enabled() ? "off" : config.tls.client_ca_file.empty() ? "on" : "mutual";
  spdlog::info("semmapd {} listening grpc={} http={} tls={} default_map={} queue_capacity={} max_message_bytes={}",
               server::kVersion, (*semmapd)->grpcAddress(), (*semmapd)->httpAddress(), tls, config.default_map,
               config.queue_capacity, config.max_message_bytes);
  if ((*semmapd)->httpAddress() != "off") {
    spdlog::info("dashboard: {}://{}/", config.tls.enabled() ? "https" : "http", (*semmapd)->httpAddress());
  }

  const int signal = waitForSignal();
  spdlog::info("received {}: shutting down (grace {} s)", signal == SIGINT ? "SIGINT" : "SIGTERM",
               config.shutdown_grace_s);
  (*semmapd)->shutdown();
  return 0;
}
