// The stores' schemas and their migrations, for SQLite and PostgreSQL.
#include "schema.h"

#include <chrono>
#include <filesystem>
#include <iterator>
#include <set>
#include <thread>
#include <utility>
#include <vector>

#include "object_codec.h"

namespace semmap::storage {
namespace {

// Migration i takes the schema from version i to i + 1; never edit one that
// has shipped, append a new one.
const char* const kSqliteMigrations[] = {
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
constexpr int kMigrationCount = static_cast<int>(std::size(kSqliteMigrations));
constexpr int kConfirmsSchema = 5;  // the migration that adds changes.confirms
static_assert(kMigrationCount == kSchemaVersion);

// PostgreSQL stores start at the schema SQLite reached in ten migrations
// (kSqliteMigrations applied, in PostgreSQL's types: BIGINT, DOUBLE
// PRECISION for exact float64 round trips, BYTEA); later versions append a
// migration to both lists.
constexpr int kPostgresBaseSchema = 10;
constexpr const char* kPostgresBaseline = R"sql(
CREATE TABLE maps (
  name TEXT PRIMARY KEY,
  parameters TEXT NOT NULL,
  created_unix_s DOUBLE PRECISION NOT NULL,
  map_version BIGINT NOT NULL,
  frames_applied BIGINT NOT NULL,
  frames_rejected BIGINT NOT NULL,
  next_object_id BIGINT NOT NULL,
  last_frame_timestamp_s DOUBLE PRECISION NOT NULL,
  last_update_unix_s DOUBLE PRECISION NOT NULL,
  walls BYTEA,
  geo_latitude_deg DOUBLE PRECISION,
  geo_longitude_deg DOUBLE PRECISION,
  geo_altitude_m DOUBLE PRECISION,
  geo_x_axis_heading_deg DOUBLE PRECISION
);
CREATE TABLE objects (
  map TEXT NOT NULL REFERENCES maps(name) ON DELETE CASCADE,
  id BIGINT NOT NULL,
  label TEXT NOT NULL,
  version BIGINT NOT NULL,
  likelihood DOUBLE PRECISION NOT NULL,
  existence_window BYTEA NOT NULL,
  label_scores BYTEA NOT NULL,
  merges_since_refinement BIGINT NOT NULL,
  total_observations BIGINT NOT NULL,
  first_seen_s DOUBLE PRECISION NOT NULL,
  last_seen_s DOUBLE PRECISION NOT NULL,
  seen_by BYTEA NOT NULL,
  footprint BYTEA NOT NULL,
  obb_center_x DOUBLE PRECISION NOT NULL, obb_center_y DOUBLE PRECISION NOT NULL,
  obb_length_m DOUBLE PRECISION NOT NULL, obb_width_m DOUBLE PRECISION NOT NULL,
  obb_yaw_rad DOUBLE PRECISION NOT NULL,
  centroid_2d_x DOUBLE PRECISION NOT NULL, centroid_2d_y DOUBLE PRECISION NOT NULL,
  centroid_3d_x DOUBLE PRECISION NOT NULL, centroid_3d_y DOUBLE PRECISION NOT NULL,
  centroid_3d_z DOUBLE PRECISION NOT NULL,
  z_min_m DOUBLE PRECISION NOT NULL, z_max_m DOUBLE PRECISION NOT NULL,
  point_count BIGINT NOT NULL,
  existence_log_odds DOUBLE PRECISION,
  confirmed BIGINT,
  seen_apart BYTEA,
  last_changed_map_version BIGINT,
  PRIMARY KEY (map, id)
);
CREATE TABLE object_clouds (
  map TEXT NOT NULL REFERENCES maps(name) ON DELETE CASCADE,
  id BIGINT NOT NULL,
  cloud BYTEA NOT NULL,
  PRIMARY KEY (map, id)
);
CREATE TABLE changes (
  seq BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  map TEXT NOT NULL REFERENCES maps(name) ON DELETE CASCADE,
  map_version BIGINT NOT NULL,
  kind BIGINT NOT NULL,
  object_id BIGINT NOT NULL,
  object_version BIGINT NOT NULL,
  robot_id TEXT NOT NULL,
  timestamp_s DOUBLE PRECISION NOT NULL,
  recorded_unix_s DOUBLE PRECISION NOT NULL,
  object BYTEA,
  confirms BIGINT NOT NULL DEFAULT 0
);
CREATE INDEX changes_by_map_version ON changes(map, map_version);
CREATE TABLE robots (
  map TEXT NOT NULL REFERENCES maps(name) ON DELETE CASCADE,
  robot_id TEXT NOT NULL,
  frames_applied BIGINT NOT NULL,
  frames_rejected BIGINT NOT NULL,
  last_frame_timestamp_s DOUBLE PRECISION NOT NULL,
  last_frame_unix_s DOUBLE PRECISION NOT NULL,
  last_t_map_camera BYTEA,
  horizontal_fov_rad DOUBLE PRECISION NOT NULL,
  PRIMARY KEY (map, robot_id)
);
CREATE TABLE subscriptions (
  map TEXT NOT NULL REFERENCES maps(name) ON DELETE CASCADE,
  id BIGINT NOT NULL,
  name TEXT NOT NULL,
  definition BYTEA NOT NULL,
  created_map_version BIGINT NOT NULL,
  created_unix_s DOUBLE PRECISION NOT NULL,
  PRIMARY KEY (map, id),
  UNIQUE (map, name)
);
CREATE TABLE transitions (
  seq BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  map TEXT NOT NULL REFERENCES maps(name) ON DELETE CASCADE,
  subscription BIGINT NOT NULL,
  map_version BIGINT NOT NULL,
  kind BIGINT NOT NULL,
  subject_id BIGINT NOT NULL,
  reference_id BIGINT,
  robot_id TEXT NOT NULL,
  timestamp_s DOUBLE PRECISION NOT NULL,
  recorded_unix_s DOUBLE PRECISION NOT NULL,
  subject BYTEA,
  reference BYTEA
);
CREATE INDEX transitions_by_map_version ON transitions(map, map_version);
CREATE INDEX transitions_by_subscription ON transitions(map, subscription);
-- Shared stores: where the writer of each map answers (map_leases.cpp).
CREATE TABLE map_holders (
  map TEXT PRIMARY KEY,
  address TEXT NOT NULL,
  backend_pid BIGINT NOT NULL,
  since_unix_s DOUBLE PRECISION NOT NULL
);
)sql";
static_assert(kPostgresBaseSchema == kSchemaVersion, "append the new migration for PostgreSQL too");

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

// The file at `path` opened as a database in WAL mode with full syncs.
StatusOr<Database> openSqliteStore(const std::string& path, const StoreOptions& options) {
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

// A shared store's session is ended by the server after this long without
// an answer from its host (idle + interval x count: 5 s), which frees its
// leases for a takeover.
constexpr int kLeaseKeepaliveIdleS = 2, kLeaseKeepaliveIntervalS = 1, kLeaseKeepaliveCount = 3;

// Migration m of the dialect's list brings the schema to versionAfter(m).
std::vector<const char*> migrationsOf(Dialect dialect) {
  if (dialect == Dialect::kPostgres) return {kPostgresBaseline};
  return {std::begin(kSqliteMigrations), std::end(kSqliteMigrations)};
}

int versionAfter(Dialect dialect, int migration) {
  return dialect == Dialect::kPostgres ? kPostgresBaseSchema + migration : migration + 1;
}

}  // namespace

StatusOr<Database> openStoreDatabase(const std::string& location, const StoreOptions& options) {
  if (isPostgresUrl(location)) return Database::open(location);
  return openSqliteStore(location, options);
}

Status setUpPostgresSession(Database& db, const StoreOptions& options) {
  // `durable` means on disk: a server set to synchronous_commit = off would
  // acknowledge commits it can still lose. Stricter settings (remote_apply
  // and the like) are kept.
  {
    SEMMAP_ASSIGN_OR_RETURN(Statement setting, db.prepare("SELECT current_setting('synchronous_commit')"));
    SEMMAP_ASSIGN_OR_RETURN(const bool has_setting, setting.step());
    if (!has_setting || setting.columnText(0) == "off") SEMMAP_RETURN_IF_ERROR(db.exec("SET synchronous_commit = on"));
  }
  // A shared store's leases are session locks: the server must notice a
  // holder whose network went away (no FIN, no RST) within seconds, not
  // after the kernel's two hours of TCP keepalive. (No effect over a Unix
  // socket, where a dead holder's connection closes at once.)
  if (!options.lease_address.empty()) {
    SEMMAP_RETURN_IF_ERROR(
        db.exec("SET tcp_keepalives_idle = " + std::to_string(kLeaseKeepaliveIdleS) +
                "; SET tcp_keepalives_interval = " + std::to_string(kLeaseKeepaliveIntervalS) +
                "; SET tcp_keepalives_count = " + std::to_string(kLeaseKeepaliveCount) + "; SET tcp_user_timeout = " +
                std::to_string(1000 * (kLeaseKeepaliveIdleS + kLeaseKeepaliveIntervalS * kLeaseKeepaliveCount))));
  }
  // One semmapd per database (schema, with a search_path) unless they share
  // it with a lease per map: a session lock, which PostgreSQL releases when
  // the connection ends, however its holder died. Sharing stores hold it
  // shared, so that neither kind opens the other's database.
  const bool shared = !options.lease_address.empty();
  const double lock_wait_s = options.lock_wait_s;
  SEMMAP_ASSIGN_OR_RETURN(Statement lock, db.prepare(std::string("SELECT ") +
                                                     (shared ? "pg_try_advisory_lock_shared" : "pg_try_advisory_lock") +
                                                     "(hashtext('semmap.store.' || current_schema()))"));
  constexpr auto kRetry = std::chrono::milliseconds(100);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(lock_wait_s);
  for (;;) {
    lock.reset();
    SEMMAP_ASSIGN_OR_RETURN(const bool row, lock.step());
    if (row && lock.columnInt(0) != 0) return Status::Ok();
    if (std::chrono::steady_clock::now() + kRetry > deadline) break;
    std::this_thread::sleep_for(kRetry);
  }
  return Status::FailedPrecondition(
      db.location() + " is in use by another semmapd (waited " + std::to_string(static_cast<int>(lock_wait_s)) +
      " s): " +
      (shared ? "one that writes it alone (without server.fleet_address); stop it or give the fleet another database"
              : "one instance writes one database (or schema: options=-csearch_path=NAME in the URL) unless all "
                "share it (server.fleet_address); stop the other or give this one its own"));
}

// Brings the schema of `db` up to kSchemaVersion in one transaction. On
// PostgreSQL, instances opening one database at once take turns (an
// advisory lock held to the transaction's end).
Status migrate(Database& db) {
  const std::string& where = db.location();
  const Dialect dialect = db.dialect();
  std::optional<Database::Transaction> serialized;
  if (dialect == Dialect::kPostgres) {
    SEMMAP_ASSIGN_OR_RETURN(Database::Transaction t, db.begin());
    serialized.emplace(std::move(t));
    SEMMAP_RETURN_IF_ERROR(db.exec("SELECT pg_advisory_xact_lock(hashtext('semmap.schema.' || current_schema()))"));
  }
  SEMMAP_RETURN_IF_ERROR(db.exec("CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL)"));
  int version = 0;
  {
    SEMMAP_ASSIGN_OR_RETURN(Statement read_version, db.prepare("SELECT version FROM schema_version"));
    SEMMAP_ASSIGN_OR_RETURN(const bool has_version, read_version.step());
    if (has_version) version = static_cast<int>(read_version.columnInt(0));
  }
  if (version > kSchemaVersion) {
    return Status::FailedPrecondition(where + " has schema version " + std::to_string(version) +
                                      ", written by a newer semmap (this one reads up to " +
                                      std::to_string(kSchemaVersion) + "); upgrade semmapd or use another --db");
  }
  if (version == kSchemaVersion) return serialized ? serialized->commit() : Status::Ok();
  const std::vector<const char*> migrations = migrationsOf(dialect);
  std::optional<Database::Transaction> migration = std::move(serialized);
  if (!migration) {
    SEMMAP_ASSIGN_OR_RETURN(Database::Transaction t, db.begin());
    migration.emplace(std::move(t));
  }
  if (dialect == Dialect::kPostgres && version != 0 && version < kPostgresBaseSchema) {
    return Status::DataLoss(where + " has schema version " + std::to_string(version) +
                            ", which no semmap wrote to PostgreSQL");
  }
  const int first = dialect == Dialect::kPostgres ? (version == 0 ? 0 : version - kPostgresBaseSchema + 1) : version;
  for (int m = first; m < static_cast<int>(migrations.size()); ++m) {
    const int to = versionAfter(dialect, m);
    Status s = db.exec(migrations[m]);
    if (s.ok() && dialect == Dialect::kSqlite && to == kConfirmsSchema) s = markConfirmingChanges(db);
    if (!s.ok()) return s.withContext("migrating " + where + " to schema version " + std::to_string(to));
  }
  SEMMAP_RETURN_IF_ERROR(db.exec("DELETE FROM schema_version"));
  SEMMAP_ASSIGN_OR_RETURN(Statement set_version, db.prepare("INSERT INTO schema_version (version) VALUES (?1)"));
  SEMMAP_RETURN_IF_ERROR(set_version.bind(1, std::int64_t{kSchemaVersion}).run());
  return migration->commit();
}

}  // namespace semmap::storage
