// Durable maps: every map of a server in one database, with each object's
// full state, the map's counters and a bounded change log. The database is
// an SQLite file (WAL mode; the embedded default) or a PostgreSQL database
// named by a postgresql:// URL (sql.h); both hold the same tables and
// behave the same.
//
// Schema: a schema_version table and forward migrations run by open(); a
// database written by a newer semmap is refused. Writes are one transaction
// per commit() (a frame or a batch of frames); a commit that returned OK is
// on disk (SQLite: synchronous = FULL; PostgreSQL: synchronous_commit on or
// stricter).
//
// Threading: all methods may be called from any thread; they serialize on
// one connection. One store writes a database: a second semmapd opening the
// same PostgreSQL database (and schema) is refused while the first lives.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "semmap/core/object_map.h"
#include "semmap/core/status.h"
#include "semmap/core/wall_memory.h"
#include "semmap/storage/georeference.h"

namespace semmap::storage {

// 1: maps, objects, change log. 2: per-robot counters. 3: clouds in their
// own table. 4: the objects' existence filter state. 5: which changes
// confirmed their object. 6: the maps' remembered walls. 7: the map version
// of each object's last change. 8: subscriptions and their transitions.
// 9: the maps' georeference. 10: the remembered walls' heights (in the
// walls blob; the migration changes no table).
inline constexpr int kSchemaVersion = 10;

struct StoreOptions {
  static constexpr std::size_t kDefaultChangeLogRetention = 100'000;  // events kept per map
  std::size_t change_log_retention = kDefaultChangeLogRetention;
  // The SQLite VFS to open the file with; empty = the default. Tests give
  // their fault-injecting one (tests/support/fault_vfs.h). Not for PostgreSQL.
  std::string vfs;
  // PostgreSQL: how long open() waits for another store's lock on the
  // database (schema) before it is refused. A holder that died (SIGKILL, a
  // crash) lets go once PostgreSQL sees its connection closed, at once on
  // one host; a restart right after must not fail on it.
  static constexpr double kDefaultLockWaitS = 10.0;
  double lock_wait_s = kDefaultLockWaitS;
  // PostgreSQL: non-empty, several stores (semmapd instances) share the
  // database, each map written by the one that leases it (leaseMap), which
  // answers at this address (host:port, what other instances send clients
  // to). Empty: this store alone writes the database.
  std::string lease_address;
};

// One entry of a map's change log.
struct StoredChange {
  enum class Kind { kCreated = 1, kUpdated = 2, kRemoved = 3 };
  Kind kind = Kind::kCreated;
  std::uint64_t map_version = 0;
  ObjectId object_id;
  std::uint64_t object_version = 0;
  std::string robot_id;
  double timestamp_s = 0.0;      // the frame's
  double recorded_unix_s = 0.0;  // server wall clock
  std::optional<MapObject> object;  // its state after the change, without the cloud
  bool confirms = false;  // the change confirmed the object (it was tentative or new)
};

// A map's standing query. The store keeps its definition as the server
// encoded it.
struct StoredSubscription {
  std::uint64_t id = 0;  // unique within the map
  std::string name;
  std::string definition;
  std::uint64_t created_map_version = 0;
  double created_unix_s = 0.0;
};

// An object (reference_id unset) or pair starting or ceasing to satisfy a
// subscription.
struct StoredTransition {
  enum class Kind { kEnter = 1, kExit = 2 };
  Kind kind = Kind::kEnter;
  std::uint64_t subscription = 0;  // StoredSubscription::id
  std::uint64_t map_version = 0;
  ObjectId subject_id;
  std::optional<ObjectId> reference_id;
  std::string robot_id;
  double timestamp_s = 0.0;
  double recorded_unix_s = 0.0;
  // Their states then, without the clouds.
  std::optional<MapObject> subject, reference;
};

struct MapCounters {
  std::uint64_t map_version = 0;
  std::uint64_t frames_applied = 0;
  std::uint64_t frames_rejected = 0;
  std::uint64_t next_object_id = 1;
  double last_frame_timestamp_s = 0.0;
  double last_update_unix_s = 0.0;
};

// One robot's frames into one map.
struct RobotCounters {
  std::uint64_t frames_applied = 0;
  std::uint64_t frames_rejected = 0;
  double last_frame_timestamp_s = 0.0;
  double last_frame_unix_s = 0.0;
  // Where its camera was at its last applied frame (row-major T_map_camera;
  // empty = none yet) and how wide it sees: what a dashboard draws.
  std::vector<double> last_t_map_camera;
  double horizontal_fov_rad = 0.0;
  friend bool operator==(const RobotCounters&, const RobotCounters&) = default;
};

// What loadAll and loadMap read of each object.
enum class CloudLoading {
  kWithObjects,  // every object with its cloud
  kLater,        // the objects without their clouds, which loadCloudBatch reads
};

struct StoredMap {
  std::string name;
  std::string parameters;  // the configuration it was created with (TOML), for the record
  double created_unix_s = 0.0;
  MapCounters counters;
  std::map<std::string, RobotCounters> robots;
  ObjectMap objects;                  // ids and next id as stored
  bool clouds_deferred = false;       // read with CloudLoading::kLater: the objects' clouds are empty
  std::vector<StoredChange> changes;  // the most recent, oldest first
  std::vector<RememberedWall> walls;  // the mapper's structure memory
  std::optional<Georeference> georeference;       // unset: a local map
  std::vector<StoredSubscription> subscriptions;  // ascending id
  // The subscriptions' transitions of the map versions `changes` holds,
  // in map-version order.
  std::vector<StoredTransition> transitions;
};

// What a follower needs to catch up on a map: the log after a version, and
// the map's counters now, read as one state of the database.
struct StoredTail {
  MapCounters counters;
  std::map<std::string, RobotCounters> robots;
  std::vector<StoredChange> changes;          // map versions after the one asked for, oldest first
  std::vector<StoredTransition> transitions;  // of those versions
  // The log no longer holds every version after the one asked for (it was
  // trimmed): load the whole map instead.
  bool gap = false;
};

// What one commit writes for one map.
struct MapCommit {
  MapCounters counters;
  std::vector<const MapObject*> upserts;  // full state, cloud included
  std::vector<ObjectId> removed;
  std::vector<StoredChange> changes;
  std::vector<StoredTransition> transitions;
  std::map<std::string, RobotCounters> robots;  // the robots whose counters changed
  const std::vector<RememberedWall>* walls = nullptr;  // the map's remembered walls; nullptr: unchanged
};

class MapStore {
 public:
  // Opens (creating if needed) and migrates the SQLite file or PostgreSQL
  // database at `location`. Errors name it: not a database or damaged
  // (DATA_LOSS), written by a newer semmap (FAILED_PRECONDITION), read-only
  // or missing directory (FAILED_PRECONDITION), disk full
  // (RESOURCE_EXHAUSTED), PostgreSQL unreachable (UNAVAILABLE) or in use by
  // another store (FAILED_PRECONDITION), a password in the URL
  // (INVALID_ARGUMENT).
  static StatusOr<std::unique_ptr<MapStore>> open(const std::string& location, const StoreOptions& options = {});
  ~MapStore();

  // The file, or the URL.
  const std::string& location() const;

  // Every map with its objects and its last `max_changes` log entries.
  // kLater leaves the clouds out: most of a large map's bytes, and all a
  // query but a point-cloud one needs is there without them.
  StatusOr<std::vector<StoredMap>> loadAll(std::size_t max_changes,
                                           CloudLoading clouds = CloudLoading::kWithObjects);
  StatusOr<StoredMap> loadMap(const std::string& name, std::size_t max_changes,
                              CloudLoading clouds = CloudLoading::kWithObjects);

  using CloudBatch = std::vector<std::pair<ObjectId, EvidenceCloud>>;
  // The stored clouds of the first `batch_objects` objects of map `name`
  // with ids above `after` (fewer: the last batch), ascending id, read as one
  // state of the file; the store's lock is free between batches (other maps
  // commit meanwhile). A writer that changes the map between batches gets
  // each object as stored when its batch is read. A damaged cloud is
  // DATA_LOSS naming the object.
  StatusOr<CloudBatch> loadCloudBatch(const std::string& name, ObjectId after, std::size_t batch_objects);
  // The stored clouds of the objects `ids` of map `name` (an id without one
  // is left out), read as one state of the file.
  StatusOr<CloudBatch> loadCloudsOf(const std::string& name, const std::vector<ObjectId>& ids);
  // Object `id`'s stored cloud with the version of the object stored with
  // it; nullopt if map `name` has no such object.
  struct VersionedCloud {
    std::uint64_t object_version = 0;
    EvidenceCloud cloud;
  };
  StatusOr<std::optional<VersionedCloud>> loadCloudOf(const std::string& name, ObjectId id);

  Status createMap(const std::string& name, const std::string& parameters, double created_unix_s,
                   const std::optional<Georeference>& georeference = std::nullopt);
  // Sets (or with nullopt removes) the map's georeference; NOT_FOUND if the
  // map is not stored, INVALID_ARGUMENT if it is out of range.
  Status setGeoreference(const std::string& name, const std::optional<Georeference>& georeference);
  Status deleteMap(const std::string& name);
  // ALREADY_EXISTS when the map has a subscription of that name or id.
  Status addSubscription(const std::string& map, const StoredSubscription& subscription);
  // The subscription and its transitions; NOT_FOUND if there is none.
  Status deleteSubscription(const std::string& map, std::uint64_t id);
  // One transaction: counters, objects, log entries and transitions; trims
  // the log to the retention (transitions go with the versions they belong
  // to). On error nothing of it is stored.
  Status commit(const std::string& map, const MapCommit& commit);

  // The change log of map `name` after `after_version` (at most
  // `max_changes` entries, whole versions) and its counters now: what a
  // follower copy applies. NOT_FOUND if the map is not stored.
  StatusOr<StoredTail> loadTail(const std::string& name, std::uint64_t after_version, std::size_t max_changes);

  // Shared PostgreSQL stores (StoreOptions::lease_address): a map is written
  // only by the store that leases it. A lease is a PostgreSQL session lock:
  // it goes when the store's connection does (SIGKILL, a crash, a network
  // cut once PostgreSQL notices), and a store that reconnects takes its
  // leases again unless another store took them meanwhile. Writing a map
  // the store does not lease is FAILED_PRECONDITION; createMap takes the
  // lease of the new map. Each commit notifies the other stores
  // (CommitListener).
  //
  // Takes map `name` for this store when no live store leases it: true if
  // it now does (also when it already did).
  StatusOr<bool> leaseMap(const std::string& name);
  // The lease_address of the live store that leases map `name`; nullopt if
  // none does.
  StatusOr<std::optional<std::string>> leaseHolder(const std::string& name);
  Status releaseMap(const std::string& name);
  bool leases(const std::string& name) const;
  // The names of the stored maps, ascending.
  StatusOr<std::vector<std::string>> mapNames();

  // Stores `map` as another store read it (with its clouds): objects, log,
  // subscriptions and transitions, robots, walls; one transaction.
  // ALREADY_EXISTS if a map of that name is stored.
  Status importMap(const StoredMap& map);

  // A consistent copy of the whole database as an SQLite file at `path`
  // (SQLite: the online backup API; PostgreSQL: every map read in one
  // snapshot and imported into a new file, which then replaces `path`).
  Status backupTo(const std::string& path);

 private:
  struct State;
  explicit MapStore(std::unique_ptr<State> state);
  // loadAll reads through a memory map of up to this many bytes of the file
  // (SQLite caps it at its compile-time SQLITE_MAX_MMAP_SIZE, 2 GB by
  // default); the rest of the file, if any, is read as usual.
  static constexpr std::int64_t kLoadMemoryMapBytes = std::int64_t{1} << 40;
  Status setMemoryMapBytes(std::int64_t bytes);
  std::unique_ptr<State> state_;
};

}  // namespace semmap::storage
