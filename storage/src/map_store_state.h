// What a MapStore holds: its connection, prepared statements and leases.
// Private to storage/src (map_store.cpp, map_leases.cpp).
#pragma once

#include <map>
#include <optional>
#include <set>
#include <string>

#include "semmap/core/mutex.h"
#include "semmap/storage/map_store.h"
#include "semmap/storage/sql.h"

namespace semmap::storage {

// Shared stores notify each commit on this channel, with "schema/map".
inline constexpr const char* kCommitChannel = "semmap_commits";

struct MapStore::State {
  State(Database d, const StoreOptions& o) : path(d.location()), options(o), db(std::move(d)) {}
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
  // A shared store (StoreOptions::lease_address): the maps it leases, and
  // the statement that tells other stores of a commit.
  std::set<std::string> leased SEMMAP_GUARDED_BY(mutex);
  std::set<std::string> retaking SEMMAP_GUARDED_BY(mutex);  // leases a reconnection has yet to take again
  std::optional<Statement> notify_commit SEMMAP_GUARDED_BY(mutex);
  // PostGIS installed (postgis.h): its quoted schema, and the footprints' writers.
  std::optional<std::string> postgis;
  std::optional<Statement> upsert_footprint SEMMAP_GUARDED_BY(mutex), delete_footprint SEMMAP_GUARDED_BY(mutex);

  bool shared() const { return !options.lease_address.empty(); }
  // OK when the store may write map `map`: not shared, or this session
  // holds the map's lease (asked of the database: call it on the session
  // that writes, after any reconnection).
  Status requireLease(const std::string& map) SEMMAP_REQUIRES(mutex);
  StatusOr<bool> holdsInSession(const std::string& map) SEMMAP_REQUIRES(mutex);
  // After a reconnection: the leases again, of those maps no other store
  // took meanwhile (the others are dropped from `leased`).
  Status retakeLeases() SEMMAP_REQUIRES(mutex);
  StatusOr<bool> takeLease(const std::string& map) SEMMAP_REQUIRES(mutex);
  Status recordHolder(const std::string& map) SEMMAP_REQUIRES(mutex);
  Status unlock(const std::string& map) SEMMAP_REQUIRES(mutex);

  // The writers of a commit, a table each; the caller holds the transaction.
  Status writeObjects(const std::string& map, const MapCommit& commit) SEMMAP_REQUIRES(mutex);
  Status writeChanges(const std::string& map, const std::vector<StoredChange>& changes) SEMMAP_REQUIRES(mutex);
  Status writeTransitions(const std::string& map, const std::vector<StoredTransition>& transitions)
      SEMMAP_REQUIRES(mutex);
  Status writeRobots(const std::string& map, const std::map<std::string, RobotCounters>& robots) SEMMAP_REQUIRES(mutex);
  Status writeWalls(const std::string& map, const std::vector<RememberedWall>& walls) SEMMAP_REQUIRES(mutex);
  Status writeGeoreference(const std::string& map, const std::optional<Georeference>& g) SEMMAP_REQUIRES(mutex);
  Status writeCounters(const std::string& map, const MapCounters& k) SEMMAP_REQUIRES(mutex);
  Status writeCommit(const std::string& map, const MapCommit& commit) SEMMAP_REQUIRES(mutex);
  Status writeFootprint(const std::string& map, const MapObject& o) SEMMAP_REQUIRES(mutex);
  Status insertMap(const std::string& name, const std::string& parameters, double created_unix_s,
                   const std::optional<Georeference>& georeference) SEMMAP_REQUIRES(mutex);
  // insertMap in a transaction of its own.
  Status insertMapAlone(const std::string& name, const std::string& parameters, double created_unix_s,
                        const std::optional<Georeference>& georeference) SEMMAP_REQUIRES(mutex);
  Status insertSubscription(const std::string& map, const StoredSubscription& subscription) SEMMAP_REQUIRES(mutex);
  Status copyTo(const std::string& target) SEMMAP_REQUIRES(mutex);
  // Every kTrimEveryCommits commits that logged changes.
  Status trimChangeLog(const std::string& map) SEMMAP_REQUIRES(mutex);
  Status prepareStatements() SEMMAP_REQUIRES(mutex);
};

}  // namespace semmap::storage
