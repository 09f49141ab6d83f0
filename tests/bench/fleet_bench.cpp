#include "fleet_bench.h"

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <csignal>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "dataset.h"
#include "remote_replay.h"
#include "semmap/client/client.h"
#include "semmap/storage/sql.h"
#include "server_process.h"

namespace semmap::bench {
namespace {

using Clock = std::chrono::steady_clock;
constexpr double kServerWaitS = 30.0;
constexpr auto kProbeEvery = std::chrono::milliseconds(20);
constexpr auto kTakeoverGiveUp = std::chrono::seconds(30);
constexpr std::size_t kFramesBeforeKill = 5;

StatusOr<std::unique_ptr<test_support::ServerProcess>> member(const FleetBenchOptions& o, const std::string& log) {
  const std::string address = "127.0.0.1:" + std::to_string(test_support::freeLoopbackPort());
  return test_support::ServerProcess::start(
      o.semmapd, {"--db", o.db, "--grpc", address, "--server.fleet_address", address, "--http", "off"}, log);
}

client::Client clientOf(const test_support::ServerProcess& server) {
  client::ClientOptions o;
  o.server = server.address();
  return client::Client(o);
}

struct Acks {
  std::map<std::uint64_t, Clock::time_point> at_version;  // durable acks by map version
  std::size_t durable = 0;
  Status status;
};

// Sends `frames` over one stream, at most `window` ahead of the replies.
Acks send(const client::Client& c, const std::vector<v1::Frame>& frames, std::size_t window) {
  Acks acks;
  std::unique_ptr<client::IngestStream> stream = c.ingest();
  std::mutex mutex;
  std::condition_variable replied;
  std::size_t in_flight = 0;
  bool done = false;
  std::thread receiver([&] {
    while (std::optional<v1::IngestReply> reply = stream->receive()) {
      const auto now = Clock::now();
      std::lock_guard lock(mutex);
      if (reply->status().code() == v1::FrameStatus::OK && reply->durable()) {
        acks.at_version.emplace(reply->map_version(), now);
        ++acks.durable;
      }
      --in_flight;
      replied.notify_all();
    }
    std::lock_guard lock(mutex);
    done = true;
    replied.notify_all();
  });
  for (const v1::Frame& f : frames) {
    {
      std::unique_lock lock(mutex);
      replied.wait(lock, [&] { return in_flight < window || done; });
      if (done) break;
      ++in_flight;
    }
    if (!stream->send(f)) break;
  }
  stream->closeSend();
  receiver.join();
  acks.status = stream->finish();
  return acks;
}

StatusOr<std::vector<v1::Frame>> wireFrames(const FleetBenchOptions& o) {
  SEMMAP_ASSIGN_OR_RETURN(tools::Dataset dataset, tools::loadDataset(o.data_dir));
  std::vector<v1::Frame> frames;
  for (std::size_t n = 0; n < std::min(o.frames, dataset.frames.size()); ++n) {
    SEMMAP_ASSIGN_OR_RETURN(v1::Frame f, tools::loadWireFrame(dataset, n, "", "robot-a"));
    f.set_sequence(n + 1);
    frames.push_back(std::move(f));
  }
  if (frames.empty()) return Status::InvalidArgument("dataset " + o.data_dir + " has no frames");
  return frames;
}

// Staleness of each acknowledged version on the follower, ms.
std::vector<double> measureStaleness(const client::Client& writer, const client::Client& follower,
                                     const std::vector<v1::Frame>& frames, std::size_t window, Status& failed) {
  std::map<std::uint64_t, Clock::time_point> seen;  // version -> first time the follower answered with it
  std::atomic<bool> stop{false};
  std::thread poller([&] {
    std::uint64_t last = 0;
    while (!stop) {
      auto info = follower.getMap("");
      const auto now = Clock::now();
      if (!info.ok()) continue;
      for (std::uint64_t v = last + 1; v <= info->map_version(); ++v) seen.emplace(v, now);
      last = std::max(last, info->map_version());
    }
  });
  const Acks acks = send(writer, frames, window);
  std::this_thread::sleep_for(std::chrono::seconds(1));  // the follower catches up on the last frames
  stop = true;
  poller.join();
  if (!acks.status.ok()) failed = acks.status.withContext("streaming to the writer");
  std::vector<double> staleness;
  for (const auto& [version, acked] : acks.at_version) {
    auto it = seen.find(version);
    if (it != seen.end()) staleness.push_back(msBetween(acked, it->second));
  }
  return staleness;
}

}  // namespace

StatusOr<BenchReport> runFleetBench(const FleetBenchOptions& options) {
  if (!storage::isPostgresUrl(options.db)) {
    return Status::InvalidArgument("fleet needs --db postgresql://... (an empty database or schema)");
  }
  SEMMAP_ASSIGN_OR_RETURN(const std::vector<v1::Frame> frames, wireFrames(options));
  SEMMAP_ASSIGN_OR_RETURN(ScratchDir scratch, ScratchDir::create("fleet"));
  std::unique_ptr<test_support::ServerProcess> members[2];
  for (int i = 0; i < 2; ++i) {
    auto started = member(options, scratch.path() + "/member-" + std::to_string(i) + ".log");
    if (!started.ok()) return started.status().withContext("starting " + options.semmapd);
    members[i] = std::move(*started);
    SEMMAP_RETURN_IF_ERROR(clientOf(*members[i]).waitForServer(kServerWaitS));
  }
  Status failed;
  const std::vector<double> staleness =
      measureStaleness(clientOf(*members[0]), clientOf(*members[1]), frames, options.window, failed);
  SEMMAP_RETURN_IF_ERROR(failed);

  std::vector<double> takeover;
  std::size_t acked = 0, lost = 0;
  int writer = 0;
  std::size_t next = 0;  // the next frame to send
  const auto take = [&](std::size_t n) {
    std::vector<v1::Frame> some;
    for (std::size_t i = 0; i < n; ++i) some.push_back(frames[next++ % frames.size()]);
    return some;
  };
  acked = clientOf(*members[writer]).getMap("")->frames_applied();
  for (std::size_t kill = 0; kill < options.kills; ++kill) {
    acked += send(clientOf(*members[writer]), take(kFramesBeforeKill), options.window).durable;
    members[writer]->stop(SIGKILL);
    const auto killed = Clock::now();
    const int other = 1 - writer;
    const client::Client c = clientOf(*members[other]);
    bool taken = false;
    while (!taken && Clock::now() - killed < kTakeoverGiveUp) {
      const std::size_t durable = send(c, take(1), 1).durable;
      acked += durable;
      taken = durable == 1;
      if (!taken) std::this_thread::sleep_for(kProbeEvery);
    }
    if (!taken) return Status::Unavailable("no takeover within 30 s of kill " + std::to_string(kill + 1));
    takeover.push_back(msBetween(killed, Clock::now()));
    const auto info = c.getMap("");
    if (info.ok() && info->frames_applied() < acked) lost += acked - info->frames_applied();
    auto restarted = member(options, scratch.path() + "/member-" + std::to_string(writer) + "-after-kill-" +
                                         std::to_string(kill + 1) + ".log");
    if (!restarted.ok()) return restarted.status().withContext("restarting the killed instance");
    members[writer] = std::move(*restarted);
    SEMMAP_RETURN_IF_ERROR(clientOf(*members[writer]).waitForServer(kServerWaitS));
    writer = other;
  }
  for (auto& m : members) m->stop(SIGTERM);

  BenchReport report;
  nlohmann::json& j = report.json;
  j["benchmark"] = "fleet";
  j["frames"] = frames.size();
  j["window"] = options.window;
  j["poll_s"] = 0.5;  // server.fleet_poll_s's default, which the members run with
  const LatencySummary stale = summarize(staleness), taken = summarize(takeover);
  j["staleness_ms"] = toJson(stale);
  j["kills"] = options.kills;
  j["takeover_ms"] = toJson(taken);
  j["durable_frames_lost"] = lost;
  TextTable table({"measure", "samples", "median ms", "p95 ms", "max ms"});
  table.addRow({"follower staleness", std::to_string(stale.count), fixed(stale.median, 1), fixed(stale.p95, 1),
                fixed(stale.max, 1)});
  table.addRow({"takeover after SIGKILL", std::to_string(taken.count), fixed(taken.median, 0), fixed(taken.p95, 0),
                fixed(taken.max, 0)});
  std::ostringstream out;
  out << "two semmapd on one PostgreSQL database, loopback: " << frames.size() << " frames of " << options.data_dir
      << " to the writer (window " << options.window << "), " << options.kills
      << " SIGKILLs of the writer; durable frames lost: " << lost << "\n\n"
      << table.render();
  report.table = out.str();
  return report;
}

}  // namespace semmap::bench
