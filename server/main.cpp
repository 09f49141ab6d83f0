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

// Reloading a large map's clouds is mostly page faults with 4 KiB pages, so
// the heap goes on transparent huge pages, in one arena (glibc gives other
// threads' arenas, where the writers read the clouds, no huge pages).
// glibc reads tunables only at process start, so semmapd restarts itself
// once with them; a GLIBC_TUNABLES already set (even empty) is kept. Why and
// the measurements: docs/OPERATIONS.md "Capacity".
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
