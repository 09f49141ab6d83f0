#include "server_process.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

namespace semmap::test_support {

int freeLoopbackPort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t size = sizeof(a);
  (void)::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a));
  (void)::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &size);
  ::close(fd);
  return ntohs(a.sin_port);
}
namespace {

std::string readFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

int exitCode(int status) {
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return -1;
}

}  // namespace

namespace {

pid_t spawn(const std::string& binary, const std::vector<std::string>& args, const std::string& log_path,
            const std::vector<std::string>& wrapper) {
  std::vector<std::string> argv_strings = wrapper;
  argv_strings.push_back(binary);
  argv_strings.insert(argv_strings.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& s : argv_strings) argv.push_back(s.data());
  argv.push_back(nullptr);
  // A log left by an earlier run must not be mistaken for this one's.
  unlink(log_path.c_str());
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid == 0) {
    // A test that dies (a sanitizer's abort, a crash) takes its server with
    // it instead of leaving it running. (The signal follows the forking
    // thread; tests start servers from their main thread.)
    if (prctl(PR_SET_PDEATHSIG, SIGKILL) != 0 || getppid() != parent) _exit(127);
    const int log = open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (log >= 0) {
      dup2(log, STDOUT_FILENO);
      dup2(log, STDERR_FILENO);
    }
    execvp(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

}  // namespace

std::pair<int, std::string> ServerProcess::run(const std::string& binary, const std::vector<std::string>& args,
                                               const std::string& log_path, const std::vector<std::string>& wrapper) {
  std::vector<std::string> with_port = {"--grpc", "127.0.0.1:0", "--http", "127.0.0.1:0"};
  with_port.insert(with_port.end(), args.begin(), args.end());
  const pid_t pid = spawn(binary, with_port, log_path, wrapper);
  int status = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (waitpid(pid, &status, WNOHANG) != pid) {
    if (std::chrono::steady_clock::now() > deadline || readFile(log_path).find("listening grpc=") != std::string::npos) {
      kill(pid, SIGKILL);  // it started after all: not what the caller expected
      waitpid(pid, &status, 0);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return {exitCode(status), readFile(log_path)};
}

StatusOr<std::unique_ptr<ServerProcess>> ServerProcess::start(const std::string& binary,
                                                              const std::vector<std::string>& args,
                                                              const std::string& log_path,
                                                              const std::vector<std::string>& wrapper) {
  // Free ports for both APIs, so that tests can run side by side (a later
  // flag in `args` wins).
  std::vector<std::string> full = {"--grpc", "127.0.0.1:0", "--http", "127.0.0.1:0"};
  full.insert(full.end(), args.begin(), args.end());
  if (std::find(args.begin(), args.end(), "--db") == args.end()) {
    const std::string db = log_path + ".db";
    for (const char* suffix : {"", "-wal", "-shm"}) unlink((db + suffix).c_str());
    full.insert(full.end(), {"--db", db});
  }
  const pid_t pid = spawn(binary, full, log_path, wrapper);
  if (pid < 0) return Status::Internal("fork failed");
  // Ready when the log names the bound address; give up if it exits.
  const std::regex listening("listening grpc=(\\S+):([0-9]+) http=(\\S+)");
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < deadline) {
    std::smatch m;
    const std::string log = readFile(log_path);
    if (std::regex_search(log, m, listening)) {
      // A server on every interface is reached on loopback.
      const std::string host = m[1].str() == "0.0.0.0" ? "127.0.0.1" : m[1].str();
      return std::unique_ptr<ServerProcess>(new ServerProcess(pid, host + ":" + m[2].str(), m[3].str(), log_path));
    }
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) {
      return Status::Unavailable("semmapd exited with code " + std::to_string(exitCode(status)) +
                                 " before listening; its log:\n" + log);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  return Status::Unavailable("semmapd did not report a listening address within 60 s");
}

ServerProcess::~ServerProcess() {
  if (pid_ > 0) stop(SIGTERM);
}

std::string ServerProcess::log() const { return readFile(log_path_); }

int ServerProcess::stop(int signal) {
  if (pid_ <= 0) return -1;
  kill(pid_, signal);
  int status = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (waitpid(pid_, &status, WNOHANG) != pid_) {
    if (std::chrono::steady_clock::now() > deadline) {
      kill(pid_, SIGKILL);
      waitpid(pid_, &status, 0);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  pid_ = -1;
  return exitCode(status);
}

}  // namespace semmap::test_support
