// Standing queries end to end on real data: the redkitchen frames replayed
// into a real semmapd with "Mug on Table" and "anything within 0.3 m of the
// Box". The ENTER / EXIT events its Subscribe streams deliver equal what
// re-running on() / near() after every frame gives (computed here on an
// offline Mapper fed the same frames), across a reconnect in the middle, a
// stretch with no subscriber and a restart of the server.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <mutex>
#include <set>
#include <thread>
#include <tuple>

#include "dataset.h"
#include "remote_replay.h"
#include "semmap/client/client.h"
#include "semmap/core/mapper.h"
#include "semmap/core/queries.h"
#include "server_process.h"

namespace semmap {
namespace {

namespace fs = std::filesystem;
namespace ts = test_support;

const std::string kRedkitchen = std::string(SEMMAP_SHARED_DATA_DIR) + "/redkitchen";

// (kind, map version, subject id, reference id): what a test compares.
using Event = std::tuple<int, std::uint64_t, std::uint64_t, std::uint64_t>;

struct Query {
  std::string name;
  v1::StandingQuery wire;
  // The same relation, recomputed from scratch on a map.
  std::function<std::set<std::pair<std::uint64_t, std::uint64_t>>(const ObjectMap&)> pairs;
};

v1::ObjectFilter wireLabels(const std::string& label) {
  v1::ObjectFilter f;
  if (!label.empty()) f.add_labels(label);
  return f;
}

ObjectFilter coreLabels(const std::string& label) {
  ObjectFilter f;
  if (!label.empty()) f.labels = {label};
  return f;
}

std::set<std::pair<std::uint64_t, std::uint64_t>> idsOf(const StatusOr<std::vector<ObjectPair>>& pairs) {
  EXPECT_TRUE(pairs.ok()) << pairs.status();
  std::set<std::pair<std::uint64_t, std::uint64_t>> out;
  if (pairs.ok()) {
    for (const ObjectPair& p : *pairs) out.insert({p.a.value, p.b.value});
  }
  return out;
}

std::vector<Query> kitchenQueries(const LabelPolicy& labels) {
  Query on{"mug-on-table", {}, {}};
  on.wire.set_relation(v1::StandingQuery::ON);
  *on.wire.mutable_subject() = wireLabels("Mug");
  *on.wire.mutable_reference() = wireLabels("Table");
  on.pairs = [&labels](const ObjectMap& m) {
    return idsOf(onPairs(m, labels, coreLabels("Mug"), coreLabels("Table")));
  };
  Query near{"near-the-box", {}, {}};
  near.wire.set_relation(v1::StandingQuery::NEAR);
  *near.wire.mutable_reference() = wireLabels("Box");
  near.wire.set_within_m(0.3);
  near.pairs = [&labels](const ObjectMap& m) {
    return idsOf(nearPairs(m, labels, coreLabels(""), coreLabels("Box"), 0.3));
  };
  return {on, near};
}

// Per query: the transitions after every frame, exits then enters, each
// ascending by (subject, reference), as the server sends them; and what
// satisfies each query at the end.
struct Offline {
  std::vector<std::vector<Event>> events;
  std::vector<std::set<std::pair<std::uint64_t, std::uint64_t>>> final_pairs;
  std::vector<std::uint64_t> version_after;  // the map version after frame i
};

Offline replayOffline(const tools::Dataset& dataset, const std::vector<Query>& queries, Mapper& mapper) {
  Offline out;
  out.events.resize(queries.size());
  out.final_pairs.resize(queries.size());
  for (std::size_t i = 0; i < dataset.frames.size(); ++i) {
    auto frame = tools::loadFrame(dataset, i);
    EXPECT_TRUE(frame.ok()) << frame.status();
    frame->robot_id = "replay";
    auto result = mapper.apply(*frame);
    EXPECT_TRUE(result.ok()) << result.status();
    out.version_after.push_back(mapper.mapVersion());
    for (std::size_t q = 0; q < queries.size(); ++q) {
      const auto now = queries[q].pairs(mapper.objects());
      std::set<std::pair<std::uint64_t, std::uint64_t>>& before = out.final_pairs[q];
      for (const auto& p : before) {
        if (!now.count(p))
          out.events[q].emplace_back(v1::SubscriptionEvent::EXIT, mapper.mapVersion(), p.first, p.second);
      }
      for (const auto& p : now) {
        if (!before.count(p))
          out.events[q].emplace_back(v1::SubscriptionEvent::ENTER, mapper.mapVersion(), p.first, p.second);
      }
      before = now;
    }
  }
  return out;
}

// Follows one subscription on a thread, keeping its events.
class Follower {
 public:
  Follower(const client::Client& client, v1::SubscribeRequest request) {
    thread_ = std::thread([this, &client, request] {
      status_ = client.subscribe(
          request,
          [this](const v1::SubscriptionEvent& e) {
            std::lock_guard lock(mutex_);
            events_.push_back(e);
            return true;
          },
          &context_);
    });
  }
  ~Follower() { stop(); }

  // Waits until `count` ENTER / EXIT events arrived (or 30 s passed).
  void waitFor(std::size_t count) {
    for (int i = 0; i < 3000 && transitions().size() < count; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }
  // Waits until a SYNCED event of at least `version` arrived (or 30 s passed).
  bool waitForSynced(std::uint64_t version) {
    for (int i = 0; i < 3000; ++i) {
      {
        std::lock_guard lock(mutex_);
        for (const v1::SubscriptionEvent& e : events_) {
          if (e.kind() == v1::SubscriptionEvent::SYNCED && e.map_version() >= version) return true;
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }
  std::vector<Event> transitions() const {
    std::lock_guard lock(mutex_);
    std::vector<Event> out;
    for (const v1::SubscriptionEvent& e : events_) {
      if (e.kind() == v1::SubscriptionEvent::ENTER || e.kind() == v1::SubscriptionEvent::EXIT) {
        out.emplace_back(e.kind(), e.map_version(), e.subject().id(), e.reference().id());
      }
    }
    return out;
  }
  std::vector<v1::SubscriptionEvent> all() const {
    std::lock_guard lock(mutex_);
    return events_;
  }
  void stop() {
    if (!thread_.joinable()) return;
    context_.TryCancel();
    thread_.join();
  }

 private:
  mutable std::mutex mutex_;
  std::vector<v1::SubscriptionEvent> events_;
  Status status_;
  grpc::ClientContext context_;
  std::thread thread_;
};

std::vector<Event> upTo(const std::vector<Event>& events, std::uint64_t version) {
  std::vector<Event> out;
  for (const Event& e : events) {
    if (std::get<1>(e) <= version) out.push_back(e);
  }
  return out;
}

fs::path outputDir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const fs::path dir = fs::path(SEMMAP_TEST_OUTPUT_DIR) / info->name();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

void replay(const tools::Dataset& dataset, const client::Client& c, std::size_t first, std::size_t count) {
  tools::RemoteReplayOptions options;
  options.first = first;
  options.max_frames = count;
  auto summary = tools::replayToServer(dataset, c, options);
  ASSERT_TRUE(summary.ok()) << summary.status();
  ASSERT_EQ(summary->applied, count);
}

TEST(Subscriptions, EventsEqualOnAndNearAfterEveryFrameAcrossAReconnectAndARestart) {
  auto dataset = tools::loadDataset(kRedkitchen);
  ASSERT_TRUE(dataset.ok()) << dataset.status();
  const std::size_t n = dataset->frames.size();
  const MapperConfig config;
  auto mapper = Mapper::create(config);
  ASSERT_TRUE(mapper.ok());
  const std::vector<Query> queries = kitchenQueries(config.labels);
  const Offline offline = replayOffline(*dataset, queries, *mapper);
  for (std::size_t q = 0; q < queries.size(); ++q) {
    std::printf("%s: %zu pairs at the end; transitions:", queries[q].name.c_str(), offline.final_pairs[q].size());
    for (const Event& e : offline.events[q]) {
      std::printf(" %s@%llu", std::get<0>(e) == v1::SubscriptionEvent::ENTER ? "enter" : "exit",
                  static_cast<unsigned long long>(std::get<1>(e)));
    }
    std::printf("\n");
    ASSERT_GE(offline.events[q].size(), 2u) << "the data should exercise " << queries[q].name;
  }

  // The parts below: followed live, then recorded with nobody listening
  // and read after the restart, then followed again.
  const std::size_t first_part = n / 3, second_part = n / 3;
  const std::uint64_t v1_end = offline.version_after[first_part - 1];
  const std::uint64_t v2_end = offline.version_after[first_part + second_part - 1];
  std::printf("the parts end at map versions %llu, %llu, %llu\n", static_cast<unsigned long long>(v1_end),
              static_cast<unsigned long long>(v2_end), static_cast<unsigned long long>(offline.version_after.back()));
  for (const std::uint64_t end : {v1_end, v2_end, offline.version_after.back()}) {
    const std::uint64_t begin = end == v1_end ? 0 : end == v2_end ? v1_end : v2_end;
    bool any = false;
    for (const auto& events : offline.events) {
      for (const Event& e : events) any = any || (std::get<1>(e) > begin && std::get<1>(e) <= end);
    }
    EXPECT_TRUE(any) << "no transition in map versions (" << begin << ", " << end << "]";
  }

  const fs::path dir = outputDir();
  const std::string db = (dir / "map.db").string();
  auto started = ts::ServerProcess::start(SEMMAP_SEMMAPD, {"--db", db}, (dir / "first.log").string());
  ASSERT_TRUE(started.ok()) << started.status();
  std::unique_ptr<ts::ServerProcess> server = std::move(*started);
  client::ClientOptions options;
  options.server = server->address();
  auto c = std::make_unique<client::Client>(options);
  ASSERT_TRUE(c->waitForServer(10).ok());
  for (const Query& q : queries) {
    auto created = c->createSubscription(q.name, q.wire);
    ASSERT_TRUE(created.ok()) << created.status();
    EXPECT_EQ(created->created_map_version(), 0u);
    // Creating it again with the same query is the same subscription.
    auto again = c->createSubscription(q.name, q.wire);
    ASSERT_TRUE(again.ok()) << again.status();
  }

  // First part: followed live; the followers stop after it (a reconnect).
  std::vector<std::unique_ptr<Follower>> followers;
  for (const Query& q : queries) {
    v1::SubscribeRequest r;
    r.set_name(q.name);
    followers.push_back(std::make_unique<Follower>(*c, r));
  }
  replay(*dataset, *c, 0, first_part);
  std::vector<std::vector<Event>> received(queries.size());
  std::vector<std::uint64_t> resume_after(queries.size(), 0);
  for (std::size_t q = 0; q < queries.size(); ++q) {
    followers[q]->waitFor(upTo(offline.events[q], v1_end).size());
    followers[q]->stop();
    const auto all = followers[q]->all();
    ASSERT_FALSE(all.empty());
    EXPECT_EQ(all.front().kind(), v1::SubscriptionEvent::SYNCED);
    EXPECT_EQ(all.front().map_version(), 0u);
    received[q] = followers[q]->transitions();
    for (const v1::SubscriptionEvent& e : all) resume_after[q] = std::max(resume_after[q], e.map_version());
  }
  followers.clear();

  // Second part: nobody listens; then the server restarts on its file.
  replay(*dataset, *c, first_part, second_part);
  EXPECT_EQ(server->stop(SIGTERM), 0);
  started = ts::ServerProcess::start(SEMMAP_SEMMAPD, {"--db", db}, (dir / "second.log").string());
  ASSERT_TRUE(started.ok()) << started.status();
  server = std::move(*started);
  options.server = server->address();
  c = std::make_unique<client::Client>(options);
  ASSERT_TRUE(c->waitForServer(10).ok());
  auto listed = c->listSubscriptions();
  ASSERT_TRUE(listed.ok()) << listed.status();
  ASSERT_EQ(listed->subscriptions_size(), 2);

  // Third part: resumed after the last version each follower saw.
  for (std::size_t q = 0; q < queries.size(); ++q) {
    v1::SubscribeRequest r;
    r.set_name(queries[q].name);
    r.set_after_map_version(resume_after[q]);
    followers.push_back(std::make_unique<Follower>(*c, r));
  }
  replay(*dataset, *c, first_part + second_part, n - first_part - second_part);
  for (std::size_t q = 0; q < queries.size(); ++q) {
    SCOPED_TRACE(queries[q].name);
    const std::size_t missing = offline.events[q].size() - received[q].size();
    followers[q]->waitFor(missing);
    const std::uint64_t last = offline.events[q].empty() ? 0 : std::get<1>(offline.events[q].back());
    if (offline.version_after.back() >= std::max(last, resume_after[q]) + 256) {
      EXPECT_TRUE(followers[q]->waitForSynced(offline.version_after.back() - 255))
          << "a quiet stream says where it stands every 256 versions";
    }
    followers[q]->stop();
    for (const Event& e : followers[q]->transitions()) received[q].push_back(e);
    EXPECT_EQ(received[q], offline.events[q]);
  }

  // A new stream with `inside` starts from what satisfies each query now.
  for (std::size_t q = 0; q < queries.size(); ++q) {
    SCOPED_TRACE(queries[q].name);
    v1::SubscribeRequest r;
    r.set_name(queries[q].name);
    r.set_inside(true);
    std::set<std::pair<std::uint64_t, std::uint64_t>> inside;
    std::uint64_t synced = 0;
    ASSERT_TRUE(c->subscribe(r, [&](const v1::SubscriptionEvent& e) {
                   if (e.kind() == v1::SubscriptionEvent::INSIDE) inside.insert({e.subject().id(), e.reference().id()});
                   if (e.kind() != v1::SubscriptionEvent::SYNCED) return true;
                   synced = e.map_version();
                   return false;
                 }).ok());
    EXPECT_EQ(inside, offline.final_pairs[q]);
    EXPECT_EQ(synced, offline.version_after.back());
    auto got = c->getSubscription(queries[q].name);
    ASSERT_TRUE(got.ok());
    EXPECT_EQ(got->match_count(), offline.final_pairs[q].size());
  }
}

}  // namespace
}  // namespace semmap
