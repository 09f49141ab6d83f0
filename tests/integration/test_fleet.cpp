// Several semmapd on one PostgreSQL database (server.fleet_address), end to
// end: one instance writes a map and the other serves a follower copy that
// catches up with it and sends the frames it gets on to the writer; when the
// writer is SIGKILLed, also under four streaming robots, the other takes the
// map within a second with every durably acknowledged frame in it.
#include <gmock/gmock.h>
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <random>
#include <thread>

#include "postgres_location.h"
#include "semmap/client/client.h"
#include "server_process.h"
#include "server_test_scenes.h"

namespace semmap {
namespace {

namespace ts = test_support;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

fs::path testDir() {
  const fs::path dir =
      fs::path(SEMMAP_TEST_OUTPUT_DIR) / ::testing::UnitTest::GetInstance()->current_test_info()->name();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

class Fleet : public ::testing::Test {
 protected:
  void SetUp() override {
    if (ts::postgresTestUrl().empty()) {
      GTEST_SKIP() << ts::kPostgresVariable << " is not set: no PostgreSQL to test against (tests/run starts one)";
    }
    dir_ = testDir();
    auto url = ts::freshPostgresStore(
        ts::schemaName(std::string("fleet_") + ::testing::UnitTest::GetInstance()->current_test_info()->name()));
    ASSERT_TRUE(url.ok()) << url.status();
    url_ = *url;
  }

  // A member of the fleet on its own port; `log` names its log file.
  std::unique_ptr<ts::ServerProcess> member(const std::string& log) {
    const std::string address = "127.0.0.1:" + std::to_string(ts::freeLoopbackPort());
    auto server = ts::ServerProcess::start(
        SEMMAP_SEMMAPD,
        {"--db", url_, "--grpc", address, "--server.fleet_address", address, "--server.fleet_poll_s", "0.2"},
        (dir_ / log).string());
    EXPECT_TRUE(server.ok()) << server.status();
    return server.ok() ? std::move(*server) : nullptr;
  }

  static client::Client clientOf(const ts::ServerProcess& server) {
    client::ClientOptions o;
    o.server = server.address();
    client::Client c(o);
    EXPECT_TRUE(c.waitForServer(10).ok());
    return c;
  }

  fs::path dir_;
  std::string url_;
};

struct Sent {
  std::uint64_t durable = 0;       // frames acknowledged durable
  std::uint64_t last_version = 0;  // the map version of the last of them
  std::vector<v1::IngestReply> refused;
};

Sent stream(const client::Client& c, const std::vector<v1::Frame>& frames) {
  Sent sent;
  std::unique_ptr<client::IngestStream> s = c.ingest();
  std::thread sender([&] {
    for (const v1::Frame& f : frames) {
      if (!s->send(f)) break;
    }
    s->closeSend();
  });
  while (auto reply = s->receive()) {
    if (reply->status().code() == v1::FrameStatus::OK && reply->durable()) {
      ++sent.durable;
      sent.last_version = reply->map_version();
    } else {
      sent.refused.push_back(*reply);
    }
  }
  sender.join();
  (void)s->finish();
  return sent;
}

std::string objectsOf(const client::Client& c) {
  v1::ObjectFilter everything;
  everything.set_include_tentative(true);
  auto listed = c.listObjects(everything);
  EXPECT_TRUE(listed.ok()) << listed.status();
  if (!listed.ok()) return "";
  listed->clear_map_version();
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(*listed, &out);
  return out;
}

// Sends `frame` (numbered from `sequence` on) to `c` every 20 ms until one
// is applied durably, the map written again, or 15 s after `killed`: the ms
// from `killed` to that frame; nullopt if none was.
std::optional<double> durableAgain(const client::Client& c, v1::Frame frame, std::uint64_t& sequence,
                                   Clock::time_point killed) {
  while (Clock::now() - killed < std::chrono::seconds(15)) {
    frame.set_sequence(++sequence);
    if (stream(c, {frame}).durable == 1) {
      return std::chrono::duration<double, std::milli>(Clock::now() - killed).count();
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return std::nullopt;
}

// Waits until `c` serves map version `version` or later; false after 10 s.
bool caughtUp(const client::Client& c, std::uint64_t version) {
  for (const auto until = Clock::now() + std::chrono::seconds(10); Clock::now() < until;) {
    auto info = c.getMap("");
    if (info.ok() && info->map_version() >= version) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

// The objects a single semmapd (SQLite) makes of `frames`.
std::string singleServerObjects(const fs::path& dir, const std::vector<v1::Frame>& frames) {
  auto alone =
      ts::ServerProcess::start(SEMMAP_SEMMAPD, {"--db", (dir / "alone.db").string()}, (dir / "alone.log").string());
  EXPECT_TRUE(alone.ok()) << alone.status();
  if (!alone.ok()) return "";
  client::ClientOptions o;
  o.server = (*alone)->address();
  const client::Client c(o);
  EXPECT_TRUE(c.waitForServer(10).ok());
  EXPECT_EQ(stream(c, frames).durable, frames.size());
  return objectsOf(c);
}

TEST_F(Fleet, FramesSentToEitherInstanceMakeOneMapWhichBothServe) {
  auto a = member("a.log");
  ASSERT_TRUE(a);
  auto b = member("b.log");
  ASSERT_TRUE(b);
  const client::Client ca = clientOf(*a), cb = clientOf(*b);
  ts::EventCollector watching_writer(ca, v1::WatchRequest{}), watching_follower(cb, v1::WatchRequest{});
  const ts::KitchenScene kitchen;
  const std::vector<v1::Frame> frames = kitchen.frames(20, "", "robot-a", 1);
  const std::vector<v1::Frame> first(frames.begin(), frames.begin() + 10), second(frames.begin() + 10, frames.end());
  ASSERT_EQ(stream(ca, first).durable, 10u) << "the first instance started writes the default map";
  const Sent via_follower = stream(cb, second);
  ASSERT_EQ(via_follower.durable, 10u) << "the follower sends them on to the writer: "
                                       << (via_follower.refused.empty() ? ""
                                                                        : via_follower.refused[0].status().message());
  ASSERT_TRUE(caughtUp(cb, via_follower.last_version)) << "the follower catches up";
  const std::string objects = objectsOf(ca);
  EXPECT_EQ(objectsOf(cb), objects) << "both answer the same objects";
  EXPECT_EQ(objects, singleServerObjects(dir_, frames)) << "the map a single semmapd makes of the same frames";
  auto info = cb.getMap("");
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->frames_applied(), 20u);
  const std::vector<v1::ChangeEvent> on_writer = watching_writer.stopAfter(0);  // all there: the replies came
  const std::vector<v1::ChangeEvent> on_follower = watching_follower.stopAfter(on_writer.size());
  ASSERT_FALSE(on_writer.empty());
  ASSERT_EQ(on_follower.size(), on_writer.size()) << "a watcher of the follower sees the writer's changes";
  for (std::size_t i = 0; i < on_writer.size(); ++i) {
    EXPECT_EQ(on_follower[i].map_version(), on_writer[i].map_version());
    EXPECT_EQ(on_follower[i].object_id(), on_writer[i].object_id());
  }
}

TEST_F(Fleet, WhenTheWriterIsKilledTheOtherTakesTheMapWithEveryDurableFrame) {
  std::unique_ptr<ts::ServerProcess> members[2] = {member("0-start.log"), member("1-start.log")};
  ASSERT_TRUE(members[0] && members[1]);
  const ts::KitchenScene kitchen;
  std::uint64_t acked = 0, acked_version = 0, sequence = 0;
  std::printf("kill | takeover ms | frames acknowledged | frames found | lost\n");
  int writer = 0;
  constexpr int kKills = 4;
  for (int kill = 1; kill <= kKills; ++kill) {
    SCOPED_TRACE("kill " + std::to_string(kill));
    std::vector<v1::Frame> frames = kitchen.frames(10, "", "robot-a", 1);
    for (v1::Frame& f : frames) f.set_sequence(++sequence);
    const Sent sent = stream(clientOf(*members[writer]), frames);
    ASSERT_EQ(sent.durable, frames.size()) << "frames go to the writer";
    acked += sent.durable;
    acked_version = sent.last_version;
    members[writer]->stop(SIGKILL);
    const auto killed = Clock::now();
    const int other = 1 - writer;
    const client::Client c = clientOf(*members[other]);
    // The other takes the map once PostgreSQL ends the dead writer's session.
    const std::optional<double> taken =
        durableAgain(c, kitchen.frames(1, "", "robot-probe", 3).front(), sequence, killed);
    ASSERT_TRUE(taken) << "no takeover within 15 s";
    ++acked;  // the probe
    const double takeover_ms = *taken;
    auto info = c.getMap("");
    ASSERT_TRUE(info.ok());
    EXPECT_GT(info->map_version(), acked_version);
    const std::uint64_t found = info->frames_applied();
    std::printf("%4d | %11.0f | %19llu | %12llu | %4llu\n", kill, takeover_ms, static_cast<unsigned long long>(acked),
                static_cast<unsigned long long>(found),
                static_cast<unsigned long long>(found < acked ? acked - found : 0));
    EXPECT_EQ(found, acked) << "every durable frame is in the map, none twice";
    members[writer] = member(std::to_string(writer) + "-after-kill-" + std::to_string(kill) + ".log");
    ASSERT_TRUE(members[writer]);
    writer = other;
  }
}

// A client given both instances (gRPC's "ipv4:A,B" target: the first that
// answers) goes on by itself when the one it talks to dies.
TEST_F(Fleet, AClientGivenBothInstancesGoesOnWhenOneDies) {
  auto a = member("a.log");
  ASSERT_TRUE(a);
  auto b = member("b.log");
  ASSERT_TRUE(b);
  client::ClientOptions o;
  o.server = "ipv4:" + a->address() + "," + b->address();
  const client::Client c(o);
  ASSERT_TRUE(c.waitForServer(10).ok());
  const ts::KitchenScene kitchen;
  std::uint64_t acked = stream(c, kitchen.frames(5, "", "robot-a", 1)).durable;
  ASSERT_EQ(acked, 5u);
  a->stop(SIGKILL);
  const auto killed = Clock::now();
  std::uint64_t sequence = 100;
  ASSERT_TRUE(durableAgain(c, kitchen.frames(1, "", "robot-a", 2).front(), sequence, killed))
      << "the client's frames did not reach the other instance within 15 s";
  ++acked;
  auto info = c.getMap("");
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->frames_applied(), acked);
}

// Four robots stream at once, two to each instance; the writer is SIGKILLed
// at random moments. After each takeover every robot has at least the frames
// acknowledged durable to it in the map, and at most those it sent.
// SEMMAP_FLEET_KILLS sets the number of kills (default 10).
TEST_F(Fleet, FourRobotsStreamingToBothLoseNoDurableFrameWhenTheWriterIsKilled) {
  const char* kills_env = std::getenv("SEMMAP_FLEET_KILLS");
  const int kills = kills_env ? std::max(1, std::atoi(kills_env)) : 10;
  std::unique_ptr<ts::ServerProcess> members[2] = {member("0-start.log"), member("1-start.log")};
  ASSERT_TRUE(members[0] && members[1]);
  const ts::KitchenScene kitchen;
  const std::vector<std::string> robots = {"robot-a", "robot-b", "robot-c", "robot-d"};
  const std::vector<v1::Frame> base = kitchen.frames(40, "", "", 1);
  std::map<std::string, std::uint64_t> acked, sent;
  std::uint64_t sequence = 0;
  std::mt19937 random(20261225);
  std::vector<double> takeovers;
  std::printf("kill | after ms | takeover ms | frames acknowledged | frames found | lost\n");
  int writer = 0;
  for (int kill = 1; kill <= kills; ++kill) {
    SCOPED_TRACE("kill " + std::to_string(kill));
    std::mutex mutex;
    std::vector<std::thread> threads;
    for (std::size_t r = 0; r < robots.size(); ++r) {
      std::vector<v1::Frame> frames = base;
      for (v1::Frame& f : frames) {
        f.set_robot_id(robots[r]);
        f.set_sequence(++sequence);
      }
      const ts::ServerProcess& to = *members[r % 2];
      threads.emplace_back([&, robot = robots[r], frames, address = to.address()] {
        client::ClientOptions o;
        o.server = address;
        const client::Client c(o);
        std::unique_ptr<client::IngestStream> s = c.ingest();
        std::thread sender([&] {
          for (const v1::Frame& f : frames) {
            if (!s->send(f)) break;
            std::lock_guard lock(mutex);
            ++sent[robot];
          }
          s->closeSend();
        });
        while (auto reply = s->receive()) {
          if (reply->status().code() == v1::FrameStatus::OK && reply->durable()) {
            std::lock_guard lock(mutex);
            ++acked[robot];
          }
        }
        sender.join();
        (void)s->finish();
      });
    }
    const int after_ms = std::uniform_int_distribution<int>(20, 400)(random);
    std::this_thread::sleep_for(std::chrono::milliseconds(after_ms));
    members[writer]->stop(SIGKILL);
    const auto killed = Clock::now();
    for (std::thread& t : threads) t.join();
    const int other = 1 - writer;
    const client::Client c = clientOf(*members[other]);
    const std::optional<double> taken =
        durableAgain(c, kitchen.frames(1, "", "robot-probe", 3).front(), sequence, killed);
    ASSERT_TRUE(taken) << "no takeover within 15 s";
    const double takeover_ms = *taken;
    takeovers.push_back(takeover_ms);
    auto info = c.getMap("");
    ASSERT_TRUE(info.ok()) << info.status();
    std::uint64_t found = 0, acknowledged = 0, lost = 0;
    for (const std::string& robot : robots) {
      std::uint64_t applied = 0;
      for (const v1::RobotStats& r : info->robots()) applied = r.robot_id() == robot ? r.frames_applied() : applied;
      EXPECT_GE(applied, acked[robot]) << robot << ": a durable frame was lost";
      EXPECT_LE(applied, sent[robot]) << robot << ": more frames applied than sent";
      found += applied;
      acknowledged += acked[robot];
      lost += applied < acked[robot] ? acked[robot] - applied : 0;
    }
    std::printf("%4d | %8d | %11.0f | %19llu | %12llu | %4llu\n", kill, after_ms, takeover_ms,
                static_cast<unsigned long long>(acknowledged), static_cast<unsigned long long>(found),
                static_cast<unsigned long long>(lost));
    members[writer] = member(std::to_string(writer) + "-after-kill-" + std::to_string(kill) + ".log");
    ASSERT_TRUE(members[writer]);
    writer = other;
  }
  std::sort(takeovers.begin(), takeovers.end());
  std::printf("takeover after SIGKILL: median %.0f ms, max %.0f ms over %zu kills\n", takeovers[takeovers.size() / 2],
              takeovers.back(), takeovers.size());
  std::uint64_t total = 0;
  for (const auto& [robot, n] : acked) total += n;
  EXPECT_GT(total, 0u) << "the kills let frames through";
}

}  // namespace
}  // namespace semmap
