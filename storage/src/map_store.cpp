#include "semmap/storage/map_store.h"

#include <algorithm>
#include <bit>
#include <cstring>
#include <filesystem>
#include <memory>
#include <optional>
#include <utility>
#include <vector>

#include "map_store_state.h"
#include "object_codec.h"
#include "postgis.h"
#include "schema.h"
#include "semmap/core/mutex.h"
#include "semmap/storage/sql.h"

namespace semmap::storage {
namespace {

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

// "a, b, c" as {"a", "b", "c"}.
std::vector<std::string> columnList(const std::string& comma_separated) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start < comma_separated.size()) {
    std::size_t end = comma_separated.find(',', start);
    if (end == std::string::npos) end = comma_separated.size();
    std::string c = comma_separated.substr(start, end - start);
    c.erase(0, c.find_first_not_of(' '));
    c.erase(c.find_last_not_of(' ') + 1);
    if (!c.empty()) out.push_back(c);
    start = end + 1;
  }
  return out;
}

// An insert that replaces the row with the same `key` (SQLite >= 3.24 and
// PostgreSQL share the syntax): `columns` are bound to ?1, ?2 ... in order.
std::string upsertSql(const std::string& table, const std::vector<std::string>& columns, const std::string& key) {
  const std::vector<std::string> keys = columnList(key);
  std::string names, values, updates;
  for (std::size_t i = 0; i < columns.size(); ++i) {
    const std::string& c = columns[i];
    names += (i ? ", " : "") + c;
    values += (i ? ", ?" : "?") + std::to_string(i + 1);
    if (std::find(keys.begin(), keys.end(), c) == keys.end())
      updates += (updates.empty() ? "" : ", ") + c + " = excluded." + c;
  }
  return "INSERT INTO " + table + " (" + names + ") VALUES (" + values + ") ON CONFLICT (" + key + ") DO UPDATE SET " +
         updates;
}

}  // namespace

// Trimming scans the retained entries, so it runs every this many commits:
// a map keeps at least `change_log_retention` entries and at most this many
// frames' worth more.
constexpr int kTrimEveryCommits = 64;

MapStore::MapStore(std::unique_ptr<State> state) : state_(std::move(state)) {}
MapStore::~MapStore() = default;

const std::string& MapStore::location() const { return state_->path; }

// Every write goes through statements prepared here, once.
Status MapStore::State::prepareStatements() {
  Database& d = db;
  SEMMAP_ASSIGN_OR_RETURN(
      upsert_object,
      d.prepare(upsertSql("objects", columnList(std::string("map, ") + kObjectColumnsButCloud + kNullableObjectColumns),
                          "map, id")));
  SEMMAP_ASSIGN_OR_RETURN(delete_object, d.prepare("DELETE FROM objects WHERE map = ?1 AND id = ?2"));
  SEMMAP_ASSIGN_OR_RETURN(upsert_cloud, d.prepare(upsertSql("object_clouds", {"map", "id", "cloud"}, "map, id")));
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
  if (postgis) {
    SEMMAP_ASSIGN_OR_RETURN(upsert_footprint, d.prepare(upsertFootprintSql(*postgis)));
    SEMMAP_ASSIGN_OR_RETURN(delete_footprint, d.prepare("DELETE FROM object_footprints WHERE map = ?1 AND id = ?2"));
  }
  if (shared()) {
    SEMMAP_ASSIGN_OR_RETURN(notify_commit, d.prepare(std::string("SELECT pg_notify('") + kCommitChannel +
                                                     "', current_schema() || '/' || ?1)"));
  }
  SEMMAP_ASSIGN_OR_RETURN(upsert_robot, d.prepare(upsertSql("robots",
                                                            {"map", "robot_id", "frames_applied", "frames_rejected",
                                                             "last_frame_timestamp_s", "last_frame_unix_s",
                                                             "last_t_map_camera", "horizontal_fov_rad"},
                                                            "map, robot_id")));
  return Status::Ok();
}

StatusOr<std::unique_ptr<MapStore>> MapStore::open(const std::string& path, const StoreOptions& options) {
  SEMMAP_ASSIGN_OR_RETURN(Database db, openStoreDatabase(path, options));
  if (!options.lease_address.empty() && db.dialect() != Dialect::kPostgres) {
    return Status::InvalidArgument(path + ": only a PostgreSQL database can be shared by several semmapd");
  }
  if (db.dialect() == Dialect::kPostgres) SEMMAP_RETURN_IF_ERROR(setUpPostgresSession(db, options));
  SEMMAP_RETURN_IF_ERROR(migrate(db));
  std::optional<std::string> postgis;
  if (db.dialect() == Dialect::kPostgres) {
    SEMMAP_ASSIGN_OR_RETURN(postgis, postgisSchema(db));
    if (postgis) SEMMAP_RETURN_IF_ERROR(ensureFootprints(db, *postgis).withContext("PostGIS footprints"));
  }
  auto state = std::make_unique<State>(std::move(db), options);
  state->postgis = std::move(postgis);
  {
    MutexLock lock(state->mutex);  // no other thread has the store yet; for the analysis
    state->db.onReconnect([st = state.get()] {
      st->mutex.assertHeld();  // the store's calls reconnect, under its lock
      SEMMAP_RETURN_IF_ERROR(setUpPostgresSession(st->db, st->options));
      return st->retakeLeases();
    });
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
  const std::string shell = db.dialect() == Dialect::kSqlite ? "sqlite3 '" + path + "'" : "psql '" + path + "' -c";
  const std::string remedy = "; semmapd cannot serve it: remove the georeference with " + shell +
                             " \"UPDATE maps SET geo_latitude_deg = NULL, geo_longitude_deg = NULL, geo_altitude_m "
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
  s.bind(1, name).bind(2, static_cast<std::int64_t>(std::min<std::size_t>(max_changes, INT64_MAX)));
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

// Map `name` as stored, read inside the caller's read transaction.
StatusOr<StoredMap> readMap(Database& db, const std::string& name, const std::string& path, std::size_t max_changes,
                            CloudLoading clouds) {
  StoredMap map;
  SEMMAP_RETURN_IF_ERROR(readMapRow(db, name, path, map));
  SEMMAP_ASSIGN_OR_RETURN(std::vector<std::shared_ptr<MapObject>> objects_read,
                          readObjects(db, name, path, map.counters.next_object_id));
  if (clouds == CloudLoading::kWithObjects) SEMMAP_RETURN_IF_ERROR(readClouds(db, name, path, objects_read));
  std::vector<std::shared_ptr<const MapObject>> objects(std::make_move_iterator(objects_read.begin()),
                                                       std::make_move_iterator(objects_read.end()));
  // Ids are the table's primary key per map, read in ascending order.
  std::optional<ObjectMap> restored = ObjectMap::restored(map.counters.next_object_id, std::move(objects));
  if (!restored) return Status::DataLoss("map '" + name + "' in " + path + " has objects with repeated ids");
  map.objects = std::move(*restored);
  map.clouds_deferred = clouds == CloudLoading::kLater;
  SEMMAP_ASSIGN_OR_RETURN(map.robots, readRobots(db, name, path));
  SEMMAP_ASSIGN_OR_RETURN(map.changes, readChangeLog(db, name, path, max_changes));
  SEMMAP_RETURN_IF_ERROR(readStandingQueries(db, name, path, map));
  return map;
}

StatusOr<std::vector<std::string>> readMapNames(Database& db) {
  SEMMAP_ASSIGN_OR_RETURN(Statement list, db.prepare("SELECT name FROM maps ORDER BY name"));
  std::vector<std::string> names;
  for (;;) {
    SEMMAP_ASSIGN_OR_RETURN(const bool row, list.step());
    if (!row) return names;
    names.push_back(list.columnText(0));
  }
}

}  // namespace

StatusOr<StoredTail> MapStore::loadTail(const std::string& name, std::uint64_t after_version, std::size_t max_changes) {
  MutexLock lock(state_->mutex);
  Database& db = state_->db;
  SEMMAP_ASSIGN_OR_RETURN(Database::Transaction read, db.beginRead());
  StoredMap row;
  SEMMAP_RETURN_IF_ERROR(readMapRow(db, name, location(), row));
  StoredTail tail;
  tail.counters = row.counters;
  if (tail.counters.map_version <= after_version) return tail;
  SEMMAP_ASSIGN_OR_RETURN(tail.robots, readRobots(db, name, location()));
  SEMMAP_ASSIGN_OR_RETURN(Statement oldest, db.prepare("SELECT MIN(map_version) FROM changes WHERE map = ?1"));
  oldest.bind(1, name);
  SEMMAP_ASSIGN_OR_RETURN(const bool has_oldest, oldest.step());
  if (!has_oldest || oldest.columnIsNull(0) || static_cast<std::uint64_t>(oldest.columnInt(0)) > after_version + 1) {
    tail.gap = true;
    return tail;
  }
  SEMMAP_ASSIGN_OR_RETURN(Statement s, db.prepare(std::string("SELECT ") + kChangeColumns +
                                                  " FROM changes WHERE map = ?1 AND map_version > ?2 ORDER BY "
                                                  "map_version, seq LIMIT ?3"));
  s.bind(1, name)
      .bind(2, asInt(after_version))
      .bind(3, static_cast<std::int64_t>(std::min<std::size_t>(max_changes, INT64_MAX - 1) + 1));
  StatusOr<std::vector<StoredChange>> changes = readChanges(s);
  if (!changes.ok()) return changes.status().withContext("map '" + name + "' in " + location());
  if (changes->size() > max_changes) {
    tail.gap = true;
    return tail;
  }
  tail.changes = std::move(*changes);
  SEMMAP_ASSIGN_OR_RETURN(tail.transitions, readTransitions(db, name, after_version + 1));
  return tail;
}

StatusOr<std::vector<std::string>> MapStore::mapNames() {
  MutexLock lock(state_->mutex);
  return readMapNames(state_->db);
}

StatusOr<StoredMap> MapStore::loadMap(const std::string& name, std::size_t max_changes, CloudLoading clouds) {
  MutexLock lock(state_->mutex);
  // The map's row, objects, robots and change log as one state of the database.
  SEMMAP_ASSIGN_OR_RETURN(Database::Transaction read, state_->db.beginRead());
  return readMap(state_->db, name, location(), max_changes, clouds);
}

Status MapStore::setMemoryMapBytes(std::int64_t bytes) {
  MutexLock lock(state_->mutex);
  if (state_->db.dialect() != Dialect::kSqlite) return Status::Ok();
  return state_->db.exec("PRAGMA mmap_size = " + std::to_string(bytes));
}

StatusOr<std::vector<StoredMap>> MapStore::loadAll(std::size_t max_changes, CloudLoading clouds) {
  std::vector<std::string> names;
  {
    MutexLock lock(state_->mutex);
    SEMMAP_ASSIGN_OR_RETURN(names, readMapNames(state_->db));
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
    SEMMAP_ASSIGN_OR_RETURN(CloudBatch::value_type cloud, readCloud(read, name, location()));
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
    SEMMAP_ASSIGN_OR_RETURN(CloudBatch::value_type cloud, readCloud(read, name, location()));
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
  SEMMAP_ASSIGN_OR_RETURN(CloudBatch::value_type cloud, readCloud(read, name, location()));
  return std::optional<VersionedCloud>(VersionedCloud{static_cast<std::uint64_t>(read.columnInt(2)), std::move(cloud.second)});
}

Status MapStore::createMap(const std::string& name, const std::string& parameters, double created_unix_s,
                           const std::optional<Georeference>& georeference) {
  MutexLock lock(state_->mutex);
  const bool leased_before = state_->leased.contains(name);
  if (state_->shared()) {
    SEMMAP_ASSIGN_OR_RETURN(const bool taken, state_->takeLease(name));
    if (!taken) return Status::AlreadyExists("map '" + name + "' is being created or written by another semmapd");
  }
  const Status created = state_->insertMapAlone(name, parameters, created_unix_s, georeference);
  if (!created.ok() && state_->shared() && !leased_before)
    (void)state_->unlock(name);  // not this store's map after all
  return created;
}

Status MapStore::State::insertMapAlone(const std::string& name, const std::string& parameters, double created_unix_s,
                                       const std::optional<Georeference>& georeference) {
  SEMMAP_ASSIGN_OR_RETURN(Database::Transaction t, db.begin());
  SEMMAP_RETURN_IF_ERROR(insertMap(name, parameters, created_unix_s, georeference));
  return t.commit();
}

Status MapStore::State::insertMap(const std::string& name, const std::string& parameters, double created_unix_s,
                                  const std::optional<Georeference>& georeference) {
  SEMMAP_ASSIGN_OR_RETURN(
      Statement insert,
      db.prepare("INSERT INTO maps (name, parameters, created_unix_s, map_version, frames_applied, frames_rejected, "
                 "next_object_id, last_frame_timestamp_s, last_update_unix_s) VALUES (?1, ?2, ?3, 0, 0, 0, 1, 0, 0)"));
  SEMMAP_RETURN_IF_ERROR(insert.bind(1, name).bind(2, parameters).bind(3, created_unix_s).run());
  return writeGeoreference(name, georeference);
}

Status MapStore::setGeoreference(const std::string& name, const std::optional<Georeference>& georeference) {
  MutexLock lock(state_->mutex);
  SEMMAP_RETURN_IF_ERROR(state_->requireLease(name));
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
  SEMMAP_RETURN_IF_ERROR(state_->requireLease(name));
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
    if (upsert_footprint) SEMMAP_RETURN_IF_ERROR(writeFootprint(map, *o));
  }
  for (ObjectId id : commit.removed) {
    delete_object->reset();
    SEMMAP_RETURN_IF_ERROR(delete_object->bind(1, map).bind(2, asInt(id.value)).run());
    delete_cloud->reset();
    SEMMAP_RETURN_IF_ERROR(delete_cloud->bind(1, map).bind(2, asInt(id.value)).run());
    if (delete_footprint) {
      delete_footprint->reset();
      SEMMAP_RETURN_IF_ERROR(delete_footprint->bind(1, map).bind(2, asInt(id.value)).run());
    }
  }
  return Status::Ok();
}

Status MapStore::State::writeFootprint(const std::string& map, const MapObject& o) {
  Statement& s = *upsert_footprint;
  s.reset();
  s.bind(1, map).bind(2, asInt(o.id.value)).bind(3, o.label).bind(4, asInt(o.version)).bind(5, o.likelihood);
  const std::string wkt = footprintWkt(o.shapes.footprint);
  if (wkt.empty()) {
    s.bindNull(6);
  } else {
    s.bind(6, wkt);
  }
  return s.run();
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
  if (db.changes() != 1) return Status::NotFound("map '" + map + "' is not in " + db.location());
  return Status::Ok();
}

Status MapStore::commit(const std::string& map, const MapCommit& commit) {
  MutexLock lock(state_->mutex);
  SEMMAP_ASSIGN_OR_RETURN(Database::Transaction t, state_->db.begin());
  SEMMAP_RETURN_IF_ERROR(state_->requireLease(map));  // in the transaction, on its session
  SEMMAP_RETURN_IF_ERROR(state_->writeCommit(map, commit));
  if (state_->notify_commit) {  // delivered when the transaction commits
    state_->notify_commit->reset();
    SEMMAP_RETURN_IF_ERROR(state_->notify_commit->bind(1, map).run());
  }
  return t.commit();
}

Status MapStore::State::writeCommit(const std::string& map, const MapCommit& commit) {
  SEMMAP_RETURN_IF_ERROR(writeObjects(map, commit));
  SEMMAP_RETURN_IF_ERROR(writeChanges(map, commit.changes));
  SEMMAP_RETURN_IF_ERROR(writeTransitions(map, commit.transitions));
  SEMMAP_RETURN_IF_ERROR(writeRobots(map, commit.robots));
  if (commit.walls) SEMMAP_RETURN_IF_ERROR(writeWalls(map, *commit.walls));
  SEMMAP_RETURN_IF_ERROR(writeCounters(map, commit.counters));
  if (!commit.changes.empty()) SEMMAP_RETURN_IF_ERROR(trimChangeLog(map));
  return Status::Ok();
}

Status MapStore::addSubscription(const std::string& map, const StoredSubscription& subscription) {
  MutexLock lock(state_->mutex);
  SEMMAP_RETURN_IF_ERROR(state_->requireLease(map));
  return state_->insertSubscription(map, subscription);
}

Status MapStore::State::insertSubscription(const std::string& map, const StoredSubscription& subscription) {
  SEMMAP_ASSIGN_OR_RETURN(
      Statement insert,
      db.prepare("INSERT INTO subscriptions (map, id, name, definition, created_map_version, created_unix_s) VALUES "
                 "(?1, ?2, ?3, ?4, ?5, ?6)"));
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
  SEMMAP_RETURN_IF_ERROR(state_->requireLease(map));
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

Status MapStore::importMap(const StoredMap& map) {
  if (map.clouds_deferred)
    return Status::InvalidArgument("importMap: map '" + map.name + "' was read without its clouds");
  MutexLock lock(state_->mutex);
  SEMMAP_ASSIGN_OR_RETURN(Database::Transaction t, state_->db.begin());
  SEMMAP_RETURN_IF_ERROR(state_->insertMap(map.name, map.parameters, map.created_unix_s, map.georeference));
  for (const StoredSubscription& s : map.subscriptions) SEMMAP_RETURN_IF_ERROR(state_->insertSubscription(map.name, s));
  MapCommit all;
  all.counters = map.counters;
  for (const auto& [id, object] : map.objects.objects()) all.upserts.push_back(&object);
  all.changes = map.changes;
  all.transitions = map.transitions;
  all.robots = map.robots;
  all.walls = &map.walls;
  SEMMAP_RETURN_IF_ERROR(state_->writeCommit(map.name, all));
  return t.commit();
}

Status MapStore::backupTo(const std::string& path) {
  MutexLock lock(state_->mutex);
  if (state_->db.dialect() == Dialect::kSqlite) return state_->db.backupTo(path);
  return state_->copyTo(path);
}

// Every map, read in one REPEATABLE READ transaction, written to a new SQLite
// file beside `target` that then replaces it.
Status MapStore::State::copyTo(const std::string& target) {
  const std::string partial = target + ".partial";
  std::error_code ec;
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(partial + suffix, ec);
  {
    StoreOptions copy_options;  // an SQLite file of its own: neither shared nor through a test's VFS
    copy_options.change_log_retention = options.change_log_retention;
    SEMMAP_ASSIGN_OR_RETURN(std::unique_ptr<MapStore> copy, MapStore::open(partial, copy_options));
    SEMMAP_ASSIGN_OR_RETURN(Database::Transaction read, db.beginRead());
    SEMMAP_ASSIGN_OR_RETURN(const std::vector<std::string> names, readMapNames(db));
    for (const std::string& name : names) {
      SEMMAP_ASSIGN_OR_RETURN(const StoredMap map, readMap(db, name, path, SIZE_MAX, CloudLoading::kWithObjects));
      const Status copied = copy->importMap(map);
      if (!copied.ok()) return copied.withContext("copying map '" + name + "' to " + partial);
    }
  }
  std::filesystem::rename(partial, target, ec);
  if (ec) return Status::FailedPrecondition("cannot move the copy " + partial + " to " + target + ": " + ec.message());
  return Status::Ok();
}

}  // namespace semmap::storage
