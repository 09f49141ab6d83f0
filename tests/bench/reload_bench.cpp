#include "reload_bench.h"

#include <malloc.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <regex>
#include <sstream>
#include <thread>

#include "dataset.h"
#include "remote_replay.h"
#include "semmap/client/client.h"
#include "semmap/core/evidence.h"
#include "semmap/storage/map_store.h"
#include "server_process.h"
#include "synthetic_map.h"

namespace semmap::bench {
namespace {

using Clock = std::chrono::steady_clock;
constexpr const char* kMapName = "bench";
// How long semmapd may take to read the clouds of the map after it listens.
constexpr double kCloudsTimeoutMs = 600'000;

// Bytes glibc's malloc takes for a request: 8 bytes of header, rounded up
// to 16, at least 32.
std::size_t mallocBytes(std::size_t request) {
  if (request == 0) return 0;
  return std::max<std::size_t>(32, (request + 8 + 15) / 16 * 16);
}

std::size_t stringHeapBytes(const std::string& s) { return s.capacity() > 15 ? mallocBytes(s.capacity() + 1) : 0; }

// libstdc++ red-black tree nodes: 32 bytes of links and colour, then the value.
template <typename Value>
std::size_t mapNodeBytes() {
  return mallocBytes(32 + sizeof(Value));
}

// An R*-tree leaf holds up to 16 entries of (box, id, 32-bit label
// fingerprint padded to 8 bytes: core/src/object_map.cpp asserts the size);
// filled to ~11 on average after insertions, so an entry costs 16/11 of its
// size (internal nodes add a tenth of that, left out).
constexpr double kRtreeBytesPerEntry = (4 * sizeof(double) + sizeof(ObjectId) + 8) * 16.0 / 11.0;

// An ObjectMap holds each object in its own std::make_shared allocation
// (libstdc++: a vtable pointer and two 32-bit counts before the object),
// found through a sorted array of (id, label fingerprint, pointer) slots.
constexpr std::size_t kSharedControlBytes = sizeof(void*) + 2 * sizeof(std::int32_t);
// id, label fingerprint (padded to 8), pointer (static_assert in object_map.h)
constexpr std::size_t kSlotBytes = sizeof(ObjectId) + 8 + sizeof(std::shared_ptr<const MapObject>);

// What one object costs in an ObjectMap, counted from its containers.
double estimateObjectBytes(const MapObject& o) {
  double bytes = static_cast<double>(kSlotBytes + mallocBytes(kSharedControlBytes + sizeof(MapObject)));
  bytes += stringHeapBytes(o.label);
  for (const auto& [label, score] : o.label_scores) {
    bytes += mapNodeBytes<std::pair<const std::string, double>>() + stringHeapBytes(label);
  }
  bytes += mallocBytes(o.cloud.points.capacity() * sizeof(Eigen::Vector3f));
  bytes += mallocBytes(o.cloud.observations.capacity() * sizeof(std::uint32_t));
  bytes += mallocBytes(o.cloud.contradictions.capacity() * sizeof(std::uint32_t));
  bytes += mallocBytes(o.shapes.footprint.capacity() * sizeof(Point2));
  bytes += mallocBytes(o.existence.window().capacity() / 8);  // std::vector<bool>: bits, in 64-bit words
  for (const auto& [robot, sighting] : o.seen_by) {
    bytes += mapNodeBytes<std::pair<const std::string, Sighting>>() + stringHeapBytes(robot);
  }
  return bytes + kRtreeBytesPerEntry;
}

std::uint64_t databaseBytes(const std::string& path) {
  std::uint64_t total = 0;
  for (const char* suffix : {"", "-wal"}) {
    std::error_code ec;
    const auto size = std::filesystem::file_size(path + suffix, ec);
    if (!ec) total += size;
  }
  return total;
}

struct VariantResult {
  nlohmann::json json;
  std::vector<std::string> row;
};

// Sends `frame` over one Ingest stream and waits for its reply.
Status ingestOne(const std::string& address, const v1::Frame& frame) {
  client::ClientOptions options;
  options.server = address;
  const client::Client client(options);
  std::unique_ptr<client::IngestStream> stream = client.ingest();
  if (!stream->send(frame)) return stream->finish().withContext("sending a frame");
  const std::optional<v1::IngestReply> reply = stream->receive();
  stream->closeSend();
  while (stream->receive()) {
  }
  SEMMAP_RETURN_IF_ERROR(stream->finish());
  if (!reply) return Status::Internal("the Ingest stream ended without a reply");
  if (reply->status().code() != v1::FrameStatus::OK) {
    return Status::Internal("frame refused: " + reply->status().message());
  }
  return Status::Ok();
}

// Asks for object `id`'s point cloud; fails unless it comes with `points`
// points.
Status queryCloud(const std::string& address, std::uint64_t id, std::size_t points) {
  client::ClientOptions options;
  options.server = address;
  options.map = kMapName;
  const client::Client client(options);
  SEMMAP_ASSIGN_OR_RETURN(const v1::Object o, client.getObject(id, {v1::REPRESENTATION_POINT_CLOUD}));
  if (o.cloud().point_count() != points) {
    return Status::Internal("object " + std::to_string(id) + " came with " + std::to_string(o.cloud().point_count()) +
                            " points, stored with " + std::to_string(points));
  }
  return Status::Ok();
}

StatusOr<VariantResult> runVariant(const ReloadBenchOptions& options, const v1::Frame& frame, bool with_clouds,
                                   const std::string& dir) {
  const std::string db = dir + (with_clouds ? "/with-clouds.db" : "/without-clouds.db");
  nlohmann::json j;
  // The object whose cloud semmapd reads last.
  std::uint64_t last_object = 0;
  std::size_t last_object_points = 0;
  {
    SyntheticMapOptions map_options;
    map_options.objects = options.objects;
    map_options.with_clouds = with_clouds;
    const ObjectMap map = buildSyntheticMap(map_options);
    double estimate = 0.0;
    std::size_t points = 0;
    for (const auto& [id, o] : map.objects()) {
      estimate += estimateObjectBytes(o);
      points += o.cloud.size();
      last_object = id.value;  // ascending
      last_object_points = shapePoints(o.cloud, EvidenceConfig{}).size();  // what semmapd serves of it
    }
    j["points_per_object"] = static_cast<double>(points) / static_cast<double>(options.objects);
    j["memory_bytes_per_object_estimate"] = estimate / static_cast<double>(options.objects);
    const auto write_started = Clock::now();
    SEMMAP_RETURN_IF_ERROR(storeSyntheticMap(map, db, kMapName));
    j["write_s"] = msBetween(write_started, Clock::now()) / 1000.0;
  }
  malloc_trim(0);  // so the load's resident-set growth is not hidden by freed pages of the build
  const std::uint64_t file_bytes = databaseBytes(db);
  j["file_bytes"] = file_bytes;
  j["file_bytes_per_object"] = static_cast<double>(file_bytes) / static_cast<double>(options.objects);

  {
    const std::uint64_t rss_before = residentBytes();
    const auto open_started = Clock::now();
    StatusOr<std::unique_ptr<storage::MapStore>> store = storage::MapStore::open(db);
    if (!store.ok()) return store.status();
    const auto load_started = Clock::now();
    StatusOr<std::vector<storage::StoredMap>> maps =
        (*store)->loadAll(storage::StoreOptions::kDefaultChangeLogRetention);
    if (!maps.ok()) return maps.status();
    const auto loaded = Clock::now();
    const std::uint64_t rss_after = residentBytes();
    if (maps->size() != 1 || maps->front().objects.size() != options.objects) {
      return Status::Internal(db + ": reloaded " + std::to_string(maps->empty() ? 0 : maps->front().objects.size()) +
                              " objects, wrote " + std::to_string(options.objects));
    }
    j["open_s"] = msBetween(open_started, load_started) / 1000.0;
    j["load_s"] = msBetween(load_started, loaded) / 1000.0;
    j["reload_s"] = msBetween(open_started, loaded) / 1000.0;
    j["rss_bytes_per_object"] =
        static_cast<double>(rss_after > rss_before ? rss_after - rss_before : 0) / static_cast<double>(options.objects);
  }
  malloc_trim(0);

  {
    // What semmapd reads before it serves: the objects without their clouds.
    const auto open_started = Clock::now();
    StatusOr<std::unique_ptr<storage::MapStore>> store = storage::MapStore::open(db);
    if (!store.ok()) return store.status();
    StatusOr<std::vector<storage::StoredMap>> maps =
        (*store)->loadAll(storage::StoreOptions::kDefaultChangeLogRetention, storage::CloudLoading::kLater);
    if (!maps.ok()) return maps.status();
    j["objects_s"] = msBetween(open_started, Clock::now()) / 1000.0;
  }
  malloc_trim(0);
  j["semmapd_start_s"] = nullptr;
  j["semmapd_load_ms"] = nullptr;
  j["semmapd_clouds_s"] = nullptr;
  j["semmapd_first_frame_s"] = nullptr;
  j["semmapd_first_cloud_s"] = nullptr;
  if (options.server) {
    const auto started = Clock::now();
    StatusOr<std::unique_ptr<test_support::ServerProcess>> server =
        test_support::ServerProcess::start(options.semmapd, {"--db", db}, db + ".semmapd.log");
    if (!server.ok()) return server.status().withContext("starting " + options.semmapd);
    j["semmapd_start_s"] = msBetween(started, Clock::now()) / 1000.0;
    // A robot that sends a frame as soon as semmapd listens.
    SEMMAP_RETURN_IF_ERROR(ingestOne((*server)->address(), frame).withContext("the first frame after the start"));
    j["semmapd_first_frame_s"] = msBetween(started, Clock::now()) / 1000.0;
    SEMMAP_RETURN_IF_ERROR(queryCloud((*server)->address(), last_object, last_object_points)
                               .withContext("a point-cloud query after the first frame"));
    j["semmapd_first_cloud_s"] = msBetween(started, Clock::now()) / 1000.0;
    // semmapd logs "loaded maps=1 objects=N from db=... in T ms" before it
    // listens, then "map=bench point clouds loaded ..." once its writer has
    // every cloud in memory.
    std::smatch m;
    std::string log = (*server)->log();
    if (std::regex_search(log, m, std::regex("loaded maps=\\d+ objects=\\d+ from db=\\S+ in (\\d+) ms"))) {
      j["semmapd_load_ms"] = std::stod(m[1].str());
    }
    const std::string clouds_loaded = std::string("map=") + kMapName + " point clouds loaded";
    while (log.find(clouds_loaded) == std::string::npos && msBetween(started, Clock::now()) < kCloudsTimeoutMs) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      log = (*server)->log();
    }
    if (log.find(clouds_loaded) == std::string::npos) {
      return Status::Internal("semmapd did not log '" + clouds_loaded + "' within " +
                                      std::to_string(kCloudsTimeoutMs / 1000) + " s (log: " + db + ".semmapd.log)");
    }
    j["semmapd_clouds_s"] = msBetween(started, Clock::now()) / 1000.0;
    (*server)->stop(SIGTERM);
  }

  VariantResult r;
  auto optionalFixed = [](const nlohmann::json& v, double scale, int decimals) {
    return v.is_null() ? std::string("-") : fixed(v.get<double>() * scale, decimals);
  };
  r.row = {with_clouds ? "with clouds" : "without clouds",
           fixed(j["points_per_object"].get<double>(), 0),
           fixed(j["file_bytes_per_object"].get<double>(), 0),
           fixed(j["memory_bytes_per_object_estimate"].get<double>(), 0),
           fixed(j["rss_bytes_per_object"].get<double>(), 0),
           fixed(j["write_s"].get<double>(), 2),
           fixed(j["objects_s"].get<double>(), 3),
           fixed(j["reload_s"].get<double>(), 3),
           optionalFixed(j["semmapd_start_s"], 1.0, 2),
           optionalFixed(j["semmapd_load_ms"], 1.0, 0),
           optionalFixed(j["semmapd_first_frame_s"], 1.0, 2),
           optionalFixed(j["semmapd_first_cloud_s"], 1.0, 2),
           optionalFixed(j["semmapd_clouds_s"], 1.0, 2)};
  r.json = std::move(j);
  return r;
}

}  // namespace

StatusOr<BenchReport> runReloadBench(const ReloadBenchOptions& options) {
  if (options.objects == 0) return Status::InvalidArgument("--objects must be at least 1");
  StatusOr<ScratchDir> scratch = ScratchDir::create("reload");
  if (!scratch.ok()) return scratch.status();
  BenchReport report;
  report.json["benchmark"] = "reload";
  report.json["objects"] = options.objects;
  v1::Frame frame;
  if (options.server) {
    StatusOr<tools::Dataset> dataset = tools::loadDataset(options.data_dir);
    if (!dataset.ok()) return dataset.status();
    if (dataset->frames.empty()) return Status::InvalidArgument("dataset " + options.data_dir + " has no frames");
    StatusOr<v1::Frame> f = tools::loadWireFrame(*dataset, 0, kMapName, "reload-bench");
    if (!f.ok()) return f.status();
    frame = std::move(*f);
    report.json["frame"] = options.data_dir + ", frame 0";
  }
  TextTable table({"map", "points/object", "file B/object", "memory B/object (estimate)", "RSS B/object", "write s",
                   "objects s (open + loadAll, no clouds)", "reload s (open + loadAll)", "semmapd start s",
                   "semmapd load ms", "semmapd first frame s", "semmapd last object's cloud s", "semmapd clouds s"});
  for (bool with_clouds : {true, false}) {
    StatusOr<VariantResult> v = runVariant(options, frame, with_clouds, scratch->path());
    if (!v.ok()) return v.status();
    report.json[with_clouds ? "with_clouds" : "without_clouds"] = v->json;
    table.addRow(v->row);
  }
  std::ostringstream out;
  out << "memory and reload: synthetic map of " << options.objects
      << " objects (redkitchen's class mix, sizes and point counts)\n\n"
      << table.render();
  report.table = out.str();
  return report;
}

}  // namespace semmap::bench
