// Durable maps, end to end with a real semmapd: a restart on the same file
// answers every query byte for byte as before and continues the same map;
// SIGKILL at any moment loses no acknowledged frame and leaves an intact
// file; damaged, unreadable, read-only and full databases fail loudly and
// never start an empty map over the file.
#include <gmock/gmock.h>
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <thread>

#include "dataset.h"
#include "postgres_location.h"
#include "remote_replay.h"
#include "semmap/client/client.h"
#include "semmap/core/mapper.h"
#include "semmap/storage/map_store.h"
#include "semmap/storage/sql.h"
#include "server_process.h"
#include "server_test_scenes.h"

namespace semmap {
namespace {

namespace ts = test_support;
namespace fs = std::filesystem;
using ::testing::HasSubstr;

const std::string kSample = SEMMAP_SAMPLE_DIR;

fs::path testDir() {
  const fs::path dir = fs::path(SEMMAP_TEST_OUTPUT_DIR) / ::testing::UnitTest::GetInstance()->current_test_info()->name();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::unique_ptr<ts::ServerProcess> startServer(const fs::path& dir, const std::string& db, const std::string& log,
                                               const std::vector<std::string>& wrapper = {}) {
  auto server = ts::ServerProcess::start(SEMMAP_SEMMAPD, {"--db", db}, (dir / log).string(), wrapper);
  EXPECT_TRUE(server.ok()) << server.status();
  return server.ok() ? std::move(*server) : nullptr;
}

client::Client clientOf(const ts::ServerProcess& server) {
  client::ClientOptions o;
  o.server = server.address();
  client::Client c(o);
  EXPECT_TRUE(c.waitForServer(10).ok());
  return c;
}

std::string json(const google::protobuf::Message& m) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(m, &out, options);
  return out;
}

// Every object with every representation (clouds included) and the answers
// to the questions a planner asks, as text.
std::string dumpEverything(const client::Client& c) {
  std::string out;
  auto all = c.listObjects();
  EXPECT_TRUE(all.ok()) << all.status();
  out += json(*all) + "\n";
  for (const v1::Object& o : all->objects()) {
    auto full = c.getObject(o.id(), {v1::REPRESENTATION_POLYGON, v1::REPRESENTATION_OBB, v1::REPRESENTATION_CENTROIDS,
                                     v1::REPRESENTATION_Z_RANGE, v1::REPRESENTATION_LIKELIHOOD,
                                     v1::REPRESENTATION_POINT_CLOUD});
    EXPECT_TRUE(full.ok());
    out += json(*full) + "\n";
  }
  out += json(*c.near(client::labelFilter({"cup"}), client::labelFilter({"box"}), 0.5)) + "\n";
  out += json(*c.on({}, client::labelFilter({"table"}))) + "\n";
  out += json(*c.nearest(0.0, 0.0, 3, client::labelFilter({"chair"}))) + "\n";
  v1::ObjectFilter region;
  region.mutable_region()->mutable_circle()->set_radius_m(2.0);
  region.mutable_region()->mutable_circle()->mutable_center()->set_y(2.0);
  out += json(*c.listObjects(region)) + "\n";
  out += json(*c.listMaps()) + "\n";
  return out;
}

enum class Backend { kSqlite, kPostgres };
void PrintTo(Backend b, std::ostream* os) { *os << (b == Backend::kSqlite ? "SQLite" : "PostgreSQL"); }

// The tests that hold for either database semmapd stores maps in: an SQLite
// file, or PostgreSQL (SEMMAP_TEST_POSTGRES, tests/support/postgres_location.h).
class DurabilityTest : public ::testing::TestWithParam<Backend> {
 protected:
  void SetUp() override {
    if (!sqlite() && ts::postgresTestUrl().empty()) {
      GTEST_SKIP() << ts::kPostgresVariable << " is not set: no PostgreSQL to test against (tests/run starts one)";
    }
  }
  bool sqlite() const { return GetParam() == Backend::kSqlite; }
  // Where the test's semmapd keeps its maps: a new file in `dir`, or a new
  // schema of the test database.
  std::string storeIn(const fs::path& dir) const {
    if (sqlite()) return (dir / "semmap.db").string();
    auto url = ts::freshPostgresStore(
        ts::schemaName(std::string("durability_") + ::testing::UnitTest::GetInstance()->current_test_info()->name()));
    EXPECT_TRUE(url.ok()) << url.status();
    return url.ok() ? *url : "";
  }
  // SQLite's own check of the file; PostgreSQL checks its pages itself.
  std::string integrityOf(const std::string& db) const;
};

INSTANTIATE_TEST_SUITE_P(Backends, DurabilityTest, ::testing::Values(Backend::kSqlite, Backend::kPostgres),
                         [](const ::testing::TestParamInfo<Backend>& info) {
                           return info.param == Backend::kSqlite ? "Sqlite" : "Postgres";
                         });

TEST_P(DurabilityTest, ARestartServesTheSameMapByteForByteAndContinuesIt) {
  const fs::path dir = testDir();
  const std::string db = storeIn(dir);
  auto dataset = tools::loadDataset(kSample);
  ASSERT_TRUE(dataset.ok()) << dataset.status();
  constexpr std::size_t kFirstPart = 40;

  std::string before;
  std::vector<std::pair<std::uint64_t, std::uint64_t>> history_before;
  std::uint64_t version = 0;
  {
    auto server = startServer(dir, db, "first.log");
    ASSERT_TRUE(server);
    const client::Client c = clientOf(*server);
    tools::RemoteReplayOptions options;
    options.max_frames = kFirstPart;
    auto replayed = tools::replayToServer(*dataset, c, options);
    ASSERT_TRUE(replayed.ok()) << replayed.status();
    ASSERT_EQ(replayed->applied, kFirstPart);
    version = replayed->map_version;
    before = dumpEverything(c);
    v1::WatchRequest recent;
    recent.set_after_map_version(version - 3);
    for (const auto& e : ts::EventCollector(c, recent).stopAfter(1)) {
      history_before.emplace_back(e.map_version(), e.object_id());
    }
    EXPECT_EQ(server->stop(SIGTERM), 0);
  }

  auto server = startServer(dir, db, "second.log");
  ASSERT_TRUE(server);
  EXPECT_THAT(server->log(), HasSubstr("loaded maps=1"));
  const client::Client c = clientOf(*server);
  EXPECT_EQ(dumpEverything(c), before) << "objects, clouds, likelihood windows and query answers are identical";

  // A watcher that saw version v - 3 before the restart resumes after it.
  v1::WatchRequest recent;
  recent.set_after_map_version(version - 3);
  std::vector<std::pair<std::uint64_t, std::uint64_t>> history_after;
  for (const auto& e : ts::EventCollector(c, recent).stopAfter(history_before.size())) {
    history_after.emplace_back(e.map_version(), e.object_id());
  }
  EXPECT_EQ(history_after, history_before);

  // The rest of the frames update the same objects: the result is exactly
  // the uninterrupted offline replay of all frames.
  tools::RemoteReplayOptions rest;
  rest.first = kFirstPart;
  auto replayed = tools::replayToServer(*dataset, c, rest);
  ASSERT_TRUE(replayed.ok()) << replayed.status();
  auto mapper = Mapper::create(MapperConfig{});
  ASSERT_TRUE(mapper.ok());
  for (std::size_t i = 0; i < dataset->frames.size(); ++i) {
    auto frame = tools::loadFrame(*dataset, i);
    ASSERT_TRUE(frame.ok());
    ASSERT_TRUE(mapper->apply(*frame).ok());
  }
  v1::ObjectFilter everything;
  everything.set_include_tentative(true);
  auto listed = c.listObjects(everything);
  ASSERT_TRUE(listed.ok());
  ASSERT_EQ(static_cast<std::size_t>(listed->objects_size()), mapper->objects().size());
  auto expected = mapper->objects().objects().begin();
  for (const v1::Object& o : listed->objects()) {
    const MapObject& e = (expected++)->second;
    EXPECT_EQ(o.id(), e.id.value);
    EXPECT_EQ(o.label(), e.label);
    EXPECT_EQ(o.version(), e.version);
    ASSERT_EQ(static_cast<std::size_t>(o.likelihood().window_size()), e.existence.window().size());
    for (int i = 0; i < o.likelihood().window_size(); ++i) {
      EXPECT_EQ(o.likelihood().window(i), e.existence.window()[static_cast<std::size_t>(i)]);
    }
    ASSERT_EQ(static_cast<std::size_t>(o.footprint().vertices_size()), e.shapes.footprint.size());
    for (int i = 0; i < o.footprint().vertices_size(); ++i) {
      EXPECT_EQ(o.footprint().vertices(i).x(), e.shapes.footprint[static_cast<std::size_t>(i)].x);
    }
  }
  EXPECT_EQ(listed->map_version(), mapper->mapVersion());
}

std::string integrity(const fs::path& db) {
  auto opened = storage::Database::open(db.string(), storage::Database::Mode::kReadOnly);
  if (!opened.ok()) return opened.status().toString();
  auto result = opened->integrityCheck();
  return result.ok() ? *result : result.status().toString();
}

std::string DurabilityTest::integrityOf(const std::string& db) const { return sqlite() ? integrity(db) : "ok"; }

TEST_P(DurabilityTest, SigkillAtAnyPointLosesNoAcknowledgedFrame) {
  const fs::path dir = testDir();
  const std::string db = storeIn(dir);
  const ts::KitchenScene kitchen;
  const std::vector<v1::Frame> frames = kitchen.frames(30, "", "robot-a", 1);
  std::mt19937 random(20261212);
  std::uint64_t acked_frames = 0, sent_frames = 0, acked_version = 0;
  // Five kill points by acknowledged frame count, five by random delay.
  const std::vector<int> after_acks = {1, 2, 4, 7, 11};
  for (int round = 0; round < 10; ++round) {
    SCOPED_TRACE("round " + std::to_string(round));
    auto server = startServer(dir, db, "round-" + std::to_string(round) + ".log");
    ASSERT_TRUE(server);
    const client::Client c = clientOf(*server);
    auto info = c.getMap("");
    ASSERT_TRUE(info.ok()) << info.status();
    EXPECT_GE(info->map_version(), acked_version) << "an acknowledged frame was lost";
    EXPECT_GE(info->frames_applied(), acked_frames);
    EXPECT_LE(info->frames_applied(), sent_frames);

    std::unique_ptr<client::IngestStream> stream = c.ingest();
    std::atomic<int> acks{0};
    std::atomic<std::uint64_t> round_version{0};
    std::thread sender([&] {
      for (const v1::Frame& f : frames) {
        if (!stream->send(f)) break;
        ++sent_frames;
      }
    });
    std::thread receiver([&] {
      while (auto reply = stream->receive()) {
        if (reply->status().code() == v1::FrameStatus::OK && reply->durable()) {
          round_version = reply->map_version();
          ++acks;
        }
      }
    });
    if (round < 5) {
      while (acks < after_acks[static_cast<std::size_t>(round)]) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(std::uniform_int_distribution<int>(20, 600)(random)));
    }
    server->stop(SIGKILL);
    sender.join();
    receiver.join();
    (void)stream->finish();
    acked_frames += static_cast<std::uint64_t>(acks.load());
    acked_version = std::max(acked_version, round_version.load());
    EXPECT_EQ(integrityOf(db), "ok");
  }
  auto server = startServer(dir, db, "final.log");
  ASSERT_TRUE(server);
  auto info = clientOf(*server).getMap("");
  ASSERT_TRUE(info.ok());
  EXPECT_GE(info->map_version(), acked_version);
  EXPECT_GE(info->frames_applied(), acked_frames);
  EXPECT_GT(acked_frames, 10u) << "the kill points let frames through";
}

// Four robots stream into one map at once; semmapd is SIGKILLed at random
// moments. After each restart the file is intact, and every robot has at
// least as many frames applied as were acknowledged durable to it before
// the kill. SEMMAP_CRASH_KILLS sets the number of kills (default 8; the
// issue's full run: 20 or more).
TEST_P(DurabilityTest, FourRobotsSigkilledAtRandomMomentsLoseNoAcknowledgedFrame) {
  const fs::path dir = testDir();
  const std::string db = storeIn(dir);
  const ts::KitchenScene kitchen;
  const char* kills_env = std::getenv("SEMMAP_CRASH_KILLS");
  const int kills = kills_env ? std::max(1, std::atoi(kills_env)) : 8;
  const std::vector<std::string> robots = {"robot-a", "robot-b", "robot-c", "robot-d"};
  std::map<std::string, std::uint64_t> acked, sent;  // per robot, over all rounds
  std::uint64_t sequence = 0;
  const std::vector<v1::Frame> base = kitchen.frames(100, "", "", 1);  // rendered once, sent by every robot
  std::mt19937 random(20261224);
  std::printf("kill | after ms | frames acknowledged (so far) | frames found after restart | lost\n");
  int after_ms = 0;
  for (int round = 0; round <= kills; ++round) {
    SCOPED_TRACE("round " + std::to_string(round));
    auto server = startServer(dir, db, "robots-" + std::to_string(round) + ".log");
    ASSERT_TRUE(server);
    const client::Client c = clientOf(*server);
    auto info = c.getMap("");
    ASSERT_TRUE(info.ok()) << info.status();
    std::uint64_t found = 0, lost = 0, acknowledged = 0;
    for (const std::string& robot : robots) {
      std::uint64_t applied = 0;
      for (const v1::RobotStats& r : info->robots()) applied = r.robot_id() == robot ? r.frames_applied() : applied;
      EXPECT_GE(applied, acked[robot]) << robot << ": an acknowledged frame was lost";
      EXPECT_LE(applied, sent[robot]) << robot;
      found += applied;
      acknowledged += acked[robot];
      lost += applied < acked[robot] ? acked[robot] - applied : 0;
    }
    EXPECT_EQ(integrityOf(db), "ok");
    if (round > 0) {
      std::printf("%4d | %8d | %28llu | %25llu | %4llu\n", round, after_ms,
                  static_cast<unsigned long long>(acknowledged), static_cast<unsigned long long>(found),
                  static_cast<unsigned long long>(lost));
    }
    if (round == kills) break;

    std::vector<std::thread> threads;
    std::mutex mutex;
    for (const std::string& robot : robots) {
      std::vector<v1::Frame> frames = base;
      for (v1::Frame& f : frames) {
        f.set_robot_id(robot);
        f.set_sequence(++sequence);
      }
      threads.emplace_back([&, robot, frames] {
        std::unique_ptr<client::IngestStream> stream = c.ingest();
        std::thread sender([&] {
          for (const v1::Frame& f : frames) {
            if (!stream->send(f)) break;
            std::lock_guard lock(mutex);
            ++sent[robot];
          }
        });
        while (auto reply = stream->receive()) {
          if (reply->status().code() == v1::FrameStatus::OK && reply->durable()) {
            std::lock_guard lock(mutex);
            ++acked[robot];
          }
        }
        sender.join();
        (void)stream->finish();
      });
    }
    after_ms = std::uniform_int_distribution<int>(5, 250)(random);  // 400 frames take longer
    std::this_thread::sleep_for(std::chrono::milliseconds(after_ms));
    server->stop(SIGKILL);
    for (std::thread& t : threads) t.join();
  }
  std::uint64_t total = 0;
  for (const auto& [robot, n] : acked) total += n;
  EXPECT_GT(total, 0u) << "the kills let frames through";
}

TEST(Durability, FilesItCannotUseStopTheStartWithAClearMessage) {
  const fs::path dir = testDir();
  auto run = [&](const std::string& db, const std::string& log, const std::vector<std::string>& wrapper = {}) {
    return ts::ServerProcess::run(SEMMAP_SEMMAPD, {"--db", db}, (dir / log).string(), wrapper);
  };

  // Not a database: refused, and left as it was.
  const fs::path garbage = dir / "garbage.db";
  {
    std::ofstream out(garbage, std::ios::binary);
    for (int i = 0; i < 8192; ++i) out.put(static_cast<char>((i * 31) & 0xff));
  }
  const auto garbage_size = fs::file_size(garbage);
  auto [code, log] = run(garbage.string(), "garbage.log");
  EXPECT_EQ(code, 1);
  EXPECT_THAT(log, HasSubstr("not a semmap database or is damaged"));
  EXPECT_EQ(fs::file_size(garbage), garbage_size);

  // A real map file cut in half: never served as an empty map.
  const fs::path truncated = dir / "truncated.db";
  {
    auto server = startServer(dir, truncated, "make.log");
    ASSERT_TRUE(server);
    const ts::KitchenScene kitchen;
    std::unique_ptr<client::IngestStream> stream = clientOf(*server).ingest();
    for (const v1::Frame& f : kitchen.frames(6, "", "robot-a", 1)) stream->send(f);
    stream->closeSend();
    while (stream->receive()) {
    }
    ASSERT_TRUE(stream->finish().ok());
    EXPECT_EQ(server->stop(SIGTERM), 0);
  }
  fs::resize_file(truncated, fs::file_size(truncated) / 2);
  std::tie(code, log) = run(truncated.string(), "truncated.log");
  EXPECT_EQ(code, 1) << log;
  EXPECT_THAT(log, HasSubstr("cannot start"));
  EXPECT_THAT(log, ::testing::AnyOf(HasSubstr("damaged"), HasSubstr("malformed")));

  // A path that cannot be created.
  std::tie(code, log) = run("/proc/semmap-test.db", "proc.log");
  EXPECT_EQ(code, 1);
  EXPECT_THAT(log, HasSubstr("/proc/semmap-test.db"));

  // A newer schema.
  const fs::path newer = dir / "newer.db";
  {
    auto server = startServer(dir, newer, "newer-make.log");
    ASSERT_TRUE(server);
  }
  {
    auto opened = storage::Database::open(newer.string());
    ASSERT_TRUE(opened.ok());
    ASSERT_TRUE(opened->exec("UPDATE schema_version SET version = " + std::to_string(storage::kSchemaVersion + 1)).ok());
  }
  std::tie(code, log) = run(newer.string(), "newer.log");
  EXPECT_EQ(code, 1);
  EXPECT_THAT(log, HasSubstr("written by a newer semmap"));

  // Read-only: the file and its folder cannot be written by the server's
  // user (root ignores permissions, so the server then runs as nobody).
  const fs::path ro_dir = dir / "read-only";
  fs::create_directories(ro_dir);
  const fs::path ro = ro_dir / "semmap.db";
  fs::copy_file(newer, ro);
  {
    auto opened = storage::Database::open(ro.string());
    ASSERT_TRUE(opened.ok());
    ASSERT_TRUE(opened->exec("UPDATE schema_version SET version = 1; PRAGMA journal_mode = DELETE").ok());
  }
  fs::permissions(ro, fs::perms::owner_read | fs::perms::group_read | fs::perms::others_read);
  fs::permissions(ro_dir, fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec |
                              fs::perms::others_read | fs::perms::others_exec);
  std::vector<std::string> as_user;
  if (geteuid() == 0) as_user = {"setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"};
  std::tie(code, log) = run(ro.string(), "read-only.log", as_user);
  EXPECT_EQ(code, 1) << log;
  EXPECT_THAT(log, HasSubstr(ro.string()));
  EXPECT_THAT(log, ::testing::AnyOf(HasSubstr("readonly"), HasSubstr("read-only"), HasSubstr("writable")));
}

TEST(Durability, AFullDiskRefusesFramesKeepsServingAndLosesNothingStored) {
  const fs::path dir = testDir(), db = dir / "semmap.db";
  const ts::KitchenScene kitchen;
  std::uint64_t durable_version = 0, full_replies = 0;
  {
    // The file size limit stands in for a full disk.
    auto server = startServer(dir, db, "limited.log", {"prlimit", "--fsize=400000"});
    ASSERT_TRUE(server);
    const client::Client c = clientOf(*server);
    std::unique_ptr<client::IngestStream> stream = c.ingest();
    std::thread sender([&] {
      for (int round = 0; round < 8; ++round) {
        for (const v1::Frame& f : kitchen.frames(10, "", "robot-a", 1 + 10 * static_cast<std::uint64_t>(round))) {
          if (!stream->send(f)) return;
        }
      }
      stream->closeSend();
    });
    while (auto reply = stream->receive()) {
      if (reply->status().code() == v1::FrameStatus::OK) {
        EXPECT_TRUE(reply->durable());
        durable_version = std::max(durable_version, reply->map_version());
      } else {
        EXPECT_EQ(reply->status().code(), v1::FrameStatus::RESOURCE_EXHAUSTED) << reply->status().message();
        EXPECT_THAT(reply->status().message(), HasSubstr("could not be stored"));
        ++full_replies;
      }
    }
    sender.join();
    EXPECT_TRUE(stream->finish().ok());
    ASSERT_GT(full_replies, 0u) << "the limit was never reached; raise the frame count";
    ASSERT_GT(durable_version, 0u);
    auto info = c.getMap("");
    ASSERT_TRUE(info.ok()) << "the server still answers";
    EXPECT_EQ(info->map_version(), durable_version) << "memory went back to what is stored";
    server->stop(SIGTERM);
  }
  EXPECT_EQ(integrity(db), "ok");
  auto server = startServer(dir, db, "after.log");
  ASSERT_TRUE(server);
  auto info = clientOf(*server).getMap("");
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->map_version(), durable_version);
}

}  // namespace
}  // namespace semmap
