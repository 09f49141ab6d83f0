// A real semmapd child process for integration tests: started on a free
// loopback port (`--grpc 127.0.0.1:0`), ready once it has logged the address
// it listens on, stopped with SIGTERM (SIGKILL if it hangs).
#pragma once

#include <sys/types.h>

#include <memory>
#include <string>
#include <vector>

#include "semmap/core/status.h"

namespace semmap::test_support {

// A loopback TCP port nothing listens on at the moment, for a server whose
// address must be known before it starts (a fleet member's).
int freeLoopbackPort();

class ServerProcess {
 public:
  // `binary` is semmapd; `args` are added after `--grpc 127.0.0.1:0 --http
  // 127.0.0.1:0`; its
  // log goes to `log_path`. Without a `--db` in `args` it gets a fresh
  // database beside the log. `wrapper` runs it (e.g. {"prlimit", "--fsize=N"}).
  static StatusOr<std::unique_ptr<ServerProcess>> start(const std::string& binary,
                                                        const std::vector<std::string>& args,
                                                        const std::string& log_path,
                                                        const std::vector<std::string>& wrapper = {});
  // Runs semmapd to its exit (for start-up errors): exit code and log.
  static std::pair<int, std::string> run(const std::string& binary, const std::vector<std::string>& args,
                                         const std::string& log_path, const std::vector<std::string>& wrapper = {});
  ~ServerProcess();

  const std::string& address() const { return address_; }  // gRPC: "127.0.0.1:PORT"
  const std::string& httpAddress() const { return http_address_; }  // "127.0.0.1:PORT", or "off"
  pid_t pid() const { return pid_; }
  std::string log() const;
  // Sends `signal` and waits for the exit; returns the exit code, or
  // 128 + signal number if a signal ended it.
  int stop(int signal);

 private:
  ServerProcess(pid_t pid, std::string address, std::string http_address, std::string log_path)
      : pid_(pid), address_(std::move(address)), http_address_(std::move(http_address)), log_path_(std::move(log_path)) {}
  pid_t pid_ = -1;
  std::string address_;
  std::string http_address_;
  std::string log_path_;
};

}  // namespace semmap::test_support
