// semmapd: the semantic map server. See `semmapd --help`.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <csignal>
#include <cstdio>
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
  const server::ServerConfig& config = args->config;

  auto logger = spdlog::stderr_color_mt("semmapd");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ %v");
  spdlog::set_level(spdlog::level::from_str(config.log_level));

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
