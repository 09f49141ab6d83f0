#include "ingest_bench.h"

#include <chrono>
#include <condition_variable>
#include <csignal>
#include <mutex>
#include <sstream>
#include <thread>

#include "dataset.h"
#include "remote_replay.h"
#include "semmap/client/client.h"
#include "server_process.h"

namespace semmap::bench {
namespace {

using Clock = std::chrono::steady_clock;
constexpr double kServerWaitS = 30.0;

struct StreamResult {
  std::vector<double> ack_ms;             // per frame answered (OK or not)
  std::vector<v1::StageTimings> timings;  // of frames applied
  std::size_t ok = 0, rejected = 0;
  std::string first_error;
  Clock::time_point last_reply;
  Status status;
};

// Replays `frames` over one Ingest stream, at most `window` ahead of the
// replies, starting at `start`.
StreamResult runStream(const client::Client& client, const std::vector<v1::Frame>& frames, std::size_t window,
                       Clock::time_point start) {
  StreamResult r;
  std::unique_ptr<client::IngestStream> stream = client.ingest();
  std::mutex mutex;  // guards in_flight, sent_at and receiver_done
  std::condition_variable replied;
  std::size_t in_flight = 0;
  bool receiver_done = false;
  std::vector<Clock::time_point> sent_at(frames.size());

  std::thread receiver([&] {
    while (std::optional<v1::IngestReply> reply = stream->receive()) {
      const auto now = Clock::now();
      {
        std::lock_guard lock(mutex);
        if (reply->sequence() < sent_at.size()) r.ack_ms.push_back(msBetween(sent_at[reply->sequence()], now));
        --in_flight;
      }
      replied.notify_all();
      r.last_reply = now;
      if (reply->status().code() == v1::FrameStatus::OK) {
        ++r.ok;
        r.timings.push_back(reply->timings());
      } else if (r.rejected++ == 0) {
        r.first_error = "frame " + std::to_string(reply->sequence()) + ": " + reply->status().message();
      }
    }
    std::lock_guard lock(mutex);
    receiver_done = true;
    replied.notify_all();
  });

  std::this_thread::sleep_until(start);
  for (std::size_t n = 0; n < frames.size(); ++n) {
    {
      std::unique_lock lock(mutex);
      replied.wait(lock, [&] { return in_flight < window || receiver_done; });
      if (receiver_done) break;
      ++in_flight;
      sent_at[n] = Clock::now();
    }
    if (!stream->send(frames[n])) break;  // broken: finish() says why
  }
  stream->closeSend();
  receiver.join();
  r.status = stream->finish();
  return r;
}

nlohmann::json serverStageJson(const std::vector<v1::StageTimings>& timings,
                               double (v1::StageTimings::*field)() const) {
  std::vector<double> v;
  for (const v1::StageTimings& t : timings) v.push_back((t.*field)());
  return toJson(summarize(std::move(v)));
}

}  // namespace

StatusOr<BenchReport> runIngestBench(const IngestBenchOptions& options) {
  if (options.window == 0) return Status::InvalidArgument("--window must be at least 1");
  StatusOr<tools::Dataset> dataset = tools::loadDataset(options.data_dir);
  if (!dataset.ok()) return dataset.status();
  const std::size_t frame_count = std::min(options.frames_per_stream, dataset->frames.size());
  if (frame_count == 0) return Status::InvalidArgument("dataset " + options.data_dir + " has no frames");
  std::vector<v1::Frame> wire_frames;
  for (std::size_t n = 0; n < frame_count; ++n) {
    StatusOr<v1::Frame> f = tools::loadWireFrame(*dataset, n, "", "");
    if (!f.ok()) return f.status();
    f->set_sequence(n);  // replies are matched to send times by sequence
    wire_frames.push_back(std::move(*f));
  }

  StatusOr<ScratchDir> scratch = ScratchDir::create("ingest");
  if (!scratch.ok()) return scratch.status();
  const std::string db = options.db.empty() ? scratch->path() + "/ingest.db" : options.db;
  StatusOr<std::unique_ptr<test_support::ServerProcess>> server =
      test_support::ServerProcess::start(options.semmapd, {"--db", db}, scratch->path() + "/semmapd.log");
  if (!server.ok()) return server.status().withContext("starting " + options.semmapd);
  client::ClientOptions client_options;
  client_options.server = (*server)->address();
  const client::Client client(client_options);
  SEMMAP_RETURN_IF_ERROR(client.waitForServer(kServerWaitS));

  BenchReport report;
  nlohmann::json& j = report.json;
  j["benchmark"] = "ingest";
  j["dataset"] = options.data_dir;
  j["frames_per_stream"] = frame_count;
  j["window"] = options.window;
  j["maps"] = options.shared_map ? "shared" : "one per stream";
  j["database"] = options.db.empty() ? "sqlite" : "postgresql";
  TextTable table({"streams", "frames", "rejected", "seconds", "frames/s", "ack p50 ms", "ack p99 ms",
                   "server pipeline median ms", "server queue median ms", "server commit median ms"});

  for (std::size_t streams : options.streams) {
    std::vector<std::vector<v1::Frame>> per_stream(streams, wire_frames);
    for (std::size_t s = 0; s < streams; ++s) {
      std::string map = "ingest-" + std::to_string(streams);
      if (!options.shared_map) {
        map += '-';
        map += std::to_string(s);
      }
      for (v1::Frame& f : per_stream[s]) {
        f.set_map(map);
        f.set_robot_id("robot-" + std::to_string(s));
      }
    }
    std::vector<StreamResult> results(streams);
    std::vector<std::thread> threads;
    // Every stream starts at the same instant, once all threads exist.
    const auto start = Clock::now() + std::chrono::milliseconds(100);
    for (std::size_t s = 0; s < streams; ++s) {
      threads.emplace_back([&, s] { results[s] = runStream(client, per_stream[s], options.window, start); });
    }
    for (std::thread& t : threads) t.join();

    std::vector<double> ack_ms;
    std::vector<v1::StageTimings> timings;
    std::size_t ok = 0, rejected = 0;
    Clock::time_point last = start;
    std::string first_error;
    for (const StreamResult& r : results) {
      if (!r.status.ok()) return r.status.withContext(std::to_string(streams) + " streams: ingest stream");
      ack_ms.insert(ack_ms.end(), r.ack_ms.begin(), r.ack_ms.end());
      timings.insert(timings.end(), r.timings.begin(), r.timings.end());
      ok += r.ok;
      rejected += r.rejected;
      last = std::max(last, r.last_reply);
      if (first_error.empty()) first_error = r.first_error;
    }
    const double seconds = msBetween(start, last) / 1000.0;
    const LatencySummary ack = summarize(std::move(ack_ms));
    nlohmann::json& run = j["streams"][std::to_string(streams)];
    run = {{"frames", ok + rejected},
           {"rejected", rejected},
           {"seconds", seconds},
           {"frames_per_s", seconds > 0.0 ? static_cast<double>(ok) / seconds : 0.0},
           {"ack_latency_ms", toJson(ack)},
           {"server_ms",
            {{"decode", serverStageJson(timings, &v1::StageTimings::decode_ms)},
             {"queue", serverStageJson(timings, &v1::StageTimings::queue_ms)},
             {"pipeline", serverStageJson(timings, &v1::StageTimings::total_ms)},
             {"commit", serverStageJson(timings, &v1::StageTimings::commit_ms)}}}};
    if (!first_error.empty()) run["first_error"] = first_error;
    table.addRow({std::to_string(streams), std::to_string(ok + rejected), std::to_string(rejected), fixed(seconds, 2),
                  fixed(run["frames_per_s"].get<double>(), 2), fixed(ack.median, 1), fixed(ack.p99, 1),
                  fixed(run["server_ms"]["pipeline"]["median"].get<double>(), 1),
                  fixed(run["server_ms"]["queue"]["median"].get<double>(), 1),
                  fixed(run["server_ms"]["commit"]["median"].get<double>(), 1)});
  }
  (*server)->stop(SIGTERM);

  std::ostringstream out;
  out << "ingest over gRPC on loopback: " << frame_count << " frames per stream of " << options.data_dir
      << " (PNG depth), window " << options.window << ", "
      << (options.shared_map ? "all streams into one map" : "each stream into its own map") << ", maps in "
      << (options.db.empty() ? "SQLite" : "PostgreSQL") << "\n\n"
      << table.render();
  report.table = out.str();
  return report;
}

}  // namespace semmap::bench
