#include "semmap/storage/map_store.h"

#include <algorithm>
#include <bit>
#include <cstring>
#include <filesystem>
#include <memory>
#include <optional>
#include <set>
#include <utility>
#include <vector>

#include "object_codec.h"
#include "semmap/core/mutex.h"
#include "semmap/storage/sqlite.h"

namespace semmap::storage {
namespace {

// Migration i takes the schema from version i to i + 1; never edit one that
// has shipped, append a new one.
const char* const kMigrations[] = {
    R"sql(
CREATE TABLE maps (
  name TEXT PRIMARY KEY,
  parameters TEXT NOT NULL,
  created_unix_s REAL NOT NULL,
  map_version INTEGER NOT NULL,
  frames_applied INTEGER NOT NULL,
  frames_rejected INTEGER NOT NULL,
  next_object_id INTEGER NOT NULL,
  last_frame_timestamp_s REAL NOT NULL,
  last_update_unix_s REAL NOT NULL
);
CREATE TABLE objects (
  map TEXT NOT NULL REFERENCES maps(name) ON DELETE CASCADE,
  id INTEGER NOT NULL,
  label TEXT NOT NULL,
  version INTEGER NOT NULL,
  likelihood REAL NOT NULL,
  existence_window BLOB NOT NULL,
  label_scores BLOB NOT NULL,
  merges_since_refinement INTEGER NOT NULL,
  total_observations INTEGER NOT NULL,
  first_seen_s REAL NOT NULL,
  last_seen_s REAL NOT NULL,
  seen_by BLOB NOT NULL,
  footprint BLOB NOT NULL,
  obb_center_x REAL NOT NULL, obb_center_y REAL NOT NULL,
  obb_length_m REAL NOT NULL, obb_width_m REAL NOT NULL, obb_yaw_rad REAL NOT NULL,
  centroid_2d_x REAL NOT NULL, centroid_2d_y REAL NOT NULL,
  centroid_3d_x REAL NOT NULL, centroid_3d_y REAL NOT NULL, centroid_3d_z REAL NOT NULL,
  z_min_m REAL NOT NULL, z_max_m REAL NOT NULL,
  point_count INTEGER NOT NULL,
  cloud BLOB NOT NULL,
  PRIMARY KEY (map, id)
) WITHOUT ROWID;
CREATE TABLE changes (
  seq INTEGER PRIMARY KEY AUTOINCREMENT,
  map TEXT NOT NULL REFERENCES maps(name) ON DELETE CASCADE,
  map_version INTEGER NOT NULL,
  kind INTEGER NOT NULL,
  object_id INTEGER NOT NULL,
  object_version INTEGER NOT NULL,
  robot_id TEXT NOT NULL,
  timestamp_s REAL NOT NULL,
  recorded_unix_s REAL NOT NULL,
  object BLOB
);
CREATE INDEX changes_by_map_version ON changes(map, map_version);
)sql",
    R"sql(
CREATE TABLE robots (
  map TEXT NOT NULL REFERENCES maps(name) ON DELETE CASCADE,
  robot_id TEXT NOT NULL,
  frames_applied INTEGER NOT NULL,
  frames_rejected INTEGER NOT NULL,
  last_frame_timestamp_s REAL NOT NULL,
  last_frame_unix_s REAL NOT NULL,
  last_t_map_camera BLOB,  -- 16 float64, row-major; NULL = none yet
  horizontal_fov_rad REAL NOT NULL,
  PRIMARY KEY (map, robot_id)
) WITHOUT ROWID;
)sql",
    // The clouds apart from the objects: most of a large map's bytes, which
    // reading the objects alone (semmapd's start) then never touches.
    R"sql(
CREATE TABLE object_clouds (
  map TEXT NOT NULL REFERENCES maps(name) ON DELETE CASCADE,
  id INTEGER NOT NULL,
  cloud BLOB NOT NULL,
  PRIMARY KEY (map, id)
) WITHOUT ROWID;
INSERT INTO object_clouds (map, id, cloud) SELECT map, id, cloud FROM objects;
ALTER TABLE objects DROP COLUMN cloud;
)sql",
    // The existence filter's state and the objects seen apart from each
    // object; NULL for objects stored before them (readObject derives the
    // state from their likelihood; none were seen apart).
    R"sql(
ALTER TABLE objects ADD COLUMN existence_log_odds REAL;
ALTER TABLE objects ADD COLUMN confirmed INTEGER;
ALTER TABLE objects ADD COLUMN seen_apart BLOB;
)sql",
    // Whether a change confirmed its object (confirmed-only change streams
    // show it as the object's creation); 0 for changes logged before.
    R"sql(
ALTER TABLE changes ADD COLUMN confirms INTEGER NOT NULL DEFAULT 0;
)sql",
    // The map's remembered walls (the mapper's structure memory); NULL for
    // maps stored before: they remember none.
    R"sql(
ALTER TABLE maps ADD COLUMN walls BLOB;
)sql",
    // The map version of each object's last change; for objects stored
    // before, that of its last logged creation or update (NULL when the log
    // no longer holds one).
    R"sql(
ALTER TABLE objects ADD COLUMN last_changed_map_version INTEGER;
UPDATE objects SET last_changed_map_version = last.version
  FROM (SELECT map, object_id, MAX(map_version) AS version FROM changes WHERE kind IN (1, 2)
        GROUP BY map, object_id) AS last
  WHERE last.map = objects.map AND last.object_id = objects.id;
)sql",
    // Standing queries, and the transitions recorded for them (kept for the
    // map versions the change log holds).
    R"sql(
CREATE TABLE subscriptions (
  map TEXT NOT NULL REFERENCES maps(name) ON DELETE CASCADE,
  id INTEGER NOT NULL,
  name TEXT NOT NULL,
  definition BLOB NOT NULL,
  created_map_version INTEGER NOT NULL,
  created_unix_s REAL NOT NULL,
  PRIMARY KEY (map, id),
  UNIQUE (map, name)
) WITHOUT ROWID;
CREATE TABLE transitions (
  seq INTEGER PRIMARY KEY AUTOINCREMENT,
  map TEXT NOT NULL REFERENCES maps(name) ON DELETE CASCADE,
  subscription INTEGER NOT NULL,
  map_version INTEGER NOT NULL,
  kind INTEGER NOT NULL,
  subject_id INTEGER NOT NULL,
  reference_id INTEGER,
  robot_id TEXT NOT NULL,
  timestamp_s REAL NOT NULL,
  recorded_unix_s REAL NOT NULL,
  subject BLOB,
  reference BLOB
);
CREATE INDEX transitions_by_map_version ON transitions(map, map_version);
CREATE INDEX transitions_by_subscription ON transitions(map, subscription);
)sql",
    // Where the map lies on the Earth (georeference.h); NULL: a local map.
    R"sql(
ALTER TABLE maps ADD COLUMN geo_latitude_deg REAL;
ALTER TABLE maps ADD COLUMN geo_longitude_deg REAL;
ALTER TABLE maps ADD COLUMN geo_altitude_m REAL;
ALTER TABLE maps ADD COLUMN geo_x_axis_heading_deg REAL;
)sql",
    // The remembered walls' heights, appended to the walls blob by the
    // codec; a blob written before ends without them and is read as walls
    // as tall as their extent. The version keeps older semmapd from
    // reading the longer blobs as damaged.
    "",
};
constexpr int kMigrationCount = static_cast<int>(std::size(kMigrations));
constexpr int kConfirmsSchema = 5;  // the migration that adds changes.confirms
static_assert(kMigrationCount == kSchemaVersion);
static_assert(std::endian::native == std::endian::little, "stored poses are little-endian float64");

constexpr const char* kObjectColumnsButCloud =
    "id, label, version, likelihood, existence_window, label_scores, merges_since_refinement, total_observations, "
    "first_seen_s, last_seen_s, seen_by, footprint, obb_center_x, obb_center_y, obb_length_m, obb_width_m, "
    "obb_yaw_rad, centroid_2d_x, centroid_2d_y, centroid_3d_x, centroid_3d_y, centroid_3d_z, z_min_m, z_max_m, "
    "point_count";

// Columns NULL in rows stored before schema 4 (the belief, seen_apart) and 7
// (the last change).
constexpr const char* kNullableObjectColumns = ", existence_log_odds, confirmed, seen_apart, last_changed_map_version";

std::int64_t asInt(std::uint64_t v) { return static_cast<std::int64_t>(v); }

// Changes logged before schema 5 do not say which confirmed their object.
// An object stays confirmed once it is, so its first creation or update
// whose logged state is confirmed did: marked, a confirmed-only stream that
// replays the old history still shows every object's creation.
Status markConfirmingChanges(Database& db) {
  SEMMAP_ASSIGN_OR_RETURN(Statement read,
                          db.prepare("SELECT seq, map, object_id, object FROM changes WHERE kind IN (1, 2) AND object "
                                     "IS NOT NULL ORDER BY seq"));
  std::set<std::pair<std::string, std::int64_t>> confirmed;
  std::vector<std::int64_t> confirming;
  for (;;) {
    SEMMAP_ASSIGN_OR_RETURN(const bool row, read.step());
    if (!row) break;
    StatusOr<MapObject> o = codec::decodeObjectWithoutCloud(read.columnBlob(3));
    if (!o.ok()) return o.status().withContext("change log entry " + std::to_string(read.columnInt(0)));
    if (o->belief.confirmed() && confirmed.emplace(read.columnText(1), read.columnInt(2)).second) {
      confirming.push_back(read.columnInt(0));
    }
  }
  SEMMAP_ASSIGN_OR_RETURN(Statement mark, db.prepare("UPDATE changes SET confirms = 1 WHERE seq = ?1"));
  for (const std::int64_t seq : confirming) {
    mark.reset();
    SEMMAP_RETURN_IF_ERROR(mark.bind(1, seq).run());
  }
  return Status::Ok();
}

}  // namespace

struct MapStore::State {
  State(Database d, const StoreOptions& o) : path(d.path()), options(o), db(std::move(d)) {}
  const std::string path;
  const StoreOptions options;
  Mutex mutex;
  Database db SEMMAP_GUARDED_BY(mutex);
  // Prepared once: every write goes through these.
  std::optional<Statement> upsert_object SEMMAP_GUARDED_BY(mutex), delete_object SEMMAP_GUARDED_BY(mutex),
      insert_change SEMMAP_GUARDED_BY(mutex), insert_transition SEMMAP_GUARDED_BY(mutex),
      trim_transitions SEMMAP_GUARDED_BY(mutex), update_counters SEMMAP_GUARDED_BY(mutex),
      trim_changes SEMMAP_GUARDED_BY(mutex), upsert_robot SEMMAP_GUARDED_BY(mutex);
  std::optional<Statement> upsert_cloud SEMMAP_GUARDED_BY(mutex), delete_cloud SEMMAP_GUARDED_BY(mutex),
      update_walls SEMMAP_GUARDED_BY(mutex);
  std::map<std::string, int> commits_since_trim SEMMAP_GUARDED_BY(mutex);  // per map

  // The writers of a commit, a table each; the caller holds the transaction.
  Status writeObjects(const std::string& map, const MapCommit& commit) SEMMAP_REQUIRES(mutex);
  Status writeChanges(const std::string& map, const std::vector<StoredChange>& changes) SEMMAP_REQUIRES(mutex);
  Status writeTransitions(const std::string& map, const std::vector<StoredTransition>& transitions)
      SEMMAP_REQUIRES(mutex);
  Status writeRobots(const std::string& map, const std::map<std::string, RobotCounters>& robots) SEMMAP_REQUIRES(mutex);
  Status writeWalls(const std::string& map, const std::vector<RememberedWall>& walls) SEMMAP_REQUIRES(mutex);
  Status writeGeoreference(const std::string& map, const std::optional<Georeference>& g) SEMMAP_REQUIRES(mutex);
  Status writeCounters(const std::string& map, const MapCounters& k) SEMMAP_REQUIRES(mutex);
  // Every kTrimEveryCommits commits that logged changes.
  Status trimChangeLog(const std::string& map) SEMMAP_REQUIRES(mutex);
  Status prepareStatements() SEMMAP_REQUIRES(mutex);
};

// Trimming scans the retained entries, so it runs every this many commits:
// a map keeps at least `change_log_retention` entries and at most this many
// frames' worth more.
constexpr int kTrimEveryCommits = 64;

MapStore::MapStore(std::unique_ptr<State> state) : state_(std::move(state)) {}
MapStore::~MapStore() = default;

const std::string& MapStore::path() const { return state_->path; }

namespace {

// The file at `path` opened as a database in WAL mode with full syncs.
StatusOr<Database> openDatabase(const std::string& path, const StoreOptions& options) {
  const std::filesystem::path p(path);
  std::error_code ec;
  if (p.has_parent_path() && !std::filesystem::is_directory(p.parent_path(), ec)) {
    return Status::FailedPrecondition("cannot open the database " + path + ": directory " + p.parent_path().string() +
                                      " does not exist");
  }
  if (std::filesystem::is_directory(p, ec)) {
    return Status::FailedPrecondition("cannot open the database " + path + ": it is a directory");
  }
  SEMMAP_ASSIGN_OR_RETURN(Database db, Database::open(path, Database::Mode::kReadWriteCreate, options.vfs));
  // Any read fails here on a file that is not a database.
  SEMMAP_RETURN_IF_ERROR(db.exec("PRAGMA foreign_keys = ON"));
  {
    SEMMAP_ASSIGN_OR_RETURN(Statement mode, db.prepare("PRAGMA journal_mode = WAL"));
    SEMMAP_ASSIGN_OR_RETURN(const bool has_mode, mode.step());
    if (!has_mode || mode.columnText(0) != "wal") {
      return Status::FailedPrecondition("cannot switch " + path + " to WAL mode (is it on a network file system?)");
    }
  }  // a statement left mid-way would block the commits below
  SEMMAP_RETURN_IF_ERROR(db.exec("PRAGMA synchronous = FULL"));
  return db;
}

// Brings the schema of `db` up to kSchemaVersion in one transaction.
Status migrate(Database& db, const std::string& path) {
  SEMMAP_RETURN_IF_ERROR(db.exec("CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL)"));
  int version = 0;
  {
    SEMMAP_ASSIGN_OR_RETURN(Statement read_version, db.prepare("SELECT version FROM schema_version"));
    SEMMAP_ASSIGN_OR_RETURN(const bool has_version, read_version.step());
    if (has_version) version = static_cast<int>(read_version.columnInt(0));
  }
  if (version > kSchemaVersion) {
    return Status::FailedPrecondition(path + " has schema version " + std::to_string(version) +
                                      ", written by a newer semmap (this one reads up to " +
                                      std::to_string(kSchemaVersion) + "); upgrade semmapd or use another --db");
  }
  if (version == kSchemaVersion) return Status::Ok();
  SEMMAP_ASSIGN_OR_RETURN(Database::Transaction migration, db.begin());
  for (int v = version; v < kSchemaVersion; ++v) {
    Status s = db.exec(kMigrations[v]);
    if (s.ok() && v + 1 == kConfirmsSchema) s = markConfirmingChanges(db);
    if (!s.ok()) return s.withContext("migrating " + path + " to schema version " + std::to_string(v + 1));
  }
  SEMMAP_RETURN_IF_ERROR(db.exec("DELETE FROM schema_version"));
  SEMMAP_ASSIGN_OR_RETURN(Statement set_version, db.prepare("INSERT INTO schema_version (version) VALUES (?1)"));
  SEMMAP_RETURN_IF_ERROR(set_version.bind(1, std::int64_t{kSchemaVersion}).run());
  return migration.commit();
}

}  // namespace

// Every write goes through statements prepared here, once.
Status MapStore::State::prepareStatements() {
  Database& d = db;
  SEMMAP_ASSIGN_OR_RETURN(
      upsert_object,
      d.prepare(std::string("INSERT OR REPLACE INTO objects (map, ") + kObjectColumnsButCloud + kNullableObjectColumns +
                ") VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19, "
                "?20, ?21, ?22, ?23, ?24, ?25, ?26, ?27, ?28, ?29, ?30)"));
  SEMMAP_ASSIGN_OR_RETURN(delete_object, d.prepare("DELETE FROM objects WHERE map = ?1 AND id = ?2"));
  SEMMAP_ASSIGN_OR_RETURN(upsert_cloud,
                          d.prepare("INSERT OR REPLACE INTO object_clouds (map, id, cloud) VALUES (?1, ?2, ?3)"));
  SEMMAP_ASSIGN_OR_RETURN(delete_cloud, d.prepare("DELETE FROM object_clouds WHERE map = ?1 AND id = ?2"));
  SEMMAP_ASSIGN_OR_RETURN(
      insert_change,
      d.prepare("INSERT INTO changes (map, map_version, kind, object_id, object_version, robot_id, timestamp_s, "
                "recorded_unix_s, object, confirms) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)"));
  SEMMAP_ASSIGN_OR_RETURN(
      update_counters,
      d.prepare("UPDATE maps SET map_version = ?2, frames_applied = ?3, frames_rejected = ?4, next_object_id = ?5, "
                "last_frame_timestamp_s = ?6, last_update_unix_s = ?7 WHERE name = ?1"));
  // Keep the newest `retention` entries of the map; whole map versions are
  // kept or dropped together.
  SEMMAP_ASSIGN_OR_RETURN(
      trim_changes,
      d.prepare("DELETE FROM changes WHERE map = ?1 AND map_version <= (SELECT map_version FROM changes WHERE map = "
                "?1 ORDER BY map_version DESC, seq DESC LIMIT 1 OFFSET ?2)"));
  SEMMAP_ASSIGN_OR_RETURN(
      insert_transition,
      d.prepare("INSERT INTO transitions (map, subscription, map_version, kind, subject_id, reference_id, robot_id, "
                "timestamp_s, recorded_unix_s, subject, reference) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, "
                "?11)"));
  // Transitions of versions the trimmed change log no longer holds.
  SEMMAP_ASSIGN_OR_RETURN(
      trim_transitions,
      d.prepare("DELETE FROM transitions WHERE map = ?1 AND map_version < COALESCE((SELECT MIN(map_version) FROM "
                "changes WHERE map = ?1), 0)"));
  SEMMAP_ASSIGN_OR_RETURN(update_walls, d.prepare("UPDATE maps SET walls = ?2 WHERE name = ?1"));
  SEMMAP_ASSIGN_OR_RETURN(upsert_robot,
                          d.prepare("INSERT OR REPLACE INTO robots (map, robot_id, frames_applied, frames_rejected, "
                                    "last_frame_timestamp_s, last_frame_unix_s, last_t_map_camera, horizontal_fov_rad) "
                                    "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)"));
  return Status::Ok();
}

StatusOr<std::unique_ptr<MapStore>> MapStore::open(const std::string& path, const StoreOptions& options) {
  SEMMAP_ASSIGN_OR_RETURN(Database db, openDatabase(path, options));
  SEMMAP_RETURN_IF_ERROR(migrate(db, path));
  auto state = std::make_unique<State>(std::move(db), options);
  {
    MutexLock lock(state->mutex);  // no other thread has the store yet; for the analysis
    SEMMAP_RETURN_IF_ERROR(state->prepareStatements());
  }
  return std::unique_ptr<MapStore>(new MapStore(std::move(state)));
}

namespace {

// Binds ?1 to ?30: the map and the object but its cloud.
void bindObject(Statement& s, const std::string& map, const MapObject& o) {
  s.bind(27, o.belief.logOdds())
      .bind(28, std::int64_t{o.belief.confirmed() ? 1 : 0})
      .bindBlob(29, codec::encodeIds(o.seen_apart))
      .bind(30, asInt(o.last_changed_map_version));
  const ObjectShapes& sh = o.shapes;
  s.bind(1, map)
      .bind(2, asInt(o.id.value))
      .bind(3, o.label)
      .bind(4, asInt(o.version))
      .bind(5, o.likelihood)
      .bindBlob(6, codec::encodeWindow(o.existence))
      .bindBlob(7, codec::encodeLabelScores(o.label_scores))
      .bind(8, std::int64_t{o.merges_since_refinement})
      .bind(9, asInt(o.total_observations))
      .bind(10, o.first_seen_s)
      .bind(11, o.last_seen_s)
      .bindBlob(12, codec::encodeSightings(o.seen_by))
      .bindBlob(13, codec::encodePolygon(sh.footprint))
      .bind(14, sh.obb.center.x)
      .bind(15, sh.obb.center.y)
      .bind(16, sh.obb.length_m)
      .bind(17, sh.obb.width_m)
      .bind(18, sh.obb.yaw_rad)
      .bind(19, sh.centroid_2d.x)
      .bind(20, sh.centroid_2d.y)
      .bind(21, sh.centroid_3d.x())
      .bind(22, sh.centroid_3d.y())
      .bind(23, sh.centroid_3d.z())
      .bind(24, sh.z_min_m)
      .bind(25, sh.z_max_m)
      .bind(26, asInt(sh.point_count));
}

// Columns kObjectColumnsButCloud and kNullableObjectColumns.
StatusOr<MapObject> readObject(const Statement& s) {
  MapObject o;
  o.id = ObjectId{static_cast<std::uint64_t>(s.columnInt(0))};
  o.label = s.columnText(1);
  o.version = static_cast<std::uint64_t>(s.columnInt(2));
  o.likelihood = s.columnDouble(3);
  SEMMAP_ASSIGN_OR_RETURN(o.existence, codec::decodeWindow(s.columnBlob(4)));
  SEMMAP_ASSIGN_OR_RETURN(o.label_scores, codec::decodeLabelScores(s.columnBlob(5)));
  o.merges_since_refinement = static_cast<int>(s.columnInt(6));
  o.total_observations = static_cast<std::uint64_t>(s.columnInt(7));
  o.first_seen_s = s.columnDouble(8);
  o.last_seen_s = s.columnDouble(9);
  SEMMAP_ASSIGN_OR_RETURN(o.seen_by, codec::decodeSightings(s.columnBlob(10)));
  ObjectShapes& sh = o.shapes;
  SEMMAP_ASSIGN_OR_RETURN(sh.footprint, codec::decodePolygon(s.columnBlob(11)));
  sh.obb.center = {s.columnDouble(12), s.columnDouble(13)};
  sh.obb.length_m = s.columnDouble(14);
  sh.obb.width_m = s.columnDouble(15);
  sh.obb.yaw_rad = s.columnDouble(16);
  sh.centroid_2d = {s.columnDouble(17), s.columnDouble(18)};
  sh.centroid_3d = {s.columnDouble(19), s.columnDouble(20), s.columnDouble(21)};
  sh.z_min_m = s.columnDouble(22);
  sh.z_max_m = s.columnDouble(23);
  sh.point_count = static_cast<std::size_t>(s.columnInt(24));
  o.belief = !s.columnIsNull(25) ? ExistenceBelief(s.columnDouble(25), s.columnInt(26) != 0)
                                 : codec::beliefBeforeTheFilter(o.likelihood);
  if (!s.columnIsNull(27)) {
    SEMMAP_ASSIGN_OR_RETURN(o.seen_apart, codec::decodeIds(s.columnBlob(27)));
  }
  o.last_changed_map_version = static_cast<std::uint64_t>(s.columnIsNull(28) ? 0 : s.columnInt(28));
  return o;
}

// Columns id, cloud of map `map` in the file at `path`.
StatusOr<MapStore::CloudBatch::value_type> readCloud(const Statement& s, const std::string& map,
                                                     const std::string& path) {
  const ObjectId id{static_cast<std::uint64_t>(s.columnInt(0))};
  StatusOr<EvidenceCloud> cloud = codec::decodeCloud(s.columnBlob(1));
  if (!cloud.ok()) {
    return cloud.status().withContext("map '" + map + "' in " + path + ", object " + std::to_string(id.value));
  }
  return MapStore::CloudBatch::value_type{id, std::move(*cloud)};
}

StatusOr<StoredChange> readChange(const Statement& s) {
  StoredChange c;
  const std::int64_t kind = s.columnInt(1);
  if (kind < 1 || kind > 3) return Status::DataLoss("change log entry with unknown kind " + std::to_string(kind));
  c.map_version = static_cast<std::uint64_t>(s.columnInt(0));
  c.kind = static_cast<StoredChange::Kind>(kind);
  c.object_id = ObjectId{static_cast<std::uint64_t>(s.columnInt(2))};
  c.object_version = static_cast<std::uint64_t>(s.columnInt(3));
  c.robot_id = s.columnText(4);
  c.timestamp_s = s.columnDouble(5);
  c.recorded_unix_s = s.columnDouble(6);
  if (!s.columnIsNull(7)) {
    SEMMAP_ASSIGN_OR_RETURN(MapObject o, codec::decodeObjectWithoutCloud(s.columnBlob(7)));
    c.object = std::move(o);
  }
  c.confirms = s.columnInt(8) != 0;
  return c;
}

constexpr const char* kChangeColumns =
    "map_version, kind, object_id, object_version, robot_id, timestamp_s, recorded_unix_s, object, confirms";

StatusOr<std::vector<StoredChange>> readChanges(Statement& s) {
  std::vector<StoredChange> out;
  for (;;) {
    SEMMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) return out;
    SEMMAP_ASSIGN_OR_RETURN(StoredChange c, readChange(s));
    out.push_back(std::move(c));
  }
}

// The readers of loadMap, a table each. Statements end when they return,
// inside loadMap's read transaction.

// The map's row: parameters, counters and remembered walls.
Status readMapRow(Database& db, const std::string& name, const std::string& path, StoredMap& map) {
  SEMMAP_ASSIGN_OR_RETURN(Statement s,
                          db.prepare("SELECT parameters, created_unix_s, map_version, frames_applied, frames_rejected, "
                                     "next_object_id, last_frame_timestamp_s, last_update_unix_s, walls, "
                                     "geo_latitude_deg, geo_longitude_deg, geo_altitude_m, geo_x_axis_heading_deg "
                                     "FROM maps WHERE name = ?1"));
  s.bind(1, name);
  SEMMAP_ASSIGN_OR_RETURN(const bool found, s.step());
  if (!found) return Status::NotFound("map '" + name + "' is not in " + path);
  map.name = name;
  map.parameters = s.columnText(0);
  map.created_unix_s = s.columnDouble(1);
  MapCounters& c = map.counters;
  c.map_version = static_cast<std::uint64_t>(s.columnInt(2));
  c.frames_applied = static_cast<std::uint64_t>(s.columnInt(3));
  c.frames_rejected = static_cast<std::uint64_t>(s.columnInt(4));
  c.next_object_id = static_cast<std::uint64_t>(s.columnInt(5));
  c.last_frame_timestamp_s = s.columnDouble(6);
  c.last_update_unix_s = s.columnDouble(7);
  if (c.next_object_id == 0) {
    return Status::DataLoss("map '" + name + "' in " + path + " has an invalid next object id");
  }
  if (!s.columnIsNull(8)) {
    StatusOr<std::vector<RememberedWall>> walls = codec::decodeWalls(s.columnBlob(8));
    if (!walls.ok()) return walls.status().withContext("map '" + name + "' in " + path);
    map.walls = std::move(*walls);
  }
  int null_columns = 0;
  for (int c = 9; c <= 12; ++c) null_columns += s.columnIsNull(c) ? 1 : 0;
  const std::string remedy = "; semmapd cannot serve it: remove the georeference with sqlite3 '" + path +
                             "' \"UPDATE maps SET geo_latitude_deg = NULL, geo_longitude_deg = NULL, geo_altitude_m "
                             "= NULL, geo_x_axis_heading_deg = NULL WHERE name = '" +
                             name + "'\" and set it again";
  if (null_columns == 0) {
    const Georeference g{s.columnDouble(9), s.columnDouble(10), s.columnDouble(11), s.columnDouble(12)};
    const Status valid = g.validate();
    if (!valid.ok()) return Status::DataLoss("map '" + name + "' in " + path + ": " + valid.message() + remedy);
    map.georeference = g;
  } else if (null_columns != 4) {
    return Status::DataLoss("map '" + name + "' in " + path + " has a georeference with missing columns" + remedy);
  }
  return Status::Ok();
}

// The map's objects without their clouds, in ascending id, each below the
// map's next object id.
StatusOr<std::vector<std::shared_ptr<MapObject>>> readObjects(Database& db, const std::string& name,
                                                              const std::string& path, std::uint64_t next_object_id) {
  SEMMAP_ASSIGN_OR_RETURN(Statement s, db.prepare(std::string("SELECT ") + kObjectColumnsButCloud +
                                                  kNullableObjectColumns + " FROM objects WHERE map = ?1 ORDER BY id"));
  s.bind(1, name);
  std::vector<std::shared_ptr<MapObject>> objects;
  for (;;) {
    SEMMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) return objects;
    StatusOr<MapObject> o = readObject(s);
    if (!o.ok()) return o.status().withContext("map '" + name + "' in " + path);
    if (o->id.value == 0 || o->id.value >= next_object_id) {
      return Status::DataLoss("map '" + name + "' in " + path + ": object " + std::to_string(o->id.value) +
                              " is not below the map's next object id");
    }
    objects.push_back(std::make_shared<MapObject>(std::move(*o)));
  }
}

// Gives every object (ascending id) its stored cloud: both in ascending id,
// one pass matches them.
Status readClouds(Database& db, const std::string& name, const std::string& path,
                  std::vector<std::shared_ptr<MapObject>>& objects) {
  SEMMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT id, cloud FROM object_clouds WHERE map = ?1 ORDER BY id"));
  s.bind(1, name);
  auto next = objects.begin();
  auto noCloud = [&] {
    return Status::DataLoss("map '" + name + "' in " + path + ": object " + std::to_string((*next)->id.value) +
                            " has no stored point cloud");
  };
  for (;;) {
    SEMMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) break;
    SEMMAP_ASSIGN_OR_RETURN(MapStore::CloudBatch::value_type cloud, readCloud(s, name, path));
    if (next != objects.end() && (*next)->id.value < cloud.first.value) return noCloud();
    if (next == objects.end() || (*next)->id != cloud.first) continue;  // a cloud left of a removed object: harmless
    (*next)->cloud = std::move(cloud.second);
    ++next;
  }
  return next == objects.end() ? Status::Ok() : noCloud();
}

// The counters of the robots that sent the map frames.
StatusOr<std::map<std::string, RobotCounters>> readRobots(Database& db, const std::string& name,
                                                          const std::string& path) {
  SEMMAP_ASSIGN_OR_RETURN(
      Statement s, db.prepare("SELECT robot_id, frames_applied, frames_rejected, last_frame_timestamp_s, "
                              "last_frame_unix_s, last_t_map_camera, horizontal_fov_rad FROM robots WHERE map = ?1"));
  s.bind(1, name);
  std::map<std::string, RobotCounters> robots;
  for (;;) {
    SEMMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) return robots;
    RobotCounters& r = robots[s.columnText(0)];
    r.frames_applied = static_cast<std::uint64_t>(s.columnInt(1));
    r.frames_rejected = static_cast<std::uint64_t>(s.columnInt(2));
    r.last_frame_timestamp_s = s.columnDouble(3);
    r.last_frame_unix_s = s.columnDouble(4);
    const std::span<const std::uint8_t> pose = s.columnBlob(5);
    if (pose.size() == 16 * sizeof(double)) {
      r.last_t_map_camera.resize(16);
      std::memcpy(r.last_t_map_camera.data(), pose.data(), pose.size());
    } else if (!pose.empty()) {
      return Status::DataLoss(path + ": map '" + name + "', robot '" + s.columnText(0) +
                              "': its stored camera pose has " + std::to_string(pose.size()) + " bytes, not 128");
    }
    r.horizontal_fov_rad = s.columnDouble(6);
  }
}

// The newest max_changes entries of the map's change log, whole versions,
// oldest first.
StatusOr<std::vector<StoredChange>> readChangeLog(Database& db, const std::string& name, const std::string& path,
                                                  std::size_t max_changes) {
  SEMMAP_ASSIGN_OR_RETURN(
      Statement s,
      db.prepare(std::string("SELECT ") + kChangeColumns +
                 " FROM changes WHERE map = ?1 AND map_version > COALESCE((SELECT map_version FROM changes WHERE "
                 "map = ?1 ORDER BY map_version DESC, seq DESC LIMIT 1 OFFSET ?2), 0) ORDER BY map_version, seq"));
  s.bind(1, name).bind(2, asInt(max_changes));
  StatusOr<std::vector<StoredChange>> changes = readChanges(s);
  if (!changes.ok()) return changes.status().withContext("map '" + name + "' in " + path);
  return changes;
}

StatusOr<std::vector<StoredSubscription>> readSubscriptions(Database& db, const std::string& name) {
  SEMMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT id, name, definition, created_map_version, created_unix_s "
                                                  "FROM subscriptions WHERE map = ?1 ORDER BY id"));
  s.bind(1, name);
  std::vector<StoredSubscription> out;
  for (;;) {
    SEMMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) return out;
    const std::span<const std::uint8_t> definition = s.columnBlob(2);
    out.push_back({static_cast<std::uint64_t>(s.columnInt(0)), s.columnText(1),
                   std::string(definition.begin(), definition.end()), static_cast<std::uint64_t>(s.columnInt(3)),
                   s.columnDouble(4)});
  }
}

StatusOr<std::optional<MapObject>> readOptionalObject(const Statement& s, int column) {
  if (s.columnIsNull(column)) return std::optional<MapObject>();
  SEMMAP_ASSIGN_OR_RETURN(MapObject o, codec::decodeObjectWithoutCloud(s.columnBlob(column)));
  return std::optional<MapObject>(std::move(o));
}

// The transitions of map versions `from_version` and later, in order.
StatusOr<std::vector<StoredTransition>> readTransitions(Database& db, const std::string& name,
                                                        std::uint64_t from_version) {
  SEMMAP_ASSIGN_OR_RETURN(
      Statement s,
      db.prepare("SELECT subscription, map_version, kind, subject_id, reference_id, robot_id, timestamp_s, "
                 "recorded_unix_s, subject, reference FROM transitions WHERE map = ?1 AND map_version >= "
                 "?2 ORDER BY map_version, seq"));
  s.bind(1, name).bind(2, asInt(from_version));
  std::vector<StoredTransition> out;
  for (;;) {
    SEMMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) return out;
    StoredTransition t;
    const std::int64_t kind = s.columnInt(2);
    if (kind < 1 || kind > 2) return Status::DataLoss("transition with unknown kind " + std::to_string(kind));
    t.kind = static_cast<StoredTransition::Kind>(kind);
    t.subscription = static_cast<std::uint64_t>(s.columnInt(0));
    t.map_version = static_cast<std::uint64_t>(s.columnInt(1));
    t.subject_id = ObjectId{static_cast<std::uint64_t>(s.columnInt(3))};
    if (!s.columnIsNull(4)) t.reference_id = ObjectId{static_cast<std::uint64_t>(s.columnInt(4))};
    t.robot_id = s.columnText(5);
    t.timestamp_s = s.columnDouble(6);
    t.recorded_unix_s = s.columnDouble(7);
    SEMMAP_ASSIGN_OR_RETURN(t.subject, readOptionalObject(s, 8));
    SEMMAP_ASSIGN_OR_RETURN(t.reference, readOptionalObject(s, 9));
    out.push_back(std::move(t));
  }
}

// The map's subscriptions, and the transitions of the versions its loaded
// change log holds.
Status readStandingQueries(Database& db, const std::string& name, const std::string& path, StoredMap& map) {
  StatusOr<std::vector<StoredSubscription>> subscriptions = readSubscriptions(db, name);
  if (!subscriptions.ok()) return subscriptions.status().withContext("map '" + name + "' in " + path);
  map.subscriptions = std::move(*subscriptions);
  const std::uint64_t from = map.changes.empty() ? map.counters.map_version + 1 : map.changes.front().map_version;
  StatusOr<std::vector<StoredTransition>> transitions = readTransitions(db, name, from);
  if (!transitions.ok()) return transitions.status().withContext("map '" + name + "' in " + path);
  map.transitions = std::move(*transitions);
  return Status::Ok();
}

}  // namespace

StatusOr<StoredMap> MapStore::loadMap(const std::string& name, std::size_t max_changes, CloudLoading clouds) {
  MutexLock lock(state_->mutex);
  Database& db = state_->db;
  // The map's row, objects, robots and change log as one state of the file.
  SEMMAP_ASSIGN_OR_RETURN(Database::Transaction read, db.beginRead());
  StoredMap map;
  SEMMAP_RETURN_IF_ERROR(readMapRow(db, name, path(), map));
  SEMMAP_ASSIGN_OR_RETURN(std::vector<std::shared_ptr<MapObject>> objects_read,
                          readObjects(db, name, path(), map.counters.next_object_id));
  if (clouds == CloudLoading::kWithObjects) SEMMAP_RETURN_IF_ERROR(readClouds(db, name, path(), objects_read));
  std::vector<std::shared_ptr<const MapObject>> objects(std::make_move_iterator(objects_read.begin()),
                                                       std::make_move_iterator(objects_read.end()));
  // Ids are the table's primary key per map, read in ascending order.
  std::optional<ObjectMap> restored = ObjectMap::restored(map.counters.next_object_id, std::move(objects));
  if (!restored) return Status::DataLoss("map '" + name + "' in " + path() + " has objects with repeated ids");
  map.objects = std::move(*restored);
  map.clouds_deferred = clouds == CloudLoading::kLater;
  SEMMAP_ASSIGN_OR_RETURN(map.robots, readRobots(db, name, path()));
  SEMMAP_ASSIGN_OR_RETURN(map.changes, readChangeLog(db, name, path(), max_changes));
  SEMMAP_RETURN_IF_ERROR(readStandingQueries(db, name, path(), map));
  return map;
}

Status MapStore::setMemoryMapBytes(std::int64_t bytes) {
  MutexLock lock(state_->mutex);
  return state_->db.exec("PRAGMA mmap_size = " + std::to_string(bytes));
}

StatusOr<std::vector<StoredMap>> MapStore::loadAll(std::size_t max_changes, CloudLoading clouds) {
  std::vector<std::string> names;
  {
    MutexLock lock(state_->mutex);
    SEMMAP_ASSIGN_OR_RETURN(Statement list, state_->db.prepare("SELECT name FROM maps ORDER BY name"));
    for (;;) {
      SEMMAP_ASSIGN_OR_RETURN(const bool row, list.step());
      if (!row) break;
      names.push_back(list.columnText(0));
    }
  }
  // Reading the whole file through a memory map instead of one pread per
  // page (SQLite's mmap_size); only while loading: through a memory map, a
  // read error of a failing disk is SIGBUS instead of an error code, so the
  // running server reads as usual.
  SEMMAP_RETURN_IF_ERROR(setMemoryMapBytes(kLoadMemoryMapBytes));
  std::vector<StoredMap> maps;
  Status loaded = Status::Ok();
  for (const std::string& name : names) {
    StatusOr<StoredMap> map = loadMap(name, max_changes, clouds);
    if (!map.ok()) {
      loaded = map.status();
      break;
    }
    maps.push_back(std::move(*map));
  }
  SEMMAP_RETURN_IF_ERROR(setMemoryMapBytes(0));
  if (!loaded.ok()) return loaded;
  return maps;
}

StatusOr<MapStore::CloudBatch> MapStore::loadCloudBatch(const std::string& name, ObjectId after,
                                                        std::size_t batch_objects) {
  if (batch_objects == 0) return Status::InvalidArgument("loadCloudBatch: batch_objects must be at least 1");
  CloudBatch batch;
  MutexLock lock(state_->mutex);
  SEMMAP_ASSIGN_OR_RETURN(
      Statement read,
      state_->db.prepare("SELECT id, cloud FROM object_clouds WHERE map = ?1 AND id > ?2 ORDER BY id LIMIT ?3"));
  read.bind(1, name).bind(2, asInt(after.value)).bind(3, asInt(batch_objects));
  for (;;) {
    SEMMAP_ASSIGN_OR_RETURN(const bool row, read.step());
    if (!row) return batch;
    SEMMAP_ASSIGN_OR_RETURN(CloudBatch::value_type cloud, readCloud(read, name, path()));
    batch.push_back(std::move(cloud));
  }
}

StatusOr<MapStore::CloudBatch> MapStore::loadCloudsOf(const std::string& name, const std::vector<ObjectId>& ids) {
  CloudBatch found;
  MutexLock lock(state_->mutex);
  SEMMAP_ASSIGN_OR_RETURN(Database::Transaction t, state_->db.beginRead());
  SEMMAP_ASSIGN_OR_RETURN(Statement read,
                          state_->db.prepare("SELECT id, cloud FROM object_clouds WHERE map = ?1 AND id = ?2"));
  for (ObjectId id : ids) {
    read.reset();
    read.bind(1, name).bind(2, asInt(id.value));
    SEMMAP_ASSIGN_OR_RETURN(const bool row, read.step());
    if (!row) continue;
    SEMMAP_ASSIGN_OR_RETURN(CloudBatch::value_type cloud, readCloud(read, name, path()));
    found.push_back(std::move(cloud));
  }
  return found;
}

StatusOr<std::optional<MapStore::VersionedCloud>> MapStore::loadCloudOf(const std::string& name, ObjectId id) {
  MutexLock lock(state_->mutex);
  SEMMAP_ASSIGN_OR_RETURN(Statement read,
                          state_->db.prepare("SELECT o.id, c.cloud, o.version FROM objects o JOIN object_clouds c ON "
                                             "c.map = o.map AND c.id = o.id WHERE o.map = ?1 AND o.id = ?2"));
  read.bind(1, name).bind(2, asInt(id.value));
  SEMMAP_ASSIGN_OR_RETURN(const bool row, read.step());
  if (!row) return std::optional<VersionedCloud>();
  SEMMAP_ASSIGN_OR_RETURN(CloudBatch::value_type cloud, readCloud(read, name, path()));
  return std::optional<VersionedCloud>(VersionedCloud{static_cast<std::uint64_t>(read.columnInt(2)), std::move(cloud.second)});
}

Status MapStore::createMap(const std::string& name, const std::string& parameters, double created_unix_s,
                           const std::optional<Georeference>& georeference) {
  MutexLock lock(state_->mutex);
  SEMMAP_ASSIGN_OR_RETURN(Database::Transaction t, state_->db.begin());
  SEMMAP_ASSIGN_OR_RETURN(
      Statement insert,
      state_->db.prepare("INSERT INTO maps (name, parameters, created_unix_s, map_version, frames_applied, "
                         "frames_rejected, next_object_id, last_frame_timestamp_s, last_update_unix_s) VALUES (?1, "
                         "?2, ?3, 0, 0, 0, 1, 0, 0)"));
  SEMMAP_RETURN_IF_ERROR(insert.bind(1, name).bind(2, parameters).bind(3, created_unix_s).run());
  SEMMAP_RETURN_IF_ERROR(state_->writeGeoreference(name, georeference));
  return t.commit();
}

Status MapStore::setGeoreference(const std::string& name, const std::optional<Georeference>& georeference) {
  MutexLock lock(state_->mutex);
  return state_->writeGeoreference(name, georeference);
}

Status MapStore::State::writeGeoreference(const std::string& map, const std::optional<Georeference>& g) {
  if (g) SEMMAP_RETURN_IF_ERROR(g->validate());
  SEMMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("UPDATE maps SET geo_latitude_deg = ?2, geo_longitude_deg = ?3, "
                                                  "geo_altitude_m = ?4, geo_x_axis_heading_deg = ?5 WHERE name = ?1"));
  s.bind(1, map);
  if (g) {
    s.bind(2, g->latitude_deg).bind(3, g->longitude_deg).bind(4, g->altitude_m).bind(5, g->x_axis_heading_deg);
  } else {
    s.bindNull(2).bindNull(3).bindNull(4).bindNull(5);
  }
  SEMMAP_RETURN_IF_ERROR(s.run());
  if (db.changes() == 0) return Status::NotFound("map '" + map + "' is not in " + path);
  return Status::Ok();
}

Status MapStore::deleteMap(const std::string& name) {
  MutexLock lock(state_->mutex);
  SEMMAP_ASSIGN_OR_RETURN(Database::Transaction t, state_->db.begin());
  for (const char* sql : {"DELETE FROM changes WHERE map = ?1", "DELETE FROM transitions WHERE map = ?1",
                          "DELETE FROM subscriptions WHERE map = ?1", "DELETE FROM objects WHERE map = ?1",
                          "DELETE FROM object_clouds WHERE map = ?1", "DELETE FROM robots WHERE map = ?1",
                          "DELETE FROM maps WHERE name = ?1"}) {
    SEMMAP_ASSIGN_OR_RETURN(Statement s, state_->db.prepare(sql));
    SEMMAP_RETURN_IF_ERROR(s.bind(1, name).run());
  }
  return t.commit();
}

Status MapStore::State::writeObjects(const std::string& map, const MapCommit& commit) {
  for (const MapObject* o : commit.upserts) {
    upsert_object->reset();
    bindObject(*upsert_object, map, *o);
    SEMMAP_RETURN_IF_ERROR(upsert_object->run());
    upsert_cloud->reset();
    SEMMAP_RETURN_IF_ERROR(
        upsert_cloud->bind(1, map).bind(2, asInt(o->id.value)).bindBlob(3, codec::encodeCloud(o->cloud)).run());
  }
  for (ObjectId id : commit.removed) {
    delete_object->reset();
    SEMMAP_RETURN_IF_ERROR(delete_object->bind(1, map).bind(2, asInt(id.value)).run());
    delete_cloud->reset();
    SEMMAP_RETURN_IF_ERROR(delete_cloud->bind(1, map).bind(2, asInt(id.value)).run());
  }
  return Status::Ok();
}

Status MapStore::State::writeChanges(const std::string& map, const std::vector<StoredChange>& changes) {
  for (const StoredChange& c : changes) {
    Statement& s = *insert_change;
    s.reset();
    s.bind(1, map)
        .bind(2, asInt(c.map_version))
        .bind(3, std::int64_t{static_cast<int>(c.kind)})
        .bind(4, asInt(c.object_id.value))
        .bind(5, asInt(c.object_version))
        .bind(6, c.robot_id)
        .bind(7, c.timestamp_s)
        .bind(8, c.recorded_unix_s);
    if (c.object) {
      s.bindBlob(9, codec::encodeObjectWithoutCloud(*c.object));
    } else {
      s.bindNull(9);
    }
    s.bind(10, std::int64_t{c.confirms ? 1 : 0});
    SEMMAP_RETURN_IF_ERROR(s.run());
  }
  return Status::Ok();
}

Status MapStore::State::writeTransitions(const std::string& map, const std::vector<StoredTransition>& transitions) {
  const auto bindObject = [](Statement& s, int column, const std::optional<MapObject>& o) {
    if (o) {
      s.bindBlob(column, codec::encodeObjectWithoutCloud(*o));
    } else {
      s.bindNull(column);
    }
  };
  for (const StoredTransition& t : transitions) {
    Statement& s = *insert_transition;
    s.reset();
    s.bind(1, map)
        .bind(2, asInt(t.subscription))
        .bind(3, asInt(t.map_version))
        .bind(4, std::int64_t{static_cast<int>(t.kind)})
        .bind(5, asInt(t.subject_id.value))
        .bind(7, t.robot_id)
        .bind(8, t.timestamp_s)
        .bind(9, t.recorded_unix_s);
    if (t.reference_id) {
      s.bind(6, asInt(t.reference_id->value));
    } else {
      s.bindNull(6);
    }
    bindObject(s, 10, t.subject);
    bindObject(s, 11, t.reference);
    SEMMAP_RETURN_IF_ERROR(s.run());
  }
  return Status::Ok();
}

Status MapStore::State::trimChangeLog(const std::string& map) {
  if (++commits_since_trim[map] < kTrimEveryCommits) return Status::Ok();
  commits_since_trim[map] = 0;
  trim_changes->reset();
  SEMMAP_RETURN_IF_ERROR(trim_changes->bind(1, map).bind(2, asInt(options.change_log_retention)).run());
  trim_transitions->reset();
  return trim_transitions->bind(1, map).run();
}

Status MapStore::State::writeRobots(const std::string& map, const std::map<std::string, RobotCounters>& robots) {
  for (const auto& [robot, r] : robots) {
    Statement& upsert = *upsert_robot;
    upsert.reset();
    upsert.bind(1, map)
        .bind(2, robot)
        .bind(3, asInt(r.frames_applied))
        .bind(4, asInt(r.frames_rejected))
        .bind(5, r.last_frame_timestamp_s)
        .bind(6, r.last_frame_unix_s)
        .bind(8, r.horizontal_fov_rad);
    if (r.last_t_map_camera.size() == 16) {
      upsert.bindBlob(7, {reinterpret_cast<const std::uint8_t*>(r.last_t_map_camera.data()), 16 * sizeof(double)});
    } else {
      upsert.bindNull(7);
    }
    SEMMAP_RETURN_IF_ERROR(upsert.run());
  }
  return Status::Ok();
}

Status MapStore::State::writeWalls(const std::string& map, const std::vector<RememberedWall>& walls) {
  update_walls->reset();
  return update_walls->bind(1, map).bindBlob(2, codec::encodeWalls(walls)).run();
}

Status MapStore::State::writeCounters(const std::string& map, const MapCounters& k) {
  update_counters->reset();
  SEMMAP_RETURN_IF_ERROR(update_counters->bind(1, map)
                             .bind(2, asInt(k.map_version))
                             .bind(3, asInt(k.frames_applied))
                             .bind(4, asInt(k.frames_rejected))
                             .bind(5, asInt(k.next_object_id))
                             .bind(6, k.last_frame_timestamp_s)
                             .bind(7, k.last_update_unix_s)
                             .run());
  if (db.changes() != 1) return Status::NotFound("map '" + map + "' is not in " + db.path());
  return Status::Ok();
}

Status MapStore::commit(const std::string& map, const MapCommit& commit) {
  State& st = *state_;
  MutexLock lock(st.mutex);
  SEMMAP_ASSIGN_OR_RETURN(Database::Transaction t, st.db.begin());
  SEMMAP_RETURN_IF_ERROR(st.writeObjects(map, commit));
  SEMMAP_RETURN_IF_ERROR(st.writeChanges(map, commit.changes));
  SEMMAP_RETURN_IF_ERROR(st.writeTransitions(map, commit.transitions));
  SEMMAP_RETURN_IF_ERROR(st.writeRobots(map, commit.robots));
  if (commit.walls) SEMMAP_RETURN_IF_ERROR(st.writeWalls(map, *commit.walls));
  SEMMAP_RETURN_IF_ERROR(st.writeCounters(map, commit.counters));
  if (!commit.changes.empty()) SEMMAP_RETURN_IF_ERROR(st.trimChangeLog(map));
  return t.commit();
}

Status MapStore::addSubscription(const std::string& map, const StoredSubscription& subscription) {
  MutexLock lock(state_->mutex);
  SEMMAP_ASSIGN_OR_RETURN(
      Statement insert,
      state_->db.prepare("INSERT INTO subscriptions (map, id, name, definition, created_map_version, created_unix_s) "
                         "VALUES (?1, ?2, ?3, ?4, ?5, ?6)"));
  const std::string& d = subscription.definition;
  return insert.bind(1, map)
      .bind(2, asInt(subscription.id))
      .bind(3, subscription.name)
      .bindBlob(4, {reinterpret_cast<const std::uint8_t*>(d.data()), d.size()})
      .bind(5, asInt(subscription.created_map_version))
      .bind(6, subscription.created_unix_s)
      .run();
}

Status MapStore::deleteSubscription(const std::string& map, std::uint64_t id) {
  MutexLock lock(state_->mutex);
  SEMMAP_ASSIGN_OR_RETURN(Database::Transaction t, state_->db.begin());
  SEMMAP_ASSIGN_OR_RETURN(Statement events,
                          state_->db.prepare("DELETE FROM transitions WHERE map = ?1 AND subscription = ?2"));
  SEMMAP_RETURN_IF_ERROR(events.bind(1, map).bind(2, asInt(id)).run());
  SEMMAP_ASSIGN_OR_RETURN(Statement row, state_->db.prepare("DELETE FROM subscriptions WHERE map = ?1 AND id = ?2"));
  SEMMAP_RETURN_IF_ERROR(row.bind(1, map).bind(2, asInt(id)).run());
  if (state_->db.changes() != 1) {
    return Status::NotFound("map '" + map + "' has no stored subscription " + std::to_string(id));
  }
  return t.commit();
}

Status MapStore::backupTo(const std::string& path) {
  MutexLock lock(state_->mutex);
  return state_->db.backupTo(path);
}

}  // namespace semmap::storage
