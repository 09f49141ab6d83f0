// semmapd end to end over gRPC on loopback: a real server process, the real
// C++ client. Replaying the bundled sample gives exactly the offline map;
// queries on a synthetic map give the hand-computed answers; watchers see
// every change and resume without gaps; bad frames are answered and the
// stream goes on; several streams and maps work at once.
#include <gmock/gmock.h>
#include <google/protobuf/descriptor.pb.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <thread>

#include "dataset.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpc/reflection/v1alpha/reflection.grpc.pb.h"
#include "remote_replay.h"
#include "semmap/client/client.h"
#include "semmap/core/mapper.h"
#include "server_process.h"
#include "server_test_scenes.h"
#include "synthetic_scene.h"

namespace semmap {
namespace {

namespace ts = test_support;
using test_support::EventCollector;
using test_support::KitchenScene;
using test_support::kShapeToleranceM;
using ::testing::HasSubstr;

const std::string kSample = SEMMAP_SAMPLE_DIR;

std::string logPath(const std::string& name) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const std::filesystem::path dir = std::filesystem::path(SEMMAP_TEST_OUTPUT_DIR) / info->name();
  std::filesystem::create_directories(dir);
  return (dir / name).string();
}

class Server : public ::testing::Test {
 protected:
  void SetUp() override { startServer({}); }

  void startServer(const std::vector<std::string>& args) {
    auto started = ts::ServerProcess::start(SEMMAP_SEMMAPD, args, logPath("semmapd.log"));
    ASSERT_TRUE(started.ok()) << started.status();
    server_ = std::move(*started);
    client_ = std::make_unique<client::Client>(clientOptions(""));
    ASSERT_TRUE(client_->waitForServer(10).ok());
  }

  client::ClientOptions clientOptions(const std::string& map) const {
    client::ClientOptions o;
    o.server = server_->address();
    o.map = map;
    return o;
  }

  // Sends every frame on one stream and returns the replies by sequence.
  std::map<std::uint64_t, v1::IngestReply> ingest(const std::vector<v1::Frame>& frames) const {
    std::unique_ptr<client::IngestStream> stream = client_->ingest();
    std::thread sender([&] {
      for (const v1::Frame& f : frames) EXPECT_TRUE(stream->send(f));
      stream->closeSend();
    });
    std::map<std::uint64_t, v1::IngestReply> replies;
    while (auto reply = stream->receive()) replies[reply->sequence()] = *reply;
    sender.join();
    EXPECT_TRUE(stream->finish().ok());
    return replies;
  }

  std::unique_ptr<ts::ServerProcess> server_;
  std::unique_ptr<client::Client> client_;
};

std::vector<std::uint64_t> idsOf(const google::protobuf::RepeatedPtrField<v1::Object>& objects) {
  std::vector<std::uint64_t> ids;
  for (const v1::Object& o : objects) ids.push_back(o.id());
  return ids;
}

// --- The sample over gRPC equals the offline replay ---

TEST_F(Server, ReplayingTheSampleGivesTheOfflineMapExactly) {
  auto dataset = tools::loadDataset(kSample);
  ASSERT_TRUE(dataset.ok()) << dataset.status();
  auto mapper = Mapper::create(MapperConfig{});
  ASSERT_TRUE(mapper.ok());
  for (std::size_t i = 0; i < dataset->frames.size(); ++i) {
    auto frame = tools::loadFrame(*dataset, i);
    ASSERT_TRUE(frame.ok());
    ASSERT_TRUE(mapper->apply(*frame).ok());
  }

  tools::RemoteReplayOptions options;
  auto summary = tools::replayToServer(*dataset, *client_, options);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_EQ(summary->applied, dataset->frames.size());
  EXPECT_EQ(summary->rejected, 0u);
  EXPECT_EQ(summary->map_version, mapper->mapVersion());

  v1::ObjectFilter everything;
  everything.set_include_tentative(true);
  auto listed = client_->listObjects(everything);
  ASSERT_TRUE(listed.ok()) << listed.status();
  const ObjectMap& offline = mapper->objects();
  ASSERT_EQ(static_cast<std::size_t>(listed->objects_size()), offline.size());
  auto it = offline.objects().begin();
  for (const v1::Object& o : listed->objects()) {
    const MapObject& expected = (it++)->second;
    SCOPED_TRACE("object " + std::to_string(o.id()));
    EXPECT_EQ(o.id(), expected.id.value);
    EXPECT_EQ(o.label(), expected.label);
    EXPECT_EQ(o.version(), expected.version);
    ASSERT_EQ(static_cast<std::size_t>(o.footprint().vertices_size()), expected.shapes.footprint.size());
    for (int v = 0; v < o.footprint().vertices_size(); ++v) {
      EXPECT_NEAR(o.footprint().vertices(v).x(), expected.shapes.footprint[static_cast<std::size_t>(v)].x, 1e-9);
      EXPECT_NEAR(o.footprint().vertices(v).y(), expected.shapes.footprint[static_cast<std::size_t>(v)].y, 1e-9);
    }
    EXPECT_NEAR(o.likelihood().value(), expected.likelihood, 1e-12);
    EXPECT_EQ(o.likelihood().hits(), static_cast<std::uint32_t>(expected.existence.hits()));
    EXPECT_EQ(o.likelihood().misses(), static_cast<std::uint32_t>(expected.existence.misses()));
    EXPECT_NEAR(o.z_range().max_m(), expected.shapes.z_max_m, 1e-9);
  }

  auto exported = client_->exportMap("");
  ASSERT_TRUE(exported.ok());
  EXPECT_THAT(exported->geojson(), HasSubstr("\"FeatureCollection\""));
  auto info = client_->getMap("default");
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->frames_applied(), dataset->frames.size());
  EXPECT_EQ(info->object_count(), offline.size());
}

// --- Queries on a synthetic map with known answers ---


// The id of the only object with this label, 0 if none or several.
std::uint64_t onlyId(const v1::ListObjectsResponse& all, const std::string& label, double near_x, double near_y) {
  std::uint64_t id = 0;
  int count = 0;
  for (const v1::Object& o : all.objects()) {
    if (o.label() == label && std::hypot(o.centroid_2d().x() - near_x, o.centroid_2d().y() - near_y) < 0.15) {
      id = o.id();
      ++count;
    }
  }
  return count == 1 ? id : 0;
}

TEST_F(Server, SpatialQueriesOnASyntheticKitchenGiveTheHandComputedAnswers) {
  const KitchenScene k;
  const auto replies = ingest(k.frames(12, "", "robot-a", 1));
  ASSERT_EQ(replies.size(), 12u);
  for (const auto& [seq, r] : replies) ASSERT_EQ(r.status().code(), v1::FrameStatus::OK) << r.status().message();

  auto all = client_->listObjects();
  ASSERT_TRUE(all.ok());
  const std::uint64_t table = onlyId(*all, "Table", 1.9, 0.5), mug_table = onlyId(*all, "Mug", 1.65, 0.45),
                      coffee = onlyId(*all, "Coffeemaker", 2.2, 0.6), mug_floor = onlyId(*all, "Mug", 1.4, -0.55),
                      chair = onlyId(*all, "Chair", 2.4, -0.7);
  ASSERT_TRUE(table && mug_table && coffee && mug_floor && chair) << all->DebugString();
  EXPECT_EQ(all->objects_size(), 5);

  // Label with synonyms: "cup" finds both mugs.
  auto cups = client_->listObjects(client::labelFilter({"cup"}));
  ASSERT_TRUE(cups.ok());
  EXPECT_THAT(idsOf(cups->objects()), ::testing::UnorderedElementsAre(mug_table, mug_floor));

  // Region: the table's box holds the table, its mug and the coffeemaker.
  v1::ObjectFilter region;
  region.mutable_region()->mutable_box()->mutable_min()->set_x(1.3);
  region.mutable_region()->mutable_box()->mutable_min()->set_y(0.1);
  region.mutable_region()->mutable_box()->mutable_max()->set_x(2.5);
  region.mutable_region()->mutable_box()->mutable_max()->set_y(0.9);
  auto in_box = client_->listObjects(region);
  ASSERT_TRUE(in_box.ok());
  EXPECT_THAT(idsOf(in_box->objects()), ::testing::UnorderedElementsAre(table, mug_table, coffee));
  v1::ObjectFilter circle;
  circle.mutable_region()->mutable_circle()->mutable_center()->set_x(1.4);
  circle.mutable_region()->mutable_circle()->mutable_center()->set_y(-0.55);
  circle.mutable_region()->mutable_circle()->set_radius_m(0.3);
  auto in_circle = client_->listObjects(circle);
  ASSERT_TRUE(in_circle.ok());
  EXPECT_THAT(idsOf(in_circle->objects()), ::testing::ElementsAre(mug_floor));

  // Near: only the table's mug is within 0.5 m of the coffeemaker; the gap
  // between their footprints is 0.34 m in x (0.43 m centre to centre).
  auto near = client_->near(client::labelFilter({"cup"}), client::labelFilter({"coffee machine"}), 0.5);
  ASSERT_TRUE(near.ok()) << near.status();
  ASSERT_EQ(near->pairs_size(), 1);
  EXPECT_EQ(near->pairs(0).subject().id(), mug_table);
  EXPECT_EQ(near->pairs(0).reference().id(), coffee);
  EXPECT_NEAR(near->pairs(0).distance_m(), 2.09 - 1.71, kShapeToleranceM);
  auto near_far = client_->near(client::labelFilter({"cup"}), client::labelFilter({"coffee machine"}), 1.5);
  ASSERT_TRUE(near_far.ok());
  ASSERT_EQ(near_far->pairs_size(), 2);
  EXPECT_EQ(near_far->pairs(1).subject().id(), mug_floor) << "pairs ascend by distance";

  // On: the table carries its mug and the coffeemaker (by label or by id).
  v1::ObjectFilter table_by_id;
  table_by_id.add_ids(table);
  auto on_table = client_->on({}, table_by_id);
  ASSERT_TRUE(on_table.ok()) << on_table.status();
  std::vector<std::uint64_t> on_ids;
  for (const v1::ObjectPair& p : on_table->pairs()) on_ids.push_back(p.subject().id());
  EXPECT_THAT(on_ids, ::testing::UnorderedElementsAre(mug_table, coffee));
  auto mugs_on_tables = client_->on(client::labelFilter({"Mug"}), client::labelFilter({"Table"}));
  ASSERT_TRUE(mugs_on_tables.ok());
  ASSERT_EQ(mugs_on_tables->pairs_size(), 1);
  EXPECT_EQ(mugs_on_tables->pairs(0).subject().id(), mug_table);

  // Nearest: from (2.4, -2.0) the chair is nearest (its footprint edge is
  // 1.3 - 0.225 m away), then the floor mug.
  auto nearest = client_->nearest(2.4, -2.0, 2);
  ASSERT_TRUE(nearest.ok());
  ASSERT_EQ(nearest->neighbours_size(), 2);
  EXPECT_EQ(nearest->neighbours(0).object().id(), chair);
  EXPECT_NEAR(nearest->neighbours(0).distance_m(), 1.3 - 0.225, kShapeToleranceM);
  EXPECT_EQ(nearest->neighbours(1).object().id(), mug_floor);
  auto nearest_chair = client_->nearest(0.0, 0.0, 3, client::labelFilter({"chair"}));
  ASSERT_TRUE(nearest_chair.ok());
  ASSERT_EQ(nearest_chair->neighbours_size(), 1) << "k caps, the filter selects";

  // Get one object with the representations asked for.
  auto with_cloud = client_->getObject(chair, {v1::REPRESENTATION_POINT_CLOUD, v1::REPRESENTATION_LIKELIHOOD});
  ASSERT_TRUE(with_cloud.ok());
  EXPECT_GT(with_cloud->cloud().point_count(), 50u);
  EXPECT_EQ(with_cloud->cloud().xyz_f32().size(), 12u * with_cloud->cloud().point_count());
  EXPECT_FALSE(with_cloud->has_footprint());
  EXPECT_EQ(with_cloud->likelihood().hits(), 12u);
  EXPECT_EQ(with_cloud->likelihood().window_size(), 12);
}

// --- Errors ---

TEST_F(Server, ErrorsCarryTheRightCodeAndAMessageThatNamesTheProblem) {
  client::Client other = client::Client(clientOptions("no-such-map"));
  auto unknown_map = other.listObjects();
  EXPECT_EQ(unknown_map.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(unknown_map.status().message(), HasSubstr("map 'no-such-map' does not exist (maps: default)"));

  auto unknown_object = client_->getObject(12345);
  EXPECT_EQ(unknown_object.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(unknown_object.status().message(), HasSubstr("object 12345"));

  v1::ObjectFilter bad;
  bad.set_min_likelihood(1.5);
  auto bad_filter = client_->listObjects(bad);
  EXPECT_EQ(bad_filter.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(bad_filter.status().message(), HasSubstr("min_likelihood"));

  v1::ObjectFilter empty_polygon;
  empty_polygon.mutable_region()->mutable_polygon();
  EXPECT_EQ(client_->listObjects(empty_polygon).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(client_->nearest(0, 0, 0).status().code(), StatusCode::kInvalidArgument);
  auto negative = client_->near({}, {}, -1.0);
  EXPECT_EQ(negative.status().code(), StatusCode::kInvalidArgument);

  EXPECT_EQ(client_->createMap("default").status().code(), StatusCode::kAlreadyExists);
  auto bad_name = client_->createMap("no spaces/or slashes");
  EXPECT_EQ(bad_name.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(bad_name.status().message(), HasSubstr("letters, digits"));
  EXPECT_EQ(client_->deleteMap("never-created").code(), StatusCode::kNotFound);
  const Status unnamed = client_->deleteMap("");
  EXPECT_EQ(unnamed.code(), StatusCode::kInvalidArgument) << "an empty name must not delete the default map";
  EXPECT_THAT(unnamed.message(), HasSubstr("name"));
  EXPECT_TRUE(client_->getMap("default").ok());
  for (const char* unreachable : {".", ".."}) {
    const auto dots = client_->createMap(unreachable);
    EXPECT_EQ(dots.status().code(), StatusCode::kInvalidArgument) << unreachable;
    EXPECT_THAT(dots.status().message(), HasSubstr("'.' and '..'")) << unreachable;
  }

  v1::WatchRequest future;
  future.set_after_map_version(99);
  Status watched = client_->watch(future, [](const v1::ChangeEvent&) { return true; });
  EXPECT_EQ(watched.code(), StatusCode::kOutOfRange);
  EXPECT_THAT(watched.message(), HasSubstr("in the future"));
}

TEST_F(Server, ABadFrameGetsInvalidArgumentAndTheStreamGoesOn) {
  const KitchenScene k;
  std::vector<v1::Frame> frames = k.frames(3, "", "robot-a", 1);
  v1::Frame wrong_size = frames[1];
  wrong_size.mutable_depth()->set_uint16_mm(std::string(1000, '\0'));
  v1::Frame bad_png = frames[1];
  bad_png.set_sequence(100);
  bad_png.mutable_depth()->set_png_uint16_mm("not a png");
  v1::Frame bad_pose = frames[1];
  bad_pose.set_sequence(101);
  bad_pose.set_t_map_camera(0, std::nan(""));
  const auto replies = ingest({frames[0], wrong_size, bad_png, bad_pose, frames[2]});

  ASSERT_EQ(replies.size(), 5u);
  EXPECT_EQ(replies.at(1).status().code(), v1::FrameStatus::OK);
  EXPECT_EQ(replies.at(2).status().code(), v1::FrameStatus::INVALID_ARGUMENT);
  EXPECT_THAT(replies.at(2).status().message(),
              HasSubstr("frame 2: depth.uint16_mm has 1000 bytes but intrinsics 320x240 need 153600"));
  EXPECT_EQ(replies.at(100).status().code(), v1::FrameStatus::INVALID_ARGUMENT);
  EXPECT_THAT(replies.at(100).status().message(), HasSubstr("png_uint16_mm is not a PNG"));
  EXPECT_EQ(replies.at(101).status().code(), v1::FrameStatus::INVALID_ARGUMENT);
  EXPECT_EQ(replies.at(3).status().code(), v1::FrameStatus::OK) << "the next good frame is applied";
  EXPECT_GT(replies.at(3).changes().updated_size(), 0);

  auto info = client_->getMap("");
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->frames_applied(), 2u);
  EXPECT_GE(info->frames_rejected(), 0u);
  auto objects = client_->listObjects();
  ASSERT_TRUE(objects.ok());
  for (const v1::Object& o : objects->objects()) EXPECT_LE(o.likelihood().hits(), 2u);
}

// With server.create_maps_on_ingest = false a frame for a map that does not
// exist (a typo) is NOT_FOUND instead of starting a new map; server.max_maps
// bounds the maps (and writer threads) that frames or clients can create.
TEST_F(Server, UnknownMapsAndTooManyMapsAreRefusedWhenConfigured) {
  startServer({"--server.create_maps_on_ingest=false", "--server.max_maps=2"});
  const KitchenScene k;
  std::vector<v1::Frame> frames = k.frames(2, "", "robot-a", 1);
  frames[1].set_map("kitchn");
  const auto replies = ingest(frames);
  ASSERT_EQ(replies.size(), 2u);
  EXPECT_EQ(replies.at(1).status().code(), v1::FrameStatus::OK);
  EXPECT_EQ(replies.at(2).status().code(), v1::FrameStatus::NOT_FOUND);
  EXPECT_THAT(replies.at(2).status().message(), HasSubstr("map 'kitchn' does not exist (maps: default)"));
  ASSERT_TRUE(client_->createMap("kitchen").ok());
  const auto third = client_->createMap("attic");
  EXPECT_EQ(third.status().code(), StatusCode::kResourceExhausted);
  EXPECT_THAT(third.status().message(), HasSubstr("server.max_maps"));
  auto maps = client_->listMaps();
  ASSERT_TRUE(maps.ok());
  EXPECT_EQ(maps->maps_size(), 2);
}

// A message semmapd cannot parse (here a label that is not UTF-8, which
// proto3 refuses) gets a reply saying so, and the stream goes on: gRPC itself
// would drop it and end the stream as if the client had closed it.
TEST_F(Server, AnUndecodableMessageIsAnsweredAndTheStreamGoesOn) {
  const KitchenScene k;
  std::vector<v1::Frame> frames = k.frames(3, "", "robot-a", 1);
  frames[0].set_t_map_camera(0, std::nan(""));  // decoded, then refused
  frames[1].mutable_detections(0)->set_label("Mug\xff\xfe");
  auto stub = v1::IngestService::NewStub(grpc::CreateChannel(server_->address(), grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  auto stream = stub->Ingest(&context);
  for (const v1::Frame& f : frames) {
    v1::IngestRequest request;
    *request.mutable_frame() = f;
    ASSERT_TRUE(stream->Write(request));
  }
  stream->WritesDone();
  std::vector<v1::IngestReply> replies;
  for (v1::IngestReply r; stream->Read(&r);) replies.push_back(r);
  const grpc::Status ended = stream->Finish();
  EXPECT_TRUE(ended.ok()) << ended.error_message();
  ASSERT_EQ(replies.size(), 3u) << "one reply per message";
  std::map<std::uint64_t, v1::IngestReply> by_sequence;
  for (const v1::IngestReply& r : replies) by_sequence[r.sequence()] = r;
  EXPECT_EQ(by_sequence.at(1).status().code(), v1::FrameStatus::INVALID_ARGUMENT);
  EXPECT_EQ(by_sequence.at(0).status().code(), v1::FrameStatus::INVALID_ARGUMENT) << "sequence unknown: not decoded";
  EXPECT_THAT(by_sequence.at(0).status().message(), HasSubstr("message 2 of this stream is not an IngestRequest"));
  EXPECT_THAT(by_sequence.at(0).status().message(), HasSubstr("UTF-8"));
  EXPECT_EQ(by_sequence.at(3).status().code(), v1::FrameStatus::OK) << "the frame after it is applied";
}

// A client that sends frames and never reads the replies (nor grants HTTP/2
// window for them) must not make semmapd queue replies without bound: the
// stream stops being read once a bounded number are unsent, and frames stop
// being applied until the client reads again.
TEST_F(Server, AClientThatReadsNoRepliesIsNoLongerRead) {
  v1::Frame tiny;  // 8x8 pixels without depth: applied in microseconds
  tiny.set_robot_id("robot-mute");
  tiny.mutable_intrinsics()->set_width(8);
  tiny.mutable_intrinsics()->set_height(8);
  tiny.mutable_intrinsics()->set_fx(8.0);
  tiny.mutable_intrinsics()->set_fy(8.0);
  tiny.mutable_intrinsics()->set_cx(4.0);
  tiny.mutable_intrinsics()->set_cy(4.0);
  for (int i = 0; i < 16; ++i) tiny.add_t_map_camera(i % 5 == 0 ? 1.0 : 0.0);
  tiny.mutable_depth()->set_uint16_mm(std::string(8 * 8 * 2, '\0'));
  // The client announces a small window and no bandwidth probing, so that
  // its transport holds few replies it has not read.
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 16 * 1024);
  auto stub = v1::IngestService::NewStub(
      grpc::CreateCustomChannel(server_->address(), grpc::InsecureChannelCredentials(), args));
  grpc::ClientContext context;
  auto stream = stub->Ingest(&context);
  constexpr std::uint64_t kFrames = 20000;
  std::atomic<std::uint64_t> written{0};
  std::thread writer([&] {
    v1::IngestRequest request;
    *request.mutable_frame() = tiny;
    for (std::uint64_t n = 1; n <= kFrames; ++n) {
      request.mutable_frame()->set_sequence(n);
      if (!stream->Write(request)) return;
      written = n;
    }
  });
  // Until the applied count stands still for a second (or all are applied).
  std::uint64_t applied = 0;
  for (int still = 0, rounds = 0; still < 5 && applied < kFrames && rounds < 600; ++rounds) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    auto info = client_->getMap("");
    ASSERT_TRUE(info.ok()) << info.status();
    still = info->frames_applied() == applied ? still + 1 : 0;
    applied = info->frames_applied();
  }
  std::printf("%llu frames applied, %llu written, no reply read\n", static_cast<unsigned long long>(applied),
              static_cast<unsigned long long>(written.load()));
  EXPECT_LT(applied, kFrames / 4) << written << " frames written without a reply read";
  EXPECT_GT(applied, 0u);
  // Once the client reads, the stream is read again: every frame is applied.
  std::uint64_t replies = 0;
  std::thread closer([&] {
    writer.join();
    stream->WritesDone();
  });
  for (v1::IngestReply r; stream->Read(&r);) replies += r.status().code() == v1::FrameStatus::OK ? 1 : 0;
  closer.join();
  EXPECT_TRUE(stream->Finish().ok());
  EXPECT_EQ(replies, kFrames);
  auto info = client_->getMap("");
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->frames_applied(), kFrames);
}

// A refused frame for a map that does not exist yet creates nothing: no
// map, none in the database, none counted against server.max_maps.
TEST_F(Server, ARefusedFrameCreatesNoMap) {
  startServer({"--server.max_maps=2"});
  const KitchenScene k;
  std::vector<v1::Frame> frames = k.frames(3, "", "robot-a", 1);
  frames[0].set_map("attic");
  frames[0].set_t_map_camera(0, std::nan(""));
  frames[1].set_map("cellar");
  frames[1].set_timestamp_s(std::nan(""));
  frames[2].set_map("garage");
  const auto replies = ingest(frames);
  ASSERT_EQ(replies.size(), 3u);
  EXPECT_EQ(replies.at(1).status().code(), v1::FrameStatus::INVALID_ARGUMENT);
  EXPECT_THAT(replies.at(1).status().message(), HasSubstr("T_map_camera contains NaN"));
  EXPECT_EQ(replies.at(2).status().code(), v1::FrameStatus::INVALID_ARGUMENT);
  EXPECT_THAT(replies.at(2).status().message(), HasSubstr("timestamp_s"));
  EXPECT_EQ(replies.at(3).status().code(), v1::FrameStatus::OK) << "the refused frames took no place of max_maps";
  auto maps = client_->listMaps();
  ASSERT_TRUE(maps.ok());
  std::vector<std::string> names;
  for (const v1::MapInfo& m : maps->maps()) names.push_back(m.name());
  EXPECT_THAT(names, ::testing::ElementsAre("default", "garage"));
}

// Every kind of bad frame is refused with INVALID_ARGUMENT naming the field,
// a stream cut off halfway does no harm, and afterwards the map is exactly
// what the good frames made it.
TEST_F(Server, BadInputOfEveryKindIsRefusedAndTheMapStaysAsItWas) {
  const KitchenScene k;
  ASSERT_EQ(ingest(k.frames(3, "", "robot-a", 1)).size(), 3u);
  const auto dump = [&] {
    auto objects = client_->listObjects();
    EXPECT_TRUE(objects.ok()) << objects.status();
    return objects.ok() ? objects->SerializeAsString() : std::string();
  };
  const std::string before = dump();

  const v1::Frame good = k.frames(1, "", "robot-a", 100).front();
  std::vector<std::pair<std::string, v1::Frame>> bad;  // what the message must name, the frame
  const auto variant = [&](const std::string& names, auto&& change) {
    v1::Frame f = good;
    f.set_sequence(200 + bad.size());
    change(f);
    bad.emplace_back(names, std::move(f));
  };
  variant("T_map_camera contains NaN or inf",
          [](v1::Frame& f) { f.set_t_map_camera(3, std::numeric_limits<double>::infinity()); });
  variant("rotation is not rigid", [](v1::Frame& f) { f.set_t_map_camera(0, 2.0); });
  variant("timestamp_s must be finite", [](v1::Frame& f) { f.set_timestamp_s(std::nan("")); });
  variant("timestamp_s must be finite",
          [](v1::Frame& f) { f.set_timestamp_s(-std::numeric_limits<double>::infinity()); });
  variant("last row must be [0 0 0 1]", [](v1::Frame& f) { f.set_t_map_camera(12, 1.0); });
  variant("t_map_camera", [](v1::Frame& f) { f.mutable_t_map_camera()->RemoveLast(); });
  variant("fx, fy must be finite and > 0", [](v1::Frame& f) { f.mutable_intrinsics()->set_fx(std::nan("")); });
  variant("intrinsics.width and height must be", [](v1::Frame& f) { f.mutable_intrinsics()->set_width(0); });
  variant("score must be in [0, 1]", [](v1::Frame& f) { f.mutable_detections(0)->set_score(1.5); });
  variant("box has NaN or inf",
          [](v1::Frame& f) { f.mutable_detections(0)->mutable_box()->set_u_max(std::nan("")); });
  variant("is outside the 320x240 image", [](v1::Frame& f) { f.mutable_detections(0)->mutable_box()->set_u_max(5000); });
  variant("box min exceeds max", [](v1::Frame& f) { f.mutable_detections(0)->mutable_box()->set_u_min(300); });
  variant("label is empty", [](v1::Frame& f) { f.mutable_detections(0)->set_label(""); });
  variant("label is longer than", [](v1::Frame& f) { f.mutable_detections(0)->set_label(std::string(5000, 'x')); });
  variant("mask has", [](v1::Frame& f) { f.mutable_detections(0)->set_mask("tiny"); });
  variant("detections", [](v1::Frame& f) {
    for (int i = 0; i < 5000; ++i) *f.add_detections() = f.detections(0);
  });
  variant("png_uint16_mm is not a PNG", [](v1::Frame& f) { f.mutable_depth()->set_png_uint16_mm("\x89PNG garbage"); });
  variant("depth", [](v1::Frame& f) { f.clear_depth(); });
  variant("robot_id is longer than", [](v1::Frame& f) { f.set_robot_id(std::string(500, 'r')); });
  variant("map name", [](v1::Frame& f) { f.set_map("no spaces/or slashes"); });

  const auto replies = ingest([&] {
    std::vector<v1::Frame> frames;
    for (const auto& [names, f] : bad) frames.push_back(f);
    return frames;
  }());
  ASSERT_EQ(replies.size(), bad.size());
  for (const auto& [names, f] : bad) {
    const v1::IngestReply& r = replies.at(f.sequence());
    EXPECT_EQ(r.status().code(), v1::FrameStatus::INVALID_ARGUMENT) << names << ": " << r.status().message();
    EXPECT_THAT(r.status().message(), HasSubstr(names)) << "frame " << f.sequence();
    // Refused by the map's writer: the map's version, which it did not
    // change; refused before any map (a bad map name): none.
    EXPECT_EQ(r.map_version(), names == "map name" ? 0u : 3u) << names;
  }

  // A stream that is cut off halfway: the client goes away without closing.
  {
    grpc::ClientContext context;
    auto stub = v1::IngestService::NewStub(grpc::CreateChannel(server_->address(), grpc::InsecureChannelCredentials()));
    auto stream = stub->Ingest(&context);
    v1::IngestRequest request;
    *request.mutable_frame() = bad.front().second;
    ASSERT_TRUE(stream->Write(request));
    context.TryCancel();
  }

  EXPECT_EQ(dump(), before) << "no bad frame changed the map";
  auto info = client_->getMap("");
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->frames_applied(), 3u);
  EXPECT_GE(info->frames_rejected(), bad.size() - 1) << "each refused frame of this map is counted";
  ASSERT_EQ(ingest({good}).at(100).status().code(), v1::FrameStatus::OK) << "and the server goes on";
}

// --- Watch ---


TEST_F(Server, AWatcherSeesEveryCreateAndRemoveAndResumesWithoutGaps) {
  ASSERT_TRUE(client_->createMap("watched").ok());
  client::Client watched(clientOptions("watched"));
  v1::WatchRequest from_start;
  from_start.set_after_map_version(0);
  from_start.mutable_filter()->set_include_tentative(true);  // every change the replies name
  EventCollector collector(watched, from_start);

  auto dataset = tools::loadDataset(kSample);
  ASSERT_TRUE(dataset.ok());
  std::set<std::uint64_t> created, removed;
  std::size_t changes = 0;
  tools::RemoteReplayOptions options;
  options.map = "watched";
  options.on_reply = [&](std::size_t, std::size_t, const v1::IngestReply& r) {
    for (const auto& c : r.changes().created()) created.insert(c.id());
    for (const auto& c : r.changes().removed()) removed.insert(c.id());
    changes += static_cast<std::size_t>(r.changes().created_size() + r.changes().updated_size() +
                                        r.changes().removed_size());
  };
  auto summary = tools::replayToServer(*dataset, watched, options);
  ASSERT_TRUE(summary.ok()) << summary.status();
  ASSERT_FALSE(removed.empty()) << "the sample deletes some objects; the test needs removals";
  const std::vector<v1::ChangeEvent> events = collector.stopAfter(changes);
  ASSERT_EQ(events.size(), changes) << "one event per change in the ingest replies";

  std::set<std::uint64_t> seen_created, seen_removed;
  std::uint64_t last_version = 0;
  for (const v1::ChangeEvent& e : events) {
    EXPECT_GE(e.map_version(), last_version) << "events arrive in map-version order";
    last_version = e.map_version();
    if (e.kind() == v1::ChangeEvent::CREATED) seen_created.insert(e.object_id());
    if (e.kind() == v1::ChangeEvent::REMOVED) seen_removed.insert(e.object_id());
    EXPECT_EQ(e.object().id(), e.object_id());
    EXPECT_EQ(e.robot_id(), "replay");
  }
  EXPECT_EQ(last_version, summary->map_version);
  EXPECT_EQ(seen_created, created);
  EXPECT_EQ(seen_removed, removed);

  // Resume after a version in the middle: exactly the later events.
  const std::uint64_t resume_after = last_version / 2;
  std::vector<std::pair<std::uint64_t, std::uint64_t>> expected, got;
  for (const auto& e : events) {
    if (e.map_version() > resume_after) expected.emplace_back(e.map_version(), e.object_id());
  }
  v1::WatchRequest resume = from_start;
  resume.set_after_map_version(resume_after);
  EventCollector resumed(watched, resume);
  for (const auto& e : resumed.stopAfter(expected.size())) got.emplace_back(e.map_version(), e.object_id());
  ASSERT_FALSE(expected.empty());
  EXPECT_EQ(got, expected);
}

// Without include_tentative a watcher follows the confirmed map: its events,
// applied in order, build exactly what ListObjects returns, and a ghost that
// was never confirmed sends nothing.
TEST_F(Server, AWatchOfTheConfirmedMapBuildsWhatListObjectsReturns) {
  ASSERT_TRUE(client_->createMap("confirmed").ok());
  client::Client watched(clientOptions("confirmed"));
  auto dataset = tools::loadDataset(kSample);
  ASSERT_TRUE(dataset.ok());
  tools::RemoteReplayOptions options;
  options.map = "confirmed";
  ASSERT_TRUE(tools::replayToServer(*dataset, watched, options).ok());

  v1::WatchRequest every;
  every.set_after_map_version(0);
  every.mutable_filter()->set_include_tentative(true);
  const auto history = watched.changesAfterVersion(0, every.filter());
  ASSERT_TRUE(history.ok()) << history.status();
  std::set<std::uint64_t> ever_confirmed, ever_created;
  std::size_t confirmed_events = 0;
  for (const v1::ChangeEvent& e : history->events()) {
    ever_created.insert(e.object_id());
    if (e.object().confirmed()) ever_confirmed.insert(e.object_id());
    confirmed_events += e.object().confirmed() ? 1 : 0;
  }
  ASSERT_LT(ever_confirmed.size(), ever_created.size()) << "the sample has ghosts that are never confirmed";

  v1::WatchRequest confirmed_only;
  confirmed_only.set_after_map_version(0);
  std::map<std::uint64_t, v1::Object> shown;
  for (const v1::ChangeEvent& e : EventCollector(watched, confirmed_only).stopAfter(confirmed_events)) {
    EXPECT_TRUE(e.object().confirmed()) << e.ShortDebugString();
    EXPECT_EQ(e.kind() == v1::ChangeEvent::CREATED, e.confirms()) << "created when confirmed: " << e.ShortDebugString();
    EXPECT_EQ(shown.count(e.object_id()), e.kind() == v1::ChangeEvent::CREATED ? 0u : 1u)
        << "created first, then updated or removed: " << e.ShortDebugString();
    if (e.kind() == v1::ChangeEvent::REMOVED) {
      shown.erase(e.object_id());
    } else {
      shown[e.object_id()] = e.object();
    }
  }
  const auto objects = watched.listObjects(v1::ObjectFilter{});
  ASSERT_TRUE(objects.ok()) << objects.status();
  std::set<std::uint64_t> listed, built;
  for (const v1::Object& o : objects->objects()) listed.insert(o.id());
  for (const auto& [id, o] : shown) built.insert(id);
  EXPECT_EQ(built, listed);
}

// A watcher of a map with nothing new gets the stream's headers at once, so
// that a client knows its watch is established before the first event.
TEST_F(Server, AWatchOnAnIdleMapIsEstablishedBeforeAnyEvent) {
  ASSERT_TRUE(client_->createMap("idle").ok());
  auto stub = v1::QueryService::NewStub(grpc::CreateChannel(server_->address(), grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  // Far beyond any slow machine: without headers the wait would end only here.
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
  v1::WatchRequest request;
  request.set_map("idle");
  auto reader = stub->Watch(&context, request);
  reader->WaitForInitialMetadata();
  context.TryCancel();
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::CANCELLED)
      << "the headers came before the deadline, and no event";
}

TEST_F(Server, AWatchFilterSelectsEventsByLabel) {
  const KitchenScene k;
  std::size_t changes = 0;
  for (const auto& [seq, r] : ingest(k.frames(3, "", "robot-a", 1))) {
    changes += static_cast<std::size_t>(r.changes().created_size() + r.changes().updated_size() +
                                        r.changes().removed_size());
  }
  v1::WatchRequest everything;
  everything.set_after_map_version(0);
  everything.mutable_filter()->set_include_tentative(true);
  const std::vector<v1::ChangeEvent> all = EventCollector(*client_, everything).stopAfter(changes);
  ASSERT_EQ(all.size(), changes);
  std::vector<std::uint64_t> expected;
  std::set<std::uint64_t> created;
  for (const auto& e : all) {
    if (e.object().label() != "Mug") continue;
    expected.push_back(e.object_id());
    if (e.kind() == v1::ChangeEvent::CREATED) created.insert(e.object_id());
  }
  EXPECT_EQ(created.size(), 2u);

  v1::WatchRequest cups = everything;
  cups.mutable_filter()->add_labels("cup");
  std::vector<std::uint64_t> got;
  for (const auto& e : EventCollector(*client_, cups).stopAfter(expected.size())) got.push_back(e.object_id());
  EXPECT_EQ(got, expected);
}

// --- Concurrency ---

TEST_F(Server, TwoRobotsStreamIntoOneMapAndTwoMapsProgressInParallel) {
  const KitchenScene k;
  // Two robots, one map: every frame is applied once, objects stay single.
  std::map<std::uint64_t, v1::IngestReply> a, b;
  std::thread robot_a([&] { a = ingest(k.frames(8, "shared", "robot-a", 1)); });
  std::thread robot_b([&] { b = ingest(k.frames(8, "shared", "robot-b", 101)); });
  robot_a.join();
  robot_b.join();
  ASSERT_EQ(a.size(), 8u);
  ASSERT_EQ(b.size(), 8u);
  std::set<std::uint64_t> versions;
  for (const auto* replies : {&a, &b}) {
    for (const auto& [seq, r] : *replies) {
      EXPECT_EQ(r.status().code(), v1::FrameStatus::OK) << r.status().message();
      EXPECT_EQ(r.map(), "shared");
      versions.insert(r.map_version());
    }
  }
  EXPECT_EQ(versions.size(), 16u) << "each frame changed the map once, one after the other";
  client::Client shared(clientOptions("shared"));
  auto objects = shared.listObjects();
  ASSERT_TRUE(objects.ok());
  EXPECT_EQ(objects->objects_size(), 5);
  for (const v1::Object& o : objects->objects()) EXPECT_EQ(o.likelihood().hits(), 16u) << o.label();

  // Two maps at once, the same frames: the same objects in each.
  std::thread map_1([&] { ingest(k.frames(6, "left", "robot-a", 1)); });
  std::thread map_2([&] { ingest(k.frames(6, "right", "robot-b", 1)); });
  map_1.join();
  map_2.join();
  auto left = client::Client(clientOptions("left")).listObjects();
  auto right = client::Client(clientOptions("right")).listObjects();
  ASSERT_TRUE(left.ok() && right.ok());
  ASSERT_EQ(left->objects_size(), 5);
  ASSERT_EQ(right->objects_size(), left->objects_size());
  for (int i = 0; i < left->objects_size(); ++i) {
    EXPECT_EQ(left->objects(i).id(), right->objects(i).id());
    EXPECT_EQ(left->objects(i).footprint().SerializeAsString(), right->objects(i).footprint().SerializeAsString());
  }
  auto maps = client_->listMaps();
  ASSERT_TRUE(maps.ok());
  std::vector<std::string> names;
  for (const auto& m : maps->maps()) names.push_back(m.name());
  EXPECT_EQ(names, (std::vector<std::string>{"default", "left", "right", "shared"}));

  ASSERT_TRUE(client_->deleteMap("left").ok());
  EXPECT_EQ(client::Client(clientOptions("left")).listObjects().status().code(), StatusCode::kNotFound);
}

// --- Several robots, one map ---

std::map<std::string, v1::RobotSighting> sightingsOf(const v1::Object& o) {
  std::map<std::string, v1::RobotSighting> out;
  for (const v1::RobotSighting& r : o.seen_by()) out[r.robot_id()] = r;
  return out;
}

TEST_F(Server, EveryObjectKnowsWhichRobotsSawItAndTheMapCountsEachRobotsFrames) {
  const KitchenScene k;
  std::thread robot_a([&] { ingest(k.frames(6, "shared", "robot-a", 1)); });
  std::thread robot_b([&] { ingest(k.frames(6, "shared", "robot-b", 101)); });
  robot_a.join();
  robot_b.join();
  v1::Frame broken = k.frames(1, "shared", "robot-c", 7).front();
  broken.mutable_depth()->set_uint16_mm("short");
  ASSERT_EQ(ingest({broken}).at(7).status().code(), v1::FrameStatus::INVALID_ARGUMENT);

  client::Client shared(clientOptions("shared"));
  auto objects = shared.listObjects();
  ASSERT_TRUE(objects.ok());
  ASSERT_EQ(objects->objects_size(), 5);
  for (const v1::Object& o : objects->objects()) {
    const auto seen = sightingsOf(o);
    ASSERT_EQ(seen.size(), 2u) << o.label();
    EXPECT_GE(seen.at("robot-a").observations(), 6u) << "each of its frames saw it";
    EXPECT_DOUBLE_EQ(seen.at("robot-a").first_seen_s(), 0.1);
    EXPECT_DOUBLE_EQ(seen.at("robot-a").last_seen_s(), 0.6);
    EXPECT_GE(seen.at("robot-b").observations(), 6u) << "each of its frames saw it";
    EXPECT_DOUBLE_EQ(seen.at("robot-b").first_seen_s(), 10.1);
    EXPECT_DOUBLE_EQ(seen.at("robot-b").last_seen_s(), 10.6);
    EXPECT_DOUBLE_EQ(o.last_seen_s(), 10.6) << "last seen by anyone";
  }
  v1::ObjectFilter by_a;
  by_a.set_seen_by("robot-a");
  EXPECT_EQ(shared.listObjects(by_a)->objects_size(), 5);
  v1::ObjectFilter by_c;
  by_c.set_seen_by("robot-c");
  EXPECT_EQ(shared.listObjects(by_c)->objects_size(), 0) << "robot-c's only frame was rejected";

  // Per-robot statistics, also after a restart on the same database.
  const auto check_robots = [&](const client::Client& c) {
    auto info = c.getMap("shared");
    ASSERT_TRUE(info.ok()) << info.status();
    ASSERT_EQ(info->robots_size(), 3);
    const v1::RobotStats &a = info->robots(0), &b = info->robots(1), &robot_c = info->robots(2);
    EXPECT_EQ(a.robot_id(), "robot-a");
    EXPECT_EQ(a.frames_applied(), 6u);
    EXPECT_EQ(a.frames_rejected(), 0u);
    EXPECT_DOUBLE_EQ(a.last_frame_timestamp_s(), 0.6);
    EXPECT_GT(a.last_frame_unix_s(), 1.6e9);
    EXPECT_FALSE(a.has_lag_s()) << "frames stamped from 0 are not Unix time: no lag";
    EXPECT_EQ(b.robot_id(), "robot-b");
    EXPECT_EQ(b.frames_applied(), 6u);
    EXPECT_DOUBLE_EQ(b.last_frame_timestamp_s(), 10.6);
    EXPECT_EQ(robot_c.robot_id(), "robot-c");
    EXPECT_EQ(robot_c.frames_applied(), 0u);
    EXPECT_EQ(robot_c.frames_rejected(), 1u);
  };
  check_robots(*client_);
  const std::string db = logPath("semmapd.log") + ".db";  // where ServerProcess put the fresh database
  server_.reset();
  startServer({"--db", db});
  check_robots(*client_);
}

TEST_F(Server, ARobotsLagIsShownOnlyForFramesStampedWithUnixTime) {
  const KitchenScene k;
  const double now = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  v1::Frame live = k.frames(1, "lag", "live", 1).front();
  live.set_timestamp_s(now - 0.25);
  v1::Frame replayed = k.frames(1, "lag", "replayed", 2).front();  // stamped 0.2 s after the epoch
  ASSERT_EQ(ingest({live}).at(1).status().code(), v1::FrameStatus::OK);
  ASSERT_EQ(ingest({replayed}).at(2).status().code(), v1::FrameStatus::OK);
  auto info = client_->getMap("lag");
  ASSERT_TRUE(info.ok()) << info.status();
  ASSERT_EQ(info->robots_size(), 2);
  const v1::RobotStats &a = info->robots(0), &b = info->robots(1);
  EXPECT_EQ(a.robot_id(), "live");
  ASSERT_TRUE(a.has_lag_s());
  EXPECT_GE(a.lag_s(), 0.25);
  EXPECT_LT(a.lag_s(), 60.0);
  EXPECT_EQ(b.robot_id(), "replayed");
  EXPECT_FALSE(b.has_lag_s());
}

TEST_F(Server, ARobotLookingElsewhereCountsNoMissesAgainstObjectsOnlyAnotherRobotSees) {
  const KitchenScene k;
  std::vector<v1::Frame> a = k.frames(6, "", "robot-a", 1);
  std::vector<v1::Frame> b;
  for (int i = 0; i < 6; ++i) b.push_back(k.frame(KitchenScene::lookingAway(i), "", "robot-b", 101 + i, false));
  std::thread robot_a([&] { ingest(a); });
  std::thread robot_b([&] { ingest(b); });
  robot_a.join();
  robot_b.join();
  auto objects = client_->listObjects();
  ASSERT_TRUE(objects.ok());
  ASSERT_EQ(objects->objects_size(), 5);
  for (const v1::Object& o : objects->objects()) {
    EXPECT_EQ(o.likelihood().hits(), 6u) << o.label();
    EXPECT_EQ(o.likelihood().misses(), 0u) << o.label() << ": robot-b never had it in view";
  }
  EXPECT_EQ(client_->getMap("")->robots_size(), 2);

  // The control: a robot that looks at the objects and detects nothing does
  // count misses, from its own pose.
  std::vector<v1::Frame> c;
  for (int i = 0; i < 3; ++i) c.push_back(k.frame(KitchenScene::lookingAtTable(i), "", "robot-c", 201 + i, false));
  ingest(c);
  objects = client_->listObjects();
  ASSERT_TRUE(objects.ok());
  int missed = 0;
  for (const v1::Object& o : objects->objects()) missed += o.likelihood().misses() == 3u;
  EXPECT_GE(missed, 3) << "the objects in robot-c's view were missed by each of its frames";
}

TEST_F(Server, ListChangesAnswersWhatChangedSinceAVersionOrATime) {
  const KitchenScene k;
  const double before = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  ingest(k.frames(3, "", "robot-a", 1));
  auto all = client_->changesAfterVersion(0);
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_GE(all->events_size(), 5);
  EXPECT_EQ(all->map_version(), client_->getMap("")->map_version());
  int created = 0;
  std::uint64_t last_version = 0;
  for (const v1::ChangeEvent& e : all->events()) {
    created += e.kind() == v1::ChangeEvent::CREATED;
    EXPECT_GE(e.map_version(), last_version) << "in map-version order";
    last_version = e.map_version();
    EXPECT_GE(e.recorded_unix_s(), before - 1.0);
    EXPECT_EQ(e.robot_id(), "robot-a");
  }
  EXPECT_EQ(created, 5);

  const std::uint64_t first_version = all->events(0).map_version();
  auto later = client_->changesAfterVersion(first_version);
  ASSERT_TRUE(later.ok());
  for (const v1::ChangeEvent& e : later->events()) EXPECT_GT(e.map_version(), first_version);
  EXPECT_LT(later->events_size(), all->events_size());

  // By time: everything since before the frames; nothing since the future.
  auto since_before = client_->changesAfterTime(before - 1.0);
  ASSERT_TRUE(since_before.ok());
  EXPECT_EQ(since_before->events_size(), all->events_size());
  EXPECT_EQ(client_->changesAfterTime(before + 1e6)->events_size(), 0);
  // A frame committed later is the only thing changed since a time in between.
  const double between = all->events(all->events_size() - 1).recorded_unix_s() + 1e-3;
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ingest(k.frames(1, "", "robot-b", 50));
  auto newest = client_->changesAfterTime(between);
  ASSERT_TRUE(newest.ok());
  ASSERT_GT(newest->events_size(), 0);
  for (const v1::ChangeEvent& e : newest->events()) EXPECT_EQ(e.robot_id(), "robot-b");

  // Filtered like Watch, and capped by the filter's limit.
  v1::ObjectFilter mugs = client::labelFilter({"Mug"});
  auto mug_changes = client_->changesAfterVersion(0, mugs);
  ASSERT_TRUE(mug_changes.ok());
  ASSERT_GT(mug_changes->events_size(), 0);
  for (const v1::ChangeEvent& e : mug_changes->events()) EXPECT_EQ(e.object().label(), "Mug");
  // Pages end at a map version's last event, and resume where the last one ended.
  v1::ObjectFilter two;
  two.set_limit(2);
  auto everything = client_->changesAfterVersion(0);
  ASSERT_TRUE(everything.ok());
  EXPECT_FALSE(everything->truncated());
  EXPECT_EQ(everything->resume_after_map_version(), everything->map_version());
  std::vector<std::string> paged;
  int pages = 0;
  for (std::uint64_t after = 0;;) {
    ++pages;
    auto page = client_->changesAfterVersion(after, two);
    ASSERT_TRUE(page.ok()) << page.status();
    ASSERT_GE(page->events_size(), page->truncated() ? 2 : 0);
    for (const v1::ChangeEvent& e : page->events()) {
      EXPECT_LE(e.map_version(), page->resume_after_map_version()) << "a version is never split";
      paged.push_back(e.SerializeAsString());
    }
    if (!page->truncated()) break;
    ASSERT_GT(page->resume_after_map_version(), after);
    after = page->resume_after_map_version();
  }
  std::vector<std::string> unpaged;
  for (const v1::ChangeEvent& e : everything->events()) unpaged.push_back(e.SerializeAsString());
  EXPECT_EQ(paged, unpaged) << "paging with a small limit gives exactly the unpaged events";
  EXPECT_GT(pages, 1);

  // Every object says the map version of its last change: its last creation
  // or update in the log, not its own version counter.
  v1::ObjectFilter tentative_too;
  tentative_too.set_include_tentative(true);
  auto logged = client_->changesAfterVersion(0, tentative_too);
  ASSERT_TRUE(logged.ok());
  std::map<std::uint64_t, std::uint64_t> last_change;
  for (const v1::ChangeEvent& e : logged->events()) {
    if (e.kind() != v1::ChangeEvent::REMOVED) last_change[e.object_id()] = e.map_version();
  }
  auto listed = client_->listObjects(tentative_too);
  ASSERT_TRUE(listed.ok());
  ASSERT_GT(listed->objects_size(), 0);
  for (const v1::Object& o : listed->objects()) EXPECT_EQ(o.last_changed_map_version(), last_change.at(o.id()));

  EXPECT_EQ(client::Client(clientOptions("nowhere")).changesAfterVersion(0).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(client_->changesAfterTime(std::nan("")).status().code(), StatusCode::kInvalidArgument);
}

// --- Access control ---

// Writes `text` as a config file beside the test's log.
std::string writeConfig(const std::string& text) {
  const std::string path = logPath("semmapd.toml");
  std::ofstream(path) << text;
  return path;
}

TEST_F(Server, TokensDecideWhoMayReadIngestAndAdminister) {
  const std::string config = writeConfig(R"(
[auth.tokens]
dashboard = { token = "read-only-0123456789", roles = ["read"] }
robot = { token = "robot-one-0123456789", roles = ["ingest"] }
ops = { token = "operator-0123456789a", roles = ["admin"] }
)");
  server_.reset();
  startServer({"--config", config});
  const auto as = [&](const std::string& token) {
    client::ClientOptions o = clientOptions("");
    o.token = token;
    return client::Client(o);
  };
  const KitchenScene k;
  // Without a token, with an unknown one: UNAUTHENTICATED, for every kind of call.
  for (const std::string& token : {std::string(), std::string("not-a-token-0123456789")}) {
    const client::Client c = as(token);
    EXPECT_EQ(c.listObjects().status().code(), StatusCode::kUnauthenticated) << token;
    EXPECT_EQ(c.listMaps().status().code(), StatusCode::kUnauthenticated);
    EXPECT_EQ(c.watch({}, [](const v1::ChangeEvent&) { return false; }).code(), StatusCode::kUnauthenticated);
    std::unique_ptr<client::IngestStream> stream = c.ingest();
    stream->send(k.frames(1, "", "robot", 1).front());
    stream->closeSend();
    while (stream->receive()) {
    }
    EXPECT_EQ(stream->finish().code(), StatusCode::kUnauthenticated);
  }
  EXPECT_THAT(as("").listObjects().status().message(), HasSubstr("ListObjects needs a token"));

  // The robot may stream frames but not read; the dashboard may read but
  // neither stream nor delete; ops may do everything.
  const client::Client robot = as("robot-one-0123456789"), dashboard = as("read-only-0123456789"),
                       ops = as("operator-0123456789a");
  {
    std::unique_ptr<client::IngestStream> stream = robot.ingest();
    for (const v1::Frame& f : k.frames(2, "", "robot", 1)) stream->send(f);
    stream->closeSend();
    int answered = 0;
    while (auto reply = stream->receive()) answered += reply->status().code() == v1::FrameStatus::OK;
    EXPECT_TRUE(stream->finish().ok());
    EXPECT_EQ(answered, 2);
  }
  EXPECT_EQ(robot.listObjects().status().code(), StatusCode::kPermissionDenied);
  v1::ObjectFilter tentative_too;  // two frames: not yet confirmed
  tentative_too.set_include_tentative(true);
  auto objects = dashboard.listObjects(tentative_too);
  ASSERT_TRUE(objects.ok()) << objects.status();
  EXPECT_EQ(objects->objects_size(), 5);
  const Status denied = dashboard.deleteMap("default");
  EXPECT_EQ(denied.code(), StatusCode::kPermissionDenied);
  EXPECT_THAT(denied.message(), HasSubstr("token 'dashboard' (roles: read) may not call DeleteMap"));
  EXPECT_EQ(dashboard.createMap("lab").status().code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(dashboard.backupDatabase(logPath("backup.db")).status().code(), StatusCode::kPermissionDenied);
  {
    std::unique_ptr<client::IngestStream> stream = dashboard.ingest();
    stream->closeSend();
    while (stream->receive()) {
    }
    EXPECT_EQ(stream->finish().code(), StatusCode::kPermissionDenied);
  }
  EXPECT_TRUE(ops.createMap("lab").ok());
  EXPECT_TRUE(ops.listObjects().ok());
  EXPECT_TRUE(ops.deleteMap("lab").ok());
  auto backup = ops.backupDatabase(logPath("backup.db"));
  ASSERT_TRUE(backup.ok()) << backup.status();
  EXPECT_GT(*backup, 0u);

  // Health checks need no token (load balancers and systemd probes).
  auto channel = grpc::CreateChannel(server_->address(), grpc::InsecureChannelCredentials());
  grpc::ClientContext health_context;
  grpc::health::v1::HealthCheckResponse health;
  EXPECT_TRUE(grpc::health::v1::Health::NewStub(channel)->Check(&health_context, {}, &health).ok());
}

TEST(ServerStart, ANetworkAddressWithoutTokensIsRefusedUnlessAllowed) {
  const std::string dir = std::string(SEMMAP_TEST_OUTPUT_DIR) + "/insecure";
  std::filesystem::create_directories(dir);
  const auto [code, log] = ts::ServerProcess::run(SEMMAP_SEMMAPD, {"--grpc", "0.0.0.0:0", "--db", dir + "/a.db"},
                                                  dir + "/refused.log");
  EXPECT_EQ(code, 2);
  EXPECT_THAT(log, HasSubstr("0.0.0.0:0 is reachable from other machines, and no [auth.tokens] (or tls.client_ca_file) are configured"));
  auto allowed = ts::ServerProcess::start(SEMMAP_SEMMAPD, {"--grpc", "0.0.0.0:0", "--auth.allow_insecure_remote=true",
                                                           "--db", dir + "/b.db"},
                                          dir + "/allowed.log");
  ASSERT_TRUE(allowed.ok()) << allowed.status();
}

// The environment a running process was started with (the last exec's).
std::map<std::string, std::string> environmentOf(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/environ", std::ios::binary);
  std::map<std::string, std::string> env;
  std::string entry;
  while (std::getline(in, entry, '\0')) {
    const auto eq = entry.find('=');
    if (eq != std::string::npos) env[entry.substr(0, eq)] = entry.substr(eq + 1);
  }
  return env;
}

// semmapd restarts itself with glibc's huge-page heap unless GLIBC_TUNABLES
// is set; then it keeps what the environment says (here: nothing).
TEST(ServerStart, PutsItsHeapOnHugePagesUnlessTheEnvironmentSaysOtherwise) {
  const std::string dir = std::string(SEMMAP_TEST_OUTPUT_DIR) + "/heap";
  std::filesystem::create_directories(dir);
  const char* inherited = std::getenv("GLIBC_TUNABLES");
  const std::optional<std::string> saved = inherited ? std::optional<std::string>(inherited) : std::nullopt;
  unsetenv("GLIBC_TUNABLES");
  {
    auto server = ts::ServerProcess::start(SEMMAP_SEMMAPD, {"--db", dir + "/a.db"}, dir + "/default.log");
    ASSERT_TRUE(server.ok()) << server.status();
    // glibc cuts the string it parsed at its first ':' where /proc/PID/environ
    // reads it; the log has what getenv() gives the process.
    EXPECT_THAT(environmentOf((*server)->pid())["GLIBC_TUNABLES"], ::testing::StartsWith("glibc.malloc.hugetlb=1"));
    EXPECT_THAT((*server)->log(), HasSubstr("GLIBC_TUNABLES=glibc.malloc.hugetlb=1:glibc.malloc.arena_max=1"));
  }
  setenv("GLIBC_TUNABLES", "", 1);
  {
    auto server = ts::ServerProcess::start(SEMMAP_SEMMAPD, {"--db", dir + "/b.db"}, dir + "/kept.log");
    ASSERT_TRUE(server.ok()) << server.status();
    const auto env = environmentOf((*server)->pid());
    ASSERT_EQ(env.count("GLIBC_TUNABLES"), 1u);
    EXPECT_EQ(env.at("GLIBC_TUNABLES"), "");
  }
  if (saved) {
    setenv("GLIBC_TUNABLES", saved->c_str(), 1);
  } else {
    unsetenv("GLIBC_TUNABLES");
  }
}

// --- gRPC conventions: health, reflection, message size ---

TEST_F(Server, ServesTheStandardHealthServiceAndReflection) {
  auto channel = grpc::CreateChannel(server_->address(), grpc::InsecureChannelCredentials());
  auto health = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext health_context;
  grpc::health::v1::HealthCheckResponse status;
  ASSERT_TRUE(health->Check(&health_context, {}, &status).ok());
  EXPECT_EQ(status.status(), grpc::health::v1::HealthCheckResponse::SERVING);

  auto reflection = grpc::reflection::v1alpha::ServerReflection::NewStub(channel);
  grpc::ClientContext reflection_context;
  auto stream = reflection->ServerReflectionInfo(&reflection_context);
  grpc::reflection::v1alpha::ServerReflectionRequest list;
  list.set_list_services("");
  ASSERT_TRUE(stream->Write(list));
  grpc::reflection::v1alpha::ServerReflectionResponse services;
  ASSERT_TRUE(stream->Read(&services));
  std::set<std::string> names;
  for (const auto& s : services.list_services_response().service()) names.insert(s.name());
  EXPECT_TRUE(names.count("semmap.v1.IngestService") && names.count("semmap.v1.QueryService") &&
              names.count("semmap.v1.MapService") && names.count("grpc.health.v1.Health"))
      << services.DebugString();

  // A generic tool can fetch the API's schema.
  grpc::reflection::v1alpha::ServerReflectionRequest file;
  file.set_file_containing_symbol("semmap.v1.QueryService");
  ASSERT_TRUE(stream->Write(file));
  grpc::reflection::v1alpha::ServerReflectionResponse descriptor;
  ASSERT_TRUE(stream->Read(&descriptor));
  ASSERT_GT(descriptor.file_descriptor_response().file_descriptor_proto_size(), 0) << descriptor.DebugString();
  google::protobuf::FileDescriptorProto query_file;
  ASSERT_TRUE(query_file.ParseFromString(descriptor.file_descriptor_response().file_descriptor_proto(0)));
  EXPECT_EQ(query_file.name(), "semmap/v1/query.proto");
  stream->WritesDone();
  while (stream->Read(&descriptor)) {
  }
  EXPECT_TRUE(stream->Finish().ok());
}

TEST_F(Server, AFrameLargerThanTheMaximumMessageSizeIsRefusedWithResourceExhausted) {
  server_.reset();
  startServer({"--server.max_message_bytes=100000"});
  const KitchenScene k;
  std::vector<v1::Frame> frames = k.frames(1, "", "robot-a", 1);  // 320x240 float depth: 307 kB
  std::unique_ptr<client::IngestStream> stream = client_->ingest();
  stream->send(frames[0]);
  stream->closeSend();
  EXPECT_FALSE(stream->receive().has_value());
  const Status ended = stream->finish();
  EXPECT_EQ(ended.code(), StatusCode::kResourceExhausted) << ended;
  auto info = client_->getMap("");
  ASSERT_TRUE(info.ok()) << "the server is still up";
  EXPECT_EQ(info->frames_applied(), 0u);
}

// --- Shutdown ---

TEST_F(Server, SigtermFinishesTheFramesInFlightAndEndsStreamsWithUnavailable) {
  const KitchenScene k;
  std::unique_ptr<client::IngestStream> stream = client_->ingest();
  const std::vector<v1::Frame> frames = k.frames(6, "", "robot-a", 1);
  for (const v1::Frame& f : frames) ASSERT_TRUE(stream->send(f));
  auto first = stream->receive();
  ASSERT_TRUE(first.has_value());
  std::thread stopper([&] { EXPECT_EQ(server_->stop(SIGTERM), 0) << server_->log(); });
  std::size_t replies = 1;
  while (auto r = stream->receive()) {
    EXPECT_EQ(r->status().code(), v1::FrameStatus::OK);
    ++replies;
  }
  const Status ended = stream->finish();
  stopper.join();
  EXPECT_EQ(replies, frames.size()) << "every frame sent before the signal was applied and answered";
  EXPECT_EQ(ended.code(), StatusCode::kUnavailable) << ended;
  EXPECT_THAT(ended.message(), HasSubstr("shutting down"));
}

// Clients retry on UNAVAILABLE (the Python client's docs say so): a Watch
// that is opened while semmapd shuts down must end with it, whichever moment
// of the shutdown it meets. semmapd refuses new calls with UNAVAILABLE from
// the start of its shutdown; one that reaches gRPC after its Shutdown() has
// begun is cancelled by gRPC itself (about one in 2000 here), which the
// clients report as UNAVAILABLE.
TEST_F(Server, WatchesOpenedDuringShutdownEndWithUnavailable) {
  const KitchenScene k;
  std::unique_ptr<client::IngestStream> stream = client_->ingest();
  for (const v1::Frame& f : k.frames(30, "", "robot-a", 1)) ASSERT_TRUE(stream->send(f));
  ASSERT_TRUE(stream->receive().has_value());
  std::atomic<bool> stopped{false};
  std::thread stopper([&] {
    server_->stop(SIGTERM);
    stopped = true;
  });
  int unavailable = 0;
  std::vector<std::string> others;
  while (!stopped) {
    const Status ended = client_->watch({}, [](const v1::ChangeEvent&) { return true; });
    if (ended.code() == StatusCode::kUnavailable) {
      ++unavailable;
    } else {
      others.push_back(ended.toString());
    }
  }
  stopper.join();
  while (stream->receive()) {
  }
  (void)stream->finish();
  EXPECT_GT(unavailable, 0);
  EXPECT_THAT(others, ::testing::IsEmpty()) << unavailable << " ended with UNAVAILABLE";
}

}  // namespace
}  // namespace semmap
