// Several semmapd on one PostgreSQL database (server.fleet_address), end to
// end: one instance writes a map and the other serves a follower copy that
// catches up with it and names the writer to frames sent to it; when the
// writer is SIGKILLed the other takes the map within seconds with every
// durably acknowledged frame in it.
#include <arpa/inet.h>
#include <gmock/gmock.h>
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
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

// A loopback port nothing listens on now: a fleet member's address must be
// known before it starts (the others send clients there).
int freePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t size = sizeof(a);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a));
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &size);
  ::close(fd);
  return ntohs(a.sin_port);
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
    const std::string address = "127.0.0.1:" + std::to_string(freePort());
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

// Waits until `c` serves map version `version` or later; false after 10 s.
bool caughtUp(const client::Client& c, std::uint64_t version) {
  for (const auto until = Clock::now() + std::chrono::seconds(10); Clock::now() < until;) {
    auto info = c.getMap("");
    if (info.ok() && info->map_version() >= version) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

TEST_F(Fleet, OneInstanceWritesAMapTheOtherFollowsItAndNamesTheWriter) {
  auto a = member("a.log");
  ASSERT_TRUE(a);
  auto b = member("b.log");
  ASSERT_TRUE(b);
  const client::Client ca = clientOf(*a), cb = clientOf(*b);
  ts::EventCollector watching_writer(ca, v1::WatchRequest{}), watching_follower(cb, v1::WatchRequest{});
  const ts::KitchenScene kitchen;
  const Sent sent = stream(ca, kitchen.frames(20, "", "robot-a", 1));
  ASSERT_EQ(sent.durable, 20u) << "the first instance started writes the default map";
  ASSERT_TRUE(caughtUp(cb, sent.last_version)) << "the follower catches up";
  EXPECT_EQ(objectsOf(cb), objectsOf(ca)) << "both answer the same objects";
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

  const Sent to_follower = stream(cb, kitchen.frames(2, "", "robot-b", 2));
  EXPECT_EQ(to_follower.durable, 0u);
  ASSERT_EQ(to_follower.refused.size(), 2u);
  EXPECT_EQ(to_follower.refused[0].status().code(), v1::FrameStatus::FAILED_PRECONDITION);
  EXPECT_EQ(to_follower.refused[0].writer_address(), a->address()) << to_follower.refused[0].status().message();
  EXPECT_THAT(to_follower.refused[0].status().message(),
              ::testing::HasSubstr("written by the semmapd at " + a->address()));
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
    v1::Frame probe = kitchen.frames(1, "", "robot-probe", 3).front();
    bool taken = false;
    while (!taken && Clock::now() - killed < std::chrono::seconds(15)) {
      probe.set_sequence(++sequence);
      const Sent tried = stream(c, {probe});
      taken = tried.durable == 1;
      acked += tried.durable;
      if (!taken) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    const double takeover_ms = std::chrono::duration<double, std::milli>(Clock::now() - killed).count();
    ASSERT_TRUE(taken) << "no takeover within 15 s";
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

}  // namespace
}  // namespace semmap
