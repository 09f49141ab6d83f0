// The map store on both backends (SQLite and PostgreSQL, one suite with the
// backend as its parameter): every part of an object survives a round trip
// exactly, commits are atomic, the change log is bounded, and bad files are
// refused with a message that says what to do.
//
// The PostgreSQL runs need a server: SEMMAP_TEST_POSTGRES is the URL of a
// database where each test makes fresh schemas (tests/run starts a
// throwaway cluster and sets it; tests/support/pg_cluster.sh). Without it
// they are skipped, saying so.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <set>
#include <thread>

#include "postgres_location.h"
#include "semmap/storage/commit_listener.h"
#include "semmap/storage/map_store.h"
#include "semmap/storage/sql.h"

namespace semmap::storage {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
namespace fs = std::filesystem;

std::string tempPath(const std::string& name) {
  const fs::path dir = fs::path(::testing::TempDir()) / "semmap-store" /
                       ::testing::UnitTest::GetInstance()->current_test_info()->name();
  fs::create_directories(dir);
  const fs::path p = dir / name;
  for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(p.string() + suffix);
  return p.string();
}

using test_support::postgresTestUrl;
using test_support::schemaName;

enum class Backend { kSqlite, kPostgres };
void PrintTo(Backend b, std::ostream* os) { *os << (b == Backend::kSqlite ? "SQLite" : "PostgreSQL"); }

class MapStoreTest : public ::testing::TestWithParam<Backend> {
 protected:
  void SetUp() override {
    if (GetParam() == Backend::kPostgres && postgresTestUrl().empty()) {
      GTEST_SKIP() << test_support::kPostgresVariable
                   << " is not set: no PostgreSQL to test against (tests/run starts one)";
    }
  }
  bool sqlite() const { return GetParam() == Backend::kSqlite; }

  // A fresh, empty store location: an SQLite file, or a new schema in the
  // test database with a URL whose search_path is it.
  std::string location(const std::string& name) const {
    if (sqlite()) return tempPath(name);
    auto url = test_support::freshPostgresStore(schemaOf(name));
    EXPECT_TRUE(url.ok()) << url.status();
    return url.ok() ? *url : "";
  }
  static std::string schemaOf(const std::string& name) {
    return schemaName(std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "_" + name);
  }
};

INSTANTIATE_TEST_SUITE_P(Backends, MapStoreTest, ::testing::Values(Backend::kSqlite, Backend::kPostgres),
                         [](const ::testing::TestParamInfo<Backend>& info) {
                           return info.param == Backend::kSqlite ? "Sqlite" : "Postgres";
                         });

// Runs `sql` with ?1 bound to `bytes` on the database at `location`.
bool setBlob(const std::string& location, const std::string& sql, std::vector<std::uint8_t> bytes) {
  auto db = Database::open(location);
  if (!db.ok()) return false;
  auto s = db->prepare(sql);
  return s.ok() && s->bindBlob(1, bytes).run().ok();
}

// SQLite's own check of the file at `path`: "ok" or its list of problems.
std::string integrityOf(const std::string& path) {
  auto db = Database::open(path, Database::Mode::kReadOnly);
  if (!db.ok()) return db.status().toString();
  auto check = db->integrityCheck();
  return check.ok() ? *check : check.status().toString();
}

// A copy, at a fresh temporary path, of a database in tests/unit/storage/fixtures.
std::string fixtureCopy(const std::string& name) {
  const std::string path = tempPath(name);
  fs::copy_file(fs::path(SEMMAP_STORAGE_FIXTURES) / name, path);
  return path;
}

MapObject sampleObject(std::uint64_t id, const std::string& label) {
  MapObject o;
  o.id = ObjectId{id};
  o.label = label;
  o.label_scores = {{label, 2.5}, {"Couch", 0.25}};
  o.cloud.points = {{1.0f, 2.0f, 0.5f}, {1.1f, 2.0f, 0.5f}, {1.0f, 2.1f, 0.6f}};
  o.cloud.observations = {3, 1, 2};
  o.cloud.contradictions = {0, 1, 0};
  o.shapes.footprint = {{1.0, 2.0}, {1.1, 2.0}, {1.0, 2.1}};
  o.shapes.obb = {{1.05, 2.05}, 0.1414, 0.0707, 0.785398};
  o.shapes.centroid_2d = {1.0333333333333333, 2.0333333333333333};
  o.shapes.centroid_3d = {1.0333, 2.0333, 0.5333};
  o.shapes.z_min_m = 0.5;
  o.shapes.z_max_m = 0.6;
  o.shapes.point_count = 3;
  o.existence = ExistenceHistory(std::vector<bool>{true, true, false, true});
  o.likelihood = 0.6;
  o.merges_since_refinement = 2;
  o.version = 7;
  o.last_changed_map_version = 41;
  o.total_observations = 3;
  o.first_seen_s = 1.5;
  o.last_seen_s = 9.25;
  o.seen_by = {{"robot-a", {1.5, 9.25, 2}}, {"robot-b", {4.0, 4.0, 1}}};
  o.belief = ExistenceBelief(1.25, false);
  o.seen_apart = {ObjectId{2}, ObjectId{9}};
  return o;
}

void expectSameObject(const MapObject& a, const MapObject& b, bool with_cloud = true) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.label, b.label);
  EXPECT_EQ(a.label_scores, b.label_scores);
  if (with_cloud) {
    EXPECT_EQ(a.cloud.points, b.cloud.points);
    EXPECT_EQ(a.cloud.observations, b.cloud.observations);
    EXPECT_EQ(a.cloud.contradictions, b.cloud.contradictions);
  }
  EXPECT_EQ(a.shapes.footprint, b.shapes.footprint);
  EXPECT_EQ(a.shapes.obb.center, b.shapes.obb.center);
  EXPECT_EQ(a.shapes.obb.length_m, b.shapes.obb.length_m);
  EXPECT_EQ(a.shapes.obb.yaw_rad, b.shapes.obb.yaw_rad);
  EXPECT_EQ(a.shapes.centroid_2d, b.shapes.centroid_2d);
  EXPECT_EQ(a.shapes.centroid_3d, b.shapes.centroid_3d);
  EXPECT_EQ(a.shapes.z_min_m, b.shapes.z_min_m);
  EXPECT_EQ(a.shapes.z_max_m, b.shapes.z_max_m);
  EXPECT_EQ(a.shapes.point_count, b.shapes.point_count);
  EXPECT_EQ(a.existence.window(), b.existence.window());
  EXPECT_EQ(a.likelihood, b.likelihood);
  EXPECT_EQ(a.merges_since_refinement, b.merges_since_refinement);
  EXPECT_EQ(a.version, b.version);
  EXPECT_EQ(a.last_changed_map_version, b.last_changed_map_version);
  EXPECT_EQ(a.total_observations, b.total_observations);
  EXPECT_EQ(a.first_seen_s, b.first_seen_s);
  EXPECT_EQ(a.last_seen_s, b.last_seen_s);
  EXPECT_EQ(a.seen_by, b.seen_by);
  EXPECT_EQ(a.belief, b.belief);
  EXPECT_EQ(a.seen_apart, b.seen_apart);
}

StoredChange change(StoredChange::Kind kind, std::uint64_t version, const MapObject& o) {
  StoredChange c;
  c.kind = kind;
  c.map_version = version;
  c.object_id = o.id;
  c.object_version = o.version;
  c.robot_id = "robot-a";
  c.timestamp_s = 0.5 * static_cast<double>(version);
  c.recorded_unix_s = 1.7e9;
  c.object = o;
  c.object->cloud = {};
  return c;
}

std::int64_t rowsOf(const std::string& path, const std::string& table) {
  auto db = Database::open(path);
  if (!db.ok()) return -1;
  auto count = db->prepare("SELECT count(*) FROM " + table);
  if (!count.ok()) return -1;
  const StatusOr<bool> row = count->step();
  return row.ok() && *row ? count->columnInt(0) : -1;
}

TEST_P(MapStoreTest, AnObjectsFullStateSurvivesAReopenExactly) {
  const std::string path = location("round-trip.db");
  const MapObject chair = sampleObject(3, "Chair"), mug = sampleObject(5, "Mug");
  {
    auto store = MapStore::open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->createMap("kitchen", "# parameters", 1.7e9).ok());
    MapCommit commit;
    commit.counters = {2, 4, 1, 6, 2.0, 1.7e9 + 5};
    commit.upserts = {&chair, &mug};
    commit.changes = {change(StoredChange::Kind::kCreated, 1, chair), change(StoredChange::Kind::kCreated, 2, mug)};
    ASSERT_TRUE((*store)->commit("kitchen", commit).ok());
  }
  auto store = MapStore::open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  auto maps = (*store)->loadAll(100);
  ASSERT_TRUE(maps.ok()) << maps.status();
  ASSERT_EQ(maps->size(), 1u);
  const StoredMap& m = maps->front();
  EXPECT_EQ(m.name, "kitchen");
  EXPECT_EQ(m.parameters, "# parameters");
  EXPECT_EQ(m.counters.map_version, 2u);
  EXPECT_EQ(m.counters.frames_applied, 4u);
  EXPECT_EQ(m.counters.frames_rejected, 1u);
  EXPECT_EQ(m.objects.nextId(), 6u);
  ASSERT_EQ(m.objects.size(), 2u);
  expectSameObject(*m.objects.find(ObjectId{3}), chair);
  expectSameObject(*m.objects.find(ObjectId{5}), mug);
  EXPECT_EQ(m.objects.envelopeIntersects({{0.9, 1.9}, {1.2, 2.2}}).size(), 2u) << "the R-tree is rebuilt";
  ASSERT_EQ(m.changes.size(), 2u);
  EXPECT_EQ(m.changes[1].map_version, 2u);
  ASSERT_TRUE(m.changes[1].object.has_value());
  expectSameObject(*m.changes[1].object, mug, /*with_cloud=*/false);
  if (sqlite()) EXPECT_EQ(integrityOf(path), "ok");
}

TEST_P(MapStoreTest, PerRobotCountersSurviveAReopen) {
  const std::string path = location("robots.db");
  const std::vector<double> pose = {0, -1, 0, 1.5, 1, 0, 0, -0.25, 0, 0, 1, 1.2, 0, 0, 0, 1};
  {
    auto store = MapStore::open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->createMap("kitchen", "", 1.7e9).ok());
    MapCommit commit;
    commit.counters = {0, 3, 1, 1, 2.0, 1.7e9 + 5};
    commit.robots = {{"robot-a", {2, 0, 2.0, 1.7e9 + 5}}, {"robot-b", {1, 1, 1.5, 1.7e9 + 4}}};
    ASSERT_TRUE((*store)->commit("kitchen", commit).ok());
    MapCommit next;  // only robot-a sent frames since
    next.counters = {0, 4, 1, 1, 2.5, 1.7e9 + 6};
    next.robots = {{"robot-a", {3, 0, 2.5, 1.7e9 + 6, pose, 1.0471975511965976}}};
    ASSERT_TRUE((*store)->commit("kitchen", next).ok());
  }
  auto store = MapStore::open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  auto m = (*store)->loadMap("kitchen", 10);
  ASSERT_TRUE(m.ok()) << m.status();
  const std::map<std::string, RobotCounters> expected = {{"robot-a", {3, 0, 2.5, 1.7e9 + 6, pose, 1.0471975511965976}},
                                                          {"robot-b", {1, 1, 1.5, 1.7e9 + 4}}};
  EXPECT_EQ(m->robots, expected);
  ASSERT_TRUE((*store)->deleteMap("kitchen").ok());
  ASSERT_TRUE((*store)->createMap("kitchen", "", 1.7e9).ok());
  EXPECT_TRUE((*store)->loadMap("kitchen", 10)->robots.empty()) << "a deleted map's robots go with it";
}

// The mapper's structure memory goes on after a restart as it was: a commit
// that names the walls replaces them, one that does not keeps them.
TEST_P(MapStoreTest, AMapsRememberedWallsSurviveAReopenExactly) {
  const std::string path = location("walls.db");
  RememberedWall wall;
  wall.plane.normal = Eigen::Vector2d(0.6, -0.8);
  wall.plane.offset_m = -3.4312345678;
  wall.plane.along_min_m = -2.69;
  wall.plane.along_max_m = 2.45;
  wall.plane.z_min_m = -0.03;
  wall.plane.z_max_m = 1.92;
  wall.plane.heights = {{-11, {-0.03, 0.91}}, {-10, {0.0, 0.9012345678}}, {4, {0.02, 1.92}}};
  wall.times_found = 17;
  wall.seen_through_in_a_row = 2;
  wall.last_found = 12345678901ull;
  const std::vector<RememberedWall> walls = {wall, RememberedWall{}};
  {
    auto store = MapStore::open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->createMap("kitchen", "", 1.7e9).ok());
    EXPECT_TRUE((*store)->loadMap("kitchen", 0)->walls.empty()) << "a new map remembers no wall";
    MapCommit commit;
    commit.counters = {1, 1, 0, 1, 1.0, 1.7e9 + 1};
    commit.walls = &walls;
    ASSERT_TRUE((*store)->commit("kitchen", commit).ok());
    MapCommit next;  // a batch of refused frames: the walls are as they were
    next.counters = {1, 1, 1, 1, 1.0, 1.7e9 + 2};
    ASSERT_TRUE((*store)->commit("kitchen", next).ok());
  }
  auto store = MapStore::open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  auto m = (*store)->loadMap("kitchen", 0);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->walls.size(), 2u);
  const RememberedWall& back = m->walls.front();
  EXPECT_EQ(back.plane.normal, wall.plane.normal);
  EXPECT_EQ(back.plane.offset_m, wall.plane.offset_m);
  EXPECT_EQ(back.plane.along_min_m, wall.plane.along_min_m);
  EXPECT_EQ(back.plane.along_max_m, wall.plane.along_max_m);
  EXPECT_EQ(back.plane.z_min_m, wall.plane.z_min_m);
  EXPECT_EQ(back.plane.z_max_m, wall.plane.z_max_m);
  EXPECT_EQ(back.times_found, 17);
  EXPECT_EQ(back.seen_through_in_a_row, 2);
  EXPECT_EQ(back.last_found, 12345678901ull);
  ASSERT_EQ(back.plane.heights.size(), 3u);
  for (const auto& [stretch, range] : wall.plane.heights) {
    EXPECT_EQ(back.plane.heights.at(stretch).z_min_m, range.z_min_m);
    EXPECT_EQ(back.plane.heights.at(stretch).z_max_m, range.z_max_m);
  }
  EXPECT_TRUE(m->walls.back().plane.heights.empty());

  auto walls_become = [&](const std::string& sql_value) {
    auto db = Database::open(path);
    return db.ok() && db->exec("UPDATE maps SET walls = " + sql_value).ok();
  };
  // Before schema 10 the blob ended after the walls (72 bytes each): walls
  // as tall as their extent.
  ASSERT_TRUE(walls_become("substr(walls, 1, 4 + 2 * 72)"));
  auto before_heights = (*store)->loadMap("kitchen", 0);
  ASSERT_TRUE(before_heights.ok()) << before_heights.status();
  ASSERT_EQ(before_heights->walls.size(), 2u);
  EXPECT_TRUE(before_heights->walls.front().plane.heights.empty());
  EXPECT_EQ(before_heights->walls.front().plane.z_max_m, wall.plane.z_max_m);

  ASSERT_TRUE(setBlob(path, "UPDATE maps SET walls = ?1", {1, 0, 0, 0, 0}));
  for (const std::string damage : {"walls", "substr(walls, 1, 4 + 2 * 72 + 3)"}) {
    if (damage != "walls") ASSERT_TRUE(walls_become(damage));
    auto damaged = (*store)->loadMap("kitchen", 0);
    EXPECT_EQ(damaged.status().code(), StatusCode::kDataLoss) << damage;
    EXPECT_THAT(damaged.status().message(), HasSubstr("damaged walls blob")) << damage;
  }
}

TEST_P(MapStoreTest, AMapsGeoreferenceIsStoredChangedAndRemoved) {
  const std::string path = location("geo.db");
  const Georeference munich{48.137154, 11.576124, 519.25, 30.5};
  {
    auto store = MapStore::open(path);
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->createMap("kitchen", "", 1.7e9, munich).ok());
    ASSERT_TRUE((*store)->createMap("local", "", 1.7e9).ok());
    const Georeference out_of_range{91.0, 0.0, 0.0, 0.0};
    const Status refused = (*store)->createMap("bad", "", 1.7e9, out_of_range);
    EXPECT_EQ(refused.code(), StatusCode::kInvalidArgument);
    EXPECT_THAT(refused.message(), HasSubstr("georeference.latitude_deg must be in (-90, 90) (got 91)"));
    EXPECT_EQ((*store)->loadMap("bad", 0).status().code(), StatusCode::kNotFound) << "a refused map is not stored";
  }
  auto store = MapStore::open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ((*store)->loadMap("kitchen", 0)->georeference, munich);
  EXPECT_FALSE((*store)->loadMap("local", 0)->georeference.has_value());
  const Georeference moved{-33.8568, 151.2153, 3.0, 359.5};
  ASSERT_TRUE((*store)->setGeoreference("local", moved).ok());
  ASSERT_TRUE((*store)->setGeoreference("kitchen", std::nullopt).ok());
  EXPECT_EQ((*store)->loadMap("local", 0)->georeference, moved);
  EXPECT_FALSE((*store)->loadMap("kitchen", 0)->georeference.has_value());
  EXPECT_EQ((*store)->setGeoreference("nowhere", moved).code(), StatusCode::kNotFound);
  EXPECT_EQ((*store)->setGeoreference("local", Georeference{0, 0, 0, 360}).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ((*store)->loadMap("local", 0)->georeference, moved) << "a refused one leaves the stored one";
  {
    auto db = Database::open(path);
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE(db->exec("UPDATE maps SET geo_longitude_deg = NULL WHERE name = 'local'").ok());
  }
  const auto damaged = (*store)->loadMap("local", 0);
  EXPECT_EQ(damaged.status().code(), StatusCode::kDataLoss);
  EXPECT_THAT(damaged.status().message(), HasSubstr("has a georeference with missing columns"));
  EXPECT_THAT(damaged.status().message(), HasSubstr("UPDATE maps SET geo_latitude_deg = NULL")) << "says what to do";
}

// A file written by the first release (schema 1: fixtures/README.md) is
// upgraded in place at open: its maps, objects and change log are kept, and
// it takes the new per-robot counters from then on.
TEST(MapStore, AnOlderSchemaIsMigratedWithItsDataIntact) {
  const std::string path = fixtureCopy("schema1.db");
  const MapObject chair = sampleObject(3, "Chair");
  {
    auto db = Database::open(path, Database::Mode::kReadOnly);
    ASSERT_TRUE(db.ok());
    auto version = db->prepare("SELECT version FROM schema_version");
    ASSERT_TRUE(version.ok() && version->step().value());
    EXPECT_EQ(version->columnInt(0), 1);
  }
  auto store = MapStore::open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  auto m = (*store)->loadMap("kitchen", 10);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->parameters, "# parameters");
  EXPECT_EQ(m->counters.frames_applied, 2u);
  ASSERT_EQ(m->objects.size(), 1u);
  // Schema 1 kept neither the existence filter's state nor seen_apart: the
  // object was served, so it comes back confirmed at its likelihood.
  const MapObject& migrated = *m->objects.find(ObjectId{3});
  EXPECT_NEAR(migrated.belief.probability(), 0.6, 1e-12);
  EXPECT_TRUE(migrated.belief.confirmed());
  MapObject before_the_filter = chair;
  before_the_filter.belief = migrated.belief;
  before_the_filter.seen_apart.clear();
  before_the_filter.last_changed_map_version = 1;  // from its logged creation: the map version 1
  expectSameObject(migrated, before_the_filter);
  ASSERT_EQ(m->changes.size(), 1u);
  EXPECT_FALSE(m->changes.front().confirms) << "its logged state is tentative: nothing confirmed it";
  EXPECT_TRUE(m->robots.empty());
  MapCommit next;
  next.counters = {2, 3, 0, 4, 2.5, 1.7e9 + 6};
  next.robots = {{"robot-a", {1, 0, 2.5, 1.7e9 + 6}}};
  next.changes = {change(StoredChange::Kind::kUpdated, 2, chair)};
  next.changes.front().confirms = true;
  ASSERT_TRUE((*store)->commit("kitchen", next).ok());
  const auto reloaded = (*store)->loadMap("kitchen", 10);
  ASSERT_TRUE(reloaded.ok()) << reloaded.status();
  EXPECT_EQ(reloaded->robots.size(), 1u);
  ASSERT_EQ(reloaded->changes.size(), 2u);
  EXPECT_TRUE(reloaded->changes.back().confirms) << "the migrated file keeps which change confirmed its object";
  EXPECT_EQ(integrityOf(path), "ok");
}

// Before schema 5 the log did not say which change confirmed an object: the
// migration marks each object's first creation or update logged confirmed.
TEST(MapStore, MigratingMarksTheChangeThatConfirmedEachObject) {
  // Schema 4 (fixtures/README.md): a mug created tentative, updated to
  // confirmed, updated again, removed; a ghost created and removed.
  const std::string path = fixtureCopy("schema4.db");
  auto store = MapStore::open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  auto m = (*store)->loadMap("kitchen", 100);
  ASSERT_TRUE(m.ok()) << m.status();
  std::vector<bool> confirms;
  for (const StoredChange& c : m->changes) confirms.push_back(c.confirms);
  EXPECT_EQ(confirms, (std::vector<bool>{false, false, true, false, false, false}))
      << "the mug's first confirmed update, never a removal, never the ghost";
}

TEST_P(MapStoreTest, CommitsReplaceAndRemoveObjectsAndTheLogIsBounded) {
  const std::string path = location("log.db");
  StoreOptions options;
  options.change_log_retention = 10;
  auto store = MapStore::open(path, options);
  ASSERT_TRUE(store.ok());
  ASSERT_TRUE((*store)->createMap("m", "", 0).ok());
  MapObject o = sampleObject(1, "Chair");
  for (std::uint64_t v = 1; v <= 200; ++v) {
    o.version = v;
    MapCommit commit;
    commit.counters.map_version = v;
    commit.counters.next_object_id = 2;
    commit.upserts = {&o};
    commit.changes = {change(StoredChange::Kind::kUpdated, v, o)};
    ASSERT_TRUE((*store)->commit("m", commit).ok());
  }
  auto loaded = (*store)->loadMap("m", 1000);
  ASSERT_TRUE(loaded.ok());
  EXPECT_EQ(loaded->objects.find(ObjectId{1})->version, 200u);
  // At least the retention is kept, and the trimming bounds the rest.
  EXPECT_GE(loaded->changes.size(), 10u);
  EXPECT_LT(loaded->changes.size(), 10u + 64u + 1u);
  EXPECT_EQ(loaded->changes.back().map_version, 200u);
  EXPECT_EQ((*store)->loadMap("m", 5)->changes.front().map_version, 196u) << "the newest 5";
  EXPECT_EQ((*store)->loadMap("m", 3)->changes.size(), 3u) << "the newest 3";

  MapCommit removal;
  removal.counters.map_version = 201;
  removal.counters.next_object_id = 2;
  removal.removed = {ObjectId{1}};
  removal.changes = {change(StoredChange::Kind::kRemoved, 201, o)};
  ASSERT_TRUE((*store)->commit("m", removal).ok());
  EXPECT_TRUE((*store)->loadMap("m", 0)->objects.empty());
  EXPECT_EQ(rowsOf(path, "object_clouds"), 0) << "a removed object's cloud goes with it";

  ASSERT_TRUE((*store)->commit("m", MapCommit{{202, 0, 0, 3}, {&o}, {}, {}, {}}).ok());
  EXPECT_EQ(rowsOf(path, "object_clouds"), 1);
  ASSERT_TRUE((*store)->deleteMap("m").ok());
  EXPECT_EQ((*store)->loadMap("m", 0).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(rowsOf(path, "object_clouds"), 0) << "and so do a deleted map's";
}

StoredTransition transition(std::uint64_t subscription, std::uint64_t version, const MapObject& a, const MapObject* b) {
  StoredTransition t;
  t.kind = version % 2 ? StoredTransition::Kind::kEnter : StoredTransition::Kind::kExit;
  t.subscription = subscription;
  t.map_version = version;
  t.subject_id = a.id;
  t.subject = a;
  t.subject->cloud = {};
  if (b) {
    t.reference_id = b->id;
    t.reference = *b;
    t.reference->cloud = {};
  }
  t.robot_id = "robot-a";
  t.timestamp_s = 0.5 * static_cast<double>(version);
  t.recorded_unix_s = 1.7e9;
  return t;
}

TEST_P(MapStoreTest, SubscriptionsAndTheirTransitionsSurviveAReopenAndGoWithTheLogsVersions) {
  const std::string path = location("subscriptions.db");
  StoreOptions options;
  options.change_log_retention = 10;
  MapObject mug = sampleObject(1, "Mug"), table = sampleObject(2, "Table");
  {
    auto store = MapStore::open(path, options);
    ASSERT_TRUE(store.ok());
    ASSERT_TRUE((*store)->createMap("m", "", 0).ok());
    ASSERT_TRUE((*store)->addSubscription("m", {1, "mug-on-table", std::string("\x08\x02\0", 3), 0, 1.7e9}).ok());
    ASSERT_TRUE((*store)->addSubscription("m", {2, "mugs", "def", 0, 1.7e9}).ok());
    EXPECT_FALSE((*store)->addSubscription("m", {3, "mugs", "other", 0, 1.7e9}).ok()) << "names are unique";
    for (std::uint64_t v = 1; v <= 200; ++v) {
      mug.version = v;
      MapCommit commit;
      commit.counters.map_version = v;
      commit.counters.next_object_id = 3;
      commit.upserts = {&mug};
      commit.changes = {change(StoredChange::Kind::kUpdated, v, mug)};
      commit.transitions = {transition(1, v, mug, &table), transition(2, v, mug, nullptr)};
      ASSERT_TRUE((*store)->commit("m", commit).ok());
    }
    ASSERT_TRUE((*store)->deleteSubscription("m", 2).ok());
    EXPECT_EQ((*store)->deleteSubscription("m", 2).code(), StatusCode::kNotFound);
  }
  auto store = MapStore::open(path, options);
  ASSERT_TRUE(store.ok());
  auto loaded = (*store)->loadMap("m", 1000);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  ASSERT_EQ(loaded->subscriptions.size(), 1u);
  const StoredSubscription& s = loaded->subscriptions[0];
  EXPECT_EQ(s.id, 1u);
  EXPECT_EQ(s.name, "mug-on-table");
  EXPECT_EQ(s.definition, std::string("\x08\x02\0", 3)) << "a definition is bytes, NULs included";
  // Transitions are kept for the versions the trimmed log holds, and the
  // deleted subscription's are gone.
  ASSERT_FALSE(loaded->transitions.empty());
  EXPECT_EQ(loaded->transitions.front().map_version, loaded->changes.front().map_version);
  EXPECT_EQ(loaded->transitions.size(), loaded->changes.size());
  const StoredTransition& last = loaded->transitions.back();
  EXPECT_EQ(last.subscription, 1u);
  EXPECT_EQ(last.map_version, 200u);
  EXPECT_EQ(last.kind, StoredTransition::Kind::kExit);
  EXPECT_EQ(last.subject_id, ObjectId{1});
  ASSERT_TRUE(last.reference_id && last.subject && last.reference);
  EXPECT_EQ(*last.reference_id, ObjectId{2});
  expectSameObject(*last.reference, table, /*with_cloud=*/false);
  EXPECT_EQ(last.subject->version, 200u);
  EXPECT_EQ((*store)->loadMap("m", 5)->transitions.size(), 5u) << "those of the newest 5 versions";
  ASSERT_TRUE((*store)->deleteMap("m").ok());
  EXPECT_EQ(rowsOf(path, "subscriptions"), 0);
  EXPECT_EQ(rowsOf(path, "transitions"), 0);
}

TEST_P(MapStoreTest, AFailedCommitStoresNothing) {
  const std::string path = location("atomic.db");
  auto store = MapStore::open(path);
  ASSERT_TRUE(store.ok());
  ASSERT_TRUE((*store)->createMap("m", "", 0).ok());
  const MapObject o = sampleObject(1, "Chair");
  MapCommit bad;
  bad.counters.map_version = 1;
  bad.counters.next_object_id = 2;
  bad.upserts = {&o};
  // The map "ghost" does not exist: its object row breaks the foreign key,
  // so the whole commit fails and nothing is stored.
  EXPECT_FALSE((*store)->commit("ghost", bad).ok());
  MapCommit counters_only;
  EXPECT_EQ((*store)->commit("ghost", counters_only).code(), StatusCode::kNotFound);
  EXPECT_TRUE((*store)->loadMap("m", 0)->objects.empty());
  EXPECT_TRUE((*store)->loadAll(0)->size() == 1u);
}

TEST_P(MapStoreTest, ABackupIsAConsistentCopyThatOpensAsTheSameMap) {
  const std::string path = location("live.db"), copy = tempPath("backup.db");
  auto store = MapStore::open(path);
  ASSERT_TRUE(store.ok());
  ASSERT_TRUE((*store)->createMap("m", "", 0).ok());
  const MapObject o = sampleObject(4, "Table");
  MapCommit commit;
  commit.counters.map_version = 1;
  commit.counters.next_object_id = 5;
  commit.upserts = {&o};
  ASSERT_TRUE((*store)->commit("m", commit).ok());
  ASSERT_TRUE((*store)->backupTo(copy).ok());
  auto backup = MapStore::open(copy);
  ASSERT_TRUE(backup.ok()) << backup.status();
  auto m = (*backup)->loadMap("m", 0);
  ASSERT_TRUE(m.ok());
  expectSameObject(*m->objects.find(ObjectId{4}), o);
}

TEST(MapStore, RefusesFilesItCannotUseWithAClearMessage) {
  const std::string garbage = tempPath("garbage.db");
  {
    std::ofstream out(garbage, std::ios::binary);
    for (int i = 0; i < 4096; ++i) out.put(static_cast<char>(i * 7));
  }
  auto not_db = MapStore::open(garbage);
  EXPECT_EQ(not_db.status().code(), StatusCode::kDataLoss);
  EXPECT_THAT(not_db.status().message(), HasSubstr(garbage));
  EXPECT_THAT(not_db.status().message(), HasSubstr("not a semmap database or is damaged"));

  auto no_dir = MapStore::open("/nonexistent-dir/semmap.db");
  EXPECT_EQ(no_dir.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(no_dir.status().message(), HasSubstr("directory /nonexistent-dir does not exist"));
}

TEST_P(MapStoreTest, RefusesADatabaseOfANewerSchema) {
  const std::string newer = location("newer.db");
  ASSERT_TRUE(MapStore::open(newer).ok());
  {
    auto db = Database::open(newer);
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE(db->exec("UPDATE schema_version SET version = 99").ok());
  }
  auto too_new = MapStore::open(newer);
  EXPECT_EQ(too_new.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(too_new.status().message(), HasSubstr("schema version 99, written by a newer semmap"));
}

TEST_P(MapStoreTest, ADamagedBlobIsDataLossNotACrash) {
  const std::string path = location("blob.db");
  {
    auto store = MapStore::open(path);
    ASSERT_TRUE(store.ok());
    ASSERT_TRUE((*store)->createMap("m", "", 0).ok());
    const MapObject o = sampleObject(1, "Chair");
    MapCommit commit;
    commit.counters.next_object_id = 2;
    commit.upserts = {&o};
    ASSERT_TRUE((*store)->commit("m", commit).ok());
  }
  ASSERT_TRUE(setBlob(path, "UPDATE object_clouds SET cloud = ?1", {5, 0, 0, 0, 1}));
  auto store = MapStore::open(path);
  ASSERT_TRUE(store.ok());
  auto loaded = (*store)->loadMap("m", 0);
  EXPECT_EQ(loaded.status().code(), StatusCode::kDataLoss);
  EXPECT_THAT(loaded.status().message(), HasSubstr("damaged point cloud blob"));

  {
    auto db = Database::open(path);
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE(db->exec("DELETE FROM object_clouds").ok());
  }
  loaded = (*store)->loadMap("m", 0);
  EXPECT_EQ(loaded.status().code(), StatusCode::kDataLoss);
  EXPECT_THAT(loaded.status().message(), HasSubstr("object 1 has no stored point cloud"));
}

// A map of `count` objects with ids 1, 3, 5, ... (gaps, as deletions leave
// them), each cloud as long as its id so that every one differs.
std::vector<MapObject> storeSpacedObjects(MapStore& store, const std::string& map, std::size_t count) {
  std::vector<MapObject> objects;
  for (std::size_t i = 0; i < count; ++i) {
    MapObject o = sampleObject(2 * i + 1, i % 2 ? "Mug" : "Chair");
    o.cloud.points.assign(o.id.value, Eigen::Vector3f(0.5f * static_cast<float>(i), 1.0f, 0.25f));
    o.cloud.observations.assign(o.id.value, static_cast<std::uint32_t>(i + 1));
    o.cloud.contradictions.assign(o.id.value, static_cast<std::uint32_t>(i % 3));
    objects.push_back(std::move(o));
  }
  EXPECT_TRUE(store.createMap(map, "", 0).ok());
  MapCommit commit;
  commit.counters.next_object_id = 2 * count + 1;
  for (const MapObject& o : objects) commit.upserts.push_back(&o);
  EXPECT_TRUE(store.commit(map, commit).ok());
  return objects;
}

TEST_P(MapStoreTest, ObjectsLoadWithoutCloudsAndTheCloudsFollowInBatchesInIdOrder) {
  auto store = MapStore::open(location("later.db"));
  ASSERT_TRUE(store.ok());
  const std::vector<MapObject> stored = storeSpacedObjects(**store, "kitchen", 7);
  storeSpacedObjects(**store, "other", 2);  // another map's objects are not this one's

  auto maps = (*store)->loadAll(0, CloudLoading::kLater);
  ASSERT_TRUE(maps.ok()) << maps.status();
  ASSERT_EQ(maps->size(), 2u);
  const StoredMap& m = maps->front();
  ASSERT_EQ(m.name, "kitchen");
  EXPECT_TRUE(m.clouds_deferred);
  ASSERT_EQ(m.objects.size(), stored.size());
  for (const MapObject& o : stored) {
    const MapObject* loaded = m.objects.find(o.id);
    ASSERT_NE(loaded, nullptr);
    expectSameObject(*loaded, o, /*with_cloud=*/false);
    EXPECT_EQ(loaded->cloud.size(), 0u);
  }
  EXPECT_FALSE((*store)->loadMap("kitchen", 0)->clouds_deferred) << "the default reads clouds with the objects";

  std::vector<std::size_t> batch_sizes;
  std::vector<MapStore::CloudBatch::value_type> clouds;
  for (ObjectId after{0};;) {
    auto batch = (*store)->loadCloudBatch("kitchen", after, 3);
    ASSERT_TRUE(batch.ok()) << batch.status();
    if (batch->empty()) break;
    batch_sizes.push_back(batch->size());
    after = batch->back().first;
    for (auto& entry : *batch) clouds.push_back(std::move(entry));
  }
  EXPECT_EQ(batch_sizes, (std::vector<std::size_t>{3, 3, 1}));
  ASSERT_EQ(clouds.size(), stored.size());
  for (std::size_t i = 0; i < stored.size(); ++i) {
    EXPECT_EQ(clouds[i].first, stored[i].id);
    EXPECT_EQ(clouds[i].second.points, stored[i].cloud.points);
    EXPECT_EQ(clouds[i].second.observations, stored[i].cloud.observations);
    EXPECT_EQ(clouds[i].second.contradictions, stored[i].cloud.contradictions);
  }
}

TEST_P(MapStoreTest, CloudsAreReadByIdAndInBatchesResumedAfterAnId) {
  auto store = MapStore::open(location("clouds-of.db"));
  ASSERT_TRUE(store.ok());
  const std::vector<MapObject> stored = storeSpacedObjects(**store, "kitchen", 5);
  storeSpacedObjects(**store, "other", 2);
  auto expectStored = [&](const MapStore::CloudBatch::value_type& got, const MapObject& want) {
    EXPECT_EQ(got.first, want.id);
    EXPECT_EQ(got.second.points, want.cloud.points);
    EXPECT_EQ(got.second.observations, want.cloud.observations);
    EXPECT_EQ(got.second.contradictions, want.cloud.contradictions);
  };

  const ObjectId missing{stored.back().id.value + 100};
  auto some = (*store)->loadCloudsOf("kitchen", {stored[3].id, missing, stored[0].id});
  ASSERT_TRUE(some.ok()) << some.status();
  ASSERT_EQ(some->size(), 2u) << "an id without a stored cloud is left out";
  expectStored((*some)[0], stored[3]);
  expectStored((*some)[1], stored[0]);
  auto none = (*store)->loadCloudsOf("other", {stored[3].id});  // "other" holds objects 1 and 3 only
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->empty()) << "another map's objects are not this one's";
  EXPECT_TRUE((*store)->loadCloudsOf("kitchen", {})->empty());

  auto first = (*store)->loadCloudBatch("kitchen", ObjectId{0}, 2);
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_EQ(first->size(), 2u);
  expectStored((*first)[1], stored[1]);
  auto rest = (*store)->loadCloudBatch("kitchen", first->back().first, 10);
  ASSERT_TRUE(rest.ok());
  ASSERT_EQ(rest->size(), 3u) << "resumed after the last id read: objects 3 to 5";
  for (std::size_t i = 0; i < rest->size(); ++i) expectStored((*rest)[i], stored[i + 2]);
  EXPECT_TRUE((*store)->loadCloudBatch("kitchen", stored.back().id, 10)->empty());
  EXPECT_EQ((*store)->loadCloudBatch("kitchen", ObjectId{0}, 0).status().code(), StatusCode::kInvalidArgument);
}

TEST_P(MapStoreTest, ADamagedCloudFoundLaterIsDataLossNamingItsObject) {
  const std::string path = location("later-blob.db");
  {
    auto store = MapStore::open(path);
    ASSERT_TRUE(store.ok());
    storeSpacedObjects(**store, "m", 4);
  }
  ASSERT_TRUE(setBlob(path, "UPDATE object_clouds SET cloud = ?1 WHERE id = 5", {5, 0, 0, 0, 1}));
  auto store = MapStore::open(path);
  ASSERT_TRUE(store.ok());
  ASSERT_TRUE((*store)->loadMap("m", 0, CloudLoading::kLater).ok()) << "the objects themselves are intact";
  std::size_t taken = 0;
  Status loaded = Status::Ok();
  for (ObjectId after{0}; loaded.ok();) {
    auto batch = (*store)->loadCloudBatch("m", after, 1);
    loaded = batch.status();
    if (!batch.ok() || batch->empty()) break;
    taken += batch->size();
    after = batch->back().first;
  }
  EXPECT_EQ(loaded.code(), StatusCode::kDataLoss);
  EXPECT_THAT(loaded.message(), HasSubstr("object 5"));
  EXPECT_THAT(loaded.message(), HasSubstr("damaged point cloud blob"));
  EXPECT_EQ(taken, 2u) << "objects 1 and 3 came before it";
}

}  // namespace
}  // namespace semmap::storage

namespace semmap::storage {
namespace {

// The PostgreSQL backend's own behaviour: what SQLite has no counterpart of.
class PostgresStoreTest : public MapStoreTest {};
INSTANTIATE_TEST_SUITE_P(Backends, PostgresStoreTest, ::testing::Values(Backend::kPostgres),
                         [](const ::testing::TestParamInfo<Backend>&) { return "Postgres"; });

TEST_P(PostgresStoreTest, APasswordInTheUrlIsRefusedAndAnUnreachableServerIsUnavailable) {
  auto with_password = MapStore::open("postgresql://semmap:secret@127.0.0.1:1/maps");
  EXPECT_EQ(with_password.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(with_password.status().message(), HasSubstr("PGPASSWORD"));
  EXPECT_THAT(with_password.status().message(), Not(HasSubstr("secret")));
  auto as_parameter = MapStore::open("postgresql://127.0.0.1:1/maps?password=secret");
  EXPECT_EQ(as_parameter.status().code(), StatusCode::kInvalidArgument);
  auto malformed = MapStore::open("postgresql://127.0.0.1:1/maps?no_such_option=1");
  EXPECT_EQ(malformed.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(malformed.status().message(), HasSubstr("no_such_option"));
  // Port 1 on loopback: nothing listens.
  auto unreachable = MapStore::open("postgresql://127.0.0.1:1/maps?connect_timeout=2");
  EXPECT_EQ(unreachable.status().code(), StatusCode::kUnavailable);
  EXPECT_THAT(unreachable.status().message(),
              HasSubstr("cannot connect to PostgreSQL at postgresql://127.0.0.1:1/maps"));
}

TEST_P(PostgresStoreTest, OneStoreWritesADatabaseSchemaAtATime) {
  const std::string path = location("alone");
  auto first = MapStore::open(path);
  ASSERT_TRUE(first.ok()) << first.status();
  StoreOptions no_wait;
  no_wait.lock_wait_s = 0.3;
  const auto started = std::chrono::steady_clock::now();
  auto second = MapStore::open(path, no_wait);
  EXPECT_GE(std::chrono::steady_clock::now() - started, std::chrono::milliseconds(200)) << "it waited for the lock";
  EXPECT_EQ(second.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(second.status().message(), HasSubstr("in use by another semmapd"));
  auto elsewhere = MapStore::open(location("other"));
  EXPECT_TRUE(elsewhere.ok()) << "another schema of the same database is another store: " << elsewhere.status();
  first->reset();
  auto after = MapStore::open(path);
  EXPECT_TRUE(after.ok()) << "the lock goes with its connection: " << after.status();
}

TEST_P(PostgresStoreTest, ALostConnectionIsUnavailableThenTheStoreReconnectsAndHoldsItsLockAgain) {
  const std::string path = location("reconnect"), schema = schemaOf("reconnect");
  auto store = MapStore::open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_TRUE((*store)->createMap("m", "", 0).ok());
  auto admin = Database::open(postgresTestUrl());
  ASSERT_TRUE(admin.ok());
  ASSERT_TRUE(
      admin->exec("SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE application_name = '" + schema + "'")
          .ok());
  const MapObject o = sampleObject(1, "Chair");
  MapCommit commit;
  commit.counters.map_version = 1;
  commit.counters.next_object_id = 2;
  commit.upserts = {&o};
  const Status lost = (*store)->commit("m", commit);
  if (!lost.ok()) {
    EXPECT_EQ(lost.code(), StatusCode::kUnavailable) << lost;
    EXPECT_THAT(lost.message(), HasSubstr("was lost"));
  }
  ASSERT_TRUE((*store)->commit("m", commit).ok()) << "the next call reconnects";
  auto loaded = (*store)->loadMap("m", 0);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->counters.map_version, 1u);
  expectSameObject(*loaded->objects.find(ObjectId{1}), o);
  StoreOptions no_wait;
  no_wait.lock_wait_s = 0;
  EXPECT_EQ(MapStore::open(path, no_wait).status().code(), StatusCode::kFailedPrecondition)
      << "the reconnected store holds the database again";
}

StoreOptions sharedAt(const std::string& address) {
  StoreOptions o;
  o.lease_address = address;
  return o;
}

MapCommit frameCommit(std::uint64_t version, const MapObject& o) {
  MapCommit c;
  c.counters.map_version = version;
  c.counters.frames_applied = version;
  c.counters.next_object_id = o.id.value + 1;
  c.upserts = {&o};
  c.changes = {change(version == 1 ? StoredChange::Kind::kCreated : StoredChange::Kind::kUpdated, version, o)};
  return c;
}

TEST_P(PostgresStoreTest, SharedStoresWriteOnlyTheMapsTheyLeaseAndALeaseGoesWithItsHolder) {
  const std::string path = location("shared");
  auto a = MapStore::open(path, sharedAt("10.0.0.1:50051"));
  ASSERT_TRUE(a.ok()) << a.status();
  auto b = MapStore::open(path, sharedAt("10.0.0.2:50051"));
  ASSERT_TRUE(b.ok()) << "shared stores open one database together: " << b.status();
  ASSERT_TRUE((*a)->createMap("kitchen", "", 0).ok());
  ASSERT_TRUE((*b)->createMap("hall", "", 0).ok());
  EXPECT_TRUE((*a)->leases("kitchen"));
  EXPECT_FALSE((*a)->leases("hall"));
  EXPECT_EQ((*b)->createMap("kitchen", "", 0).code(), StatusCode::kAlreadyExists);

  EXPECT_FALSE(*(*b)->leaseMap("kitchen")) << "a live holder keeps its map";
  EXPECT_EQ((*b)->leaseHolder("kitchen")->value_or("none"), "10.0.0.1:50051");
  EXPECT_EQ((*a)->leaseHolder("hall")->value_or("none"), "10.0.0.2:50051");
  const MapObject o = sampleObject(1, "Chair");
  const Status refused = (*b)->commit("kitchen", frameCommit(1, o));
  EXPECT_EQ(refused.code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(refused.message(), HasSubstr("does not lease map 'kitchen'"));
  EXPECT_EQ((*b)->deleteMap("kitchen").code(), StatusCode::kFailedPrecondition);
  ASSERT_TRUE((*a)->commit("kitchen", frameCommit(1, o)).ok());

  a->reset();  // its connection ends, and its leases with it, once its server process has gone
  bool gone = false;
  for (int i = 0; i < 250 && !gone; ++i) {
    gone = !(*b)->leaseHolder("kitchen")->has_value();
    if (!gone) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_TRUE(gone) << "a dead holder's record is not believed";
  ASSERT_TRUE(*(*b)->leaseMap("kitchen"));
  EXPECT_EQ((*b)->leaseHolder("kitchen")->value_or("none"), "10.0.0.2:50051");
  ASSERT_TRUE((*b)->commit("kitchen", frameCommit(2, o)).ok()) << "the new holder goes on";
  EXPECT_EQ((*b)->loadMap("kitchen", 10)->counters.map_version, 2u);
  ASSERT_TRUE((*b)->releaseMap("kitchen").ok());
  EXPECT_FALSE((*b)->leases("kitchen"));
  EXPECT_FALSE((*b)->leaseHolder("kitchen")->has_value());
  EXPECT_EQ(MapStore::open(tempPath("alone.db"), sharedAt("x:1")).status().code(), StatusCode::kInvalidArgument)
      << "an SQLite file is never shared";
}

TEST_P(PostgresStoreTest, AFollowerReadsTheLogAfterItsVersionAndHearsOfEachCommit) {
  const std::string path = location("follow");
  auto writer = MapStore::open(path, sharedAt("w:1"));
  ASSERT_TRUE(writer.ok()) << writer.status();
  StoreOptions follower_options = sharedAt("f:1");
  auto follower = MapStore::open(path, follower_options);
  ASSERT_TRUE(follower.ok());
  auto listener = CommitListener::open(path);
  ASSERT_TRUE(listener.ok()) << listener.status();
  ASSERT_TRUE((*listener)->wait(std::chrono::milliseconds(0)).ok()) << "listening from now on";
  ASSERT_TRUE((*writer)->createMap("kitchen", "", 0).ok());
  MapObject o = sampleObject(1, "Chair");
  for (std::uint64_t v = 1; v <= 3; ++v) {
    o.version = v;
    ASSERT_TRUE((*writer)->commit("kitchen", frameCommit(v, o)).ok());
  }
  std::set<std::string> heard;
  for (int i = 0; i < 20 && heard.empty(); ++i) heard = *(*listener)->wait(std::chrono::milliseconds(100));
  EXPECT_EQ(heard, std::set<std::string>{"kitchen"});

  auto tail = (*follower)->loadTail("kitchen", 1, 100);
  ASSERT_TRUE(tail.ok()) << tail.status();
  EXPECT_FALSE(tail->gap);
  EXPECT_EQ(tail->counters.map_version, 3u);
  ASSERT_EQ(tail->changes.size(), 2u);
  EXPECT_EQ(tail->changes[0].map_version, 2u);
  EXPECT_EQ(tail->changes[1].object->version, 3u);
  EXPECT_TRUE((*follower)->loadTail("kitchen", 3, 100)->changes.empty()) << "nothing after the newest";
  EXPECT_TRUE((*follower)->loadTail("kitchen", 0, 1)->gap) << "more than it may read: load the map instead";
  EXPECT_EQ((*follower)->loadTail("nowhere", 0, 100).status().code(), StatusCode::kNotFound);
}

TEST_P(PostgresStoreTest, AHolderWhoseConnectionWasCutLosesTheMapsOthersTookMeanwhile) {
  const std::string path = location("cut"), schema = schemaOf("cut");
  auto a = MapStore::open(path, sharedAt("a:1"));
  ASSERT_TRUE(a.ok());
  ASSERT_TRUE((*a)->createMap("kitchen", "", 0).ok());
  ASSERT_TRUE((*a)->createMap("hall", "", 0).ok());
  auto admin = Database::open(postgresTestUrl());
  ASSERT_TRUE(admin.ok());
  ASSERT_TRUE(
      admin->exec("SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE application_name = '" + schema + "'")
          .ok());
  auto b = MapStore::open(path, sharedAt("b:1"));
  ASSERT_TRUE(b.ok());
  for (int i = 0; i < 50 && !*(*b)->leaseMap("kitchen"); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_TRUE((*b)->leases("kitchen")) << "the cut holder's session ended";
  const MapObject o = sampleObject(1, "Chair");
  // The taken map first: the call that finds the connection gone and the
  // one that reconnects must both be refused, never written.
  for (int attempt = 0; attempt < 2; ++attempt) {
    const Status s = (*a)->commit("kitchen", frameCommit(1, o));
    EXPECT_FALSE(s.ok()) << "attempt " << attempt << ": the cut holder wrote a map another store leases";
    if (attempt == 1) EXPECT_EQ(s.code(), StatusCode::kFailedPrecondition) << s;
  }
  EXPECT_FALSE((*a)->leases("kitchen"));
  EXPECT_EQ((*b)->loadMap("kitchen", 0)->counters.map_version, 0u) << "nothing of the refused commits is stored";
  const Status s = (*a)->commit("hall", frameCommit(1, o));
  EXPECT_TRUE(s.ok()) << "the map nobody took is leased again: " << s;
  EXPECT_EQ((*a)->leaseHolder("kitchen")->value_or("none"), "b:1");
}

TEST_P(PostgresStoreTest, ASharedAndAnUnsharedStoreRefuseEachOthersDatabase) {
  const std::string fleet = location("fleet"), alone = location("alone");
  StoreOptions quick = sharedAt("a:1");
  quick.lock_wait_s = 0;
  auto member = MapStore::open(fleet, quick);
  ASSERT_TRUE(member.ok()) << member.status();
  StoreOptions unshared;
  unshared.lock_wait_s = 0;
  auto intruder = MapStore::open(fleet, unshared);
  EXPECT_EQ(intruder.status().code(), StatusCode::kFailedPrecondition);
  auto single = MapStore::open(alone, unshared);
  ASSERT_TRUE(single.ok()) << single.status();
  auto joiner = MapStore::open(alone, quick);
  EXPECT_EQ(joiner.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(joiner.status().message(), HasSubstr("writes it alone"));
}

TEST_P(PostgresStoreTest, ASharedStoreBacksUpAndACreateThatFailsLeavesNoLease) {
  const std::string path = location("backup");
  auto a = MapStore::open(path, sharedAt("a:1"));
  ASSERT_TRUE(a.ok());
  ASSERT_TRUE((*a)->createMap("kitchen", "", 0).ok());
  const MapObject o = sampleObject(1, "Chair");
  ASSERT_TRUE((*a)->commit("kitchen", frameCommit(1, o)).ok());
  const std::string copy = tempPath("fleet-backup.db");
  ASSERT_TRUE((*a)->backupTo(copy).ok()) << "a fleet member backs up like any store";
  auto backup = MapStore::open(copy);
  ASSERT_TRUE(backup.ok()) << backup.status();
  EXPECT_EQ((*backup)->loadMap("kitchen", 0)->counters.map_version, 1u);

  a->reset();
  auto b = MapStore::open(path, sharedAt("b:1"));
  ASSERT_TRUE(b.ok());
  Status created = Status::Ok();
  for (int i = 0; i < 250; ++i) {  // until a's session is gone: then the lease is free but the map exists
    created = (*b)->createMap("kitchen", "", 0);
    if (created.message().find("being created or written") == std::string::npos) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(created.code(), StatusCode::kAlreadyExists) << created;
  EXPECT_FALSE((*b)->leases("kitchen")) << "the lease a failed create took is given back";
  EXPECT_FALSE((*b)->leaseHolder("kitchen")->has_value());
}

// A fresh schema in semmap_postgis, a database of the test cluster with the
// postgis extension (made on first use); NOT_FOUND when the cluster has no
// PostGIS to install (deploy/install-deps.sh installs it).
StatusOr<std::string> postgisLocation(const std::string& schema) {
  const std::string base = postgresTestUrl();
  SEMMAP_ASSIGN_OR_RETURN(Database admin, Database::open(base));
  SEMMAP_ASSIGN_OR_RETURN(Statement available,
                          admin.prepare("SELECT 1 FROM pg_available_extensions WHERE name = 'postgis'"));
  SEMMAP_ASSIGN_OR_RETURN(const bool has_postgis, available.step());
  if (!has_postgis) return Status::NotFound("the test cluster has no PostGIS (postgresql-15-postgis-3)");
  SEMMAP_ASSIGN_OR_RETURN(Statement exists,
                          admin.prepare("SELECT 1 FROM pg_database WHERE datname = 'semmap_postgis'"));
  SEMMAP_ASSIGN_OR_RETURN(const bool made, exists.step());
  if (!made) SEMMAP_RETURN_IF_ERROR(admin.exec("CREATE DATABASE semmap_postgis"));
  const std::string database = base + (base.find('?') == std::string::npos ? "?" : "&") + "dbname=semmap_postgis";
  SEMMAP_ASSIGN_OR_RETURN(Database gis, Database::open(database));
  SEMMAP_RETURN_IF_ERROR(gis.exec("CREATE EXTENSION IF NOT EXISTS postgis SCHEMA public; DROP SCHEMA IF EXISTS " +
                                  schema + " CASCADE; CREATE SCHEMA " + schema));
  return database + "&options=-csearch_path%3D" + schema;
}

// The rows of object_footprints, "id label WKT" each, in id order.
std::vector<std::string> footprintRows(const std::string& location) {
  std::vector<std::string> rows;
  auto db = Database::open(location);
  if (!db.ok()) return {db.status().toString()};
  auto s = db->prepare("SELECT id, label, public.ST_AsText(footprint) FROM object_footprints ORDER BY id");
  if (!s.ok()) return {s.status().toString()};
  while (*s->step()) rows.push_back(std::to_string(s->columnInt(0)) + " " + s->columnText(1) + " " + s->columnText(2));
  return rows;
}

TEST_P(PostgresStoreTest, WithPostgisTheFootprintsAreGeometryWithASpatialIndex) {
  auto path = postgisLocation(schemaOf("postgis"));
  if (!path.ok() && path.status().code() == StatusCode::kNotFound) GTEST_SKIP() << path.status();
  ASSERT_TRUE(path.ok()) << path.status();
  MapObject chair = sampleObject(1, "Chair"), mug = sampleObject(5, "Mug");
  mug.shapes.footprint = {{1.5, 2.0}, {1.6, 2.0}, {1.5, 2.1}};
  MapObject line = sampleObject(7, "Cable");
  line.shapes.footprint = {{0.0, 0.0}, {1.0, 0.0}};  // too few vertices for a polygon: no geometry
  {
    auto store = MapStore::open(*path);
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->createMap("kitchen", "", 0).ok());
    MapCommit commit;
    commit.counters.map_version = 1;
    commit.counters.next_object_id = 8;
    commit.upserts = {&chair, &mug, &line};
    ASSERT_TRUE((*store)->commit("kitchen", commit).ok());
  }
  const std::vector<std::string> expected = {"1 Chair POLYGON((1 2,1.1 2,1 2.1,1 2))",
                                             "5 Mug POLYGON((1.5 2,1.6 2,1.5 2.1,1.5 2))", "7 Cable "};
  EXPECT_EQ(footprintRows(*path), expected);
  auto db = Database::open(*path);
  ASSERT_TRUE(db.ok());
  {
    auto index = db->prepare(
        "SELECT indexdef FROM pg_indexes WHERE tablename = 'object_footprints' AND indexname = "
        "'object_footprints_footprint'");
    ASSERT_TRUE(index.ok() && *index->step());
    EXPECT_THAT(index->columnText(0), HasSubstr("USING gist (footprint)"));
    auto near = db->prepare(
        "SELECT a.label, b.label FROM object_footprints a JOIN object_footprints b ON a.id < b.id "
        "WHERE public.ST_DWithin(a.footprint, b.footprint, 0.5)");
    ASSERT_TRUE(near.ok() && *near->step()) << "the mug is within 0.5 m of the chair, in SQL";
    EXPECT_EQ(near->columnText(0) + " " + near->columnText(1), "Chair Mug");
  }
  // A table dropped (or a database that gained PostGIS) is filled from the objects at open.
  ASSERT_TRUE(db->exec("DROP TABLE object_footprints").ok());
  auto store = MapStore::open(*path);
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ(footprintRows(*path), expected);
  MapCommit removal;
  removal.counters.map_version = 2;
  removal.counters.next_object_id = 8;
  removal.removed = {ObjectId{5}};
  ASSERT_TRUE((*store)->commit("kitchen", removal).ok());
  EXPECT_EQ(footprintRows(*path).size(), 2u) << "a removed object's footprint goes with it";
  ASSERT_TRUE((*store)->deleteMap("kitchen").ok());
  EXPECT_TRUE(footprintRows(*path).empty()) << "and a deleted map's";
}

}  // namespace
}  // namespace semmap::storage
