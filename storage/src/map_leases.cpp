// Shared PostgreSQL stores: which store writes which map (map_store.h).
// A lease is a session-level advisory lock keyed by the schema and the map;
// map_holders says where the holder answers, and is believed only while the
// holder's session still holds the lock.
#include "map_store_state.h"

namespace semmap::storage {
namespace {

// The lock's key: one bigint per (schema, map).
constexpr const char* kLeaseKey = "hashtextextended('semmap.map.' || current_schema() || '.' || ?1, 0)";

}  // namespace

// Checked in the database, after any reconnection and on the session that
// then writes: the map_holders row names this session only while it holds
// the map's lock (a new session took the leases again, or lost them).
Status MapStore::State::requireLease(const std::string& map) {
  if (!shared()) return Status::Ok();
  SEMMAP_ASSIGN_OR_RETURN(const bool held, holdsInSession(map));
  if (held && leased.contains(map)) return Status::Ok();
  leased.erase(map);
  return Status::FailedPrecondition("this semmapd (" + options.lease_address + ") does not lease map '" + map +
                                    "' in " + path + ": another instance writes it");
}

StatusOr<bool> MapStore::State::holdsInSession(const std::string& map) {
  SEMMAP_ASSIGN_OR_RETURN(Statement held,
                          db.prepare("SELECT 1 FROM map_holders WHERE map = ?1 AND backend_pid = pg_backend_pid()"));
  held.bind(1, map);
  return held.step();
}

StatusOr<bool> MapStore::State::takeLease(const std::string& map) {
  if (!shared()) return Status::FailedPrecondition(path + " is not shared (StoreOptions::lease_address is empty)");
  // Held already by this session: the lock is not taken twice (it counts).
  SEMMAP_ASSIGN_OR_RETURN(const bool held, holdsInSession(map));
  if (held) {
    leased.insert(map);
    return true;
  }
  SEMMAP_ASSIGN_OR_RETURN(Statement lock, db.prepare(std::string("SELECT pg_try_advisory_lock(") + kLeaseKey + ")"));
  lock.bind(1, map);
  SEMMAP_ASSIGN_OR_RETURN(const bool row, lock.step());
  if (!row || lock.columnInt(0) == 0) return false;
  const Status recorded = recordHolder(map);
  if (!recorded.ok()) {
    (void)unlock(map);
    return recorded;
  }
  leased.insert(map);
  return true;
}

Status MapStore::State::recordHolder(const std::string& map) {
  SEMMAP_ASSIGN_OR_RETURN(
      Statement record,
      db.prepare("INSERT INTO map_holders (map, address, backend_pid, since_unix_s) VALUES (?1, ?2, pg_backend_pid(), "
                 "EXTRACT(EPOCH FROM clock_timestamp())) ON CONFLICT (map) DO UPDATE SET address = excluded.address, "
                 "backend_pid = excluded.backend_pid, since_unix_s = excluded.since_unix_s"));
  return record.bind(1, map).bind(2, options.lease_address).run();
}

Status MapStore::State::unlock(const std::string& map) {
  SEMMAP_ASSIGN_OR_RETURN(Statement forget,
                          db.prepare("DELETE FROM map_holders WHERE map = ?1 AND backend_pid = pg_backend_pid()"));
  SEMMAP_RETURN_IF_ERROR(forget.bind(1, map).run());
  SEMMAP_ASSIGN_OR_RETURN(Statement unlock, db.prepare(std::string("SELECT pg_advisory_unlock(") + kLeaseKey + ")"));
  SEMMAP_RETURN_IF_ERROR(unlock.bind(1, map).run());
  leased.erase(map);
  return Status::Ok();
}

// Every map leased before, or still to retake from an attempt that failed
// part way (the next call of the store tries again).
Status MapStore::State::retakeLeases() {
  retaking.insert(leased.begin(), leased.end());
  leased.clear();
  for (auto it = retaking.begin(); it != retaking.end();) {
    SEMMAP_RETURN_IF_ERROR(takeLease(*it).status());
    it = retaking.erase(it);
  }
  return Status::Ok();
}

StatusOr<bool> MapStore::leaseMap(const std::string& name) {
  MutexLock lock(state_->mutex);
  return state_->takeLease(name);
}

StatusOr<std::optional<std::string>> MapStore::leaseHolder(const std::string& name) {
  MutexLock lock(state_->mutex);
  SEMMAP_ASSIGN_OR_RETURN(
      Statement read,
      state_->db.prepare(std::string("SELECT h.address FROM map_holders h WHERE h.map = ?1 AND EXISTS (SELECT 1 FROM "
                                     "pg_locks l WHERE l.pid = h.backend_pid AND l.locktype = 'advisory' AND "
                                     "l.granted AND l.objsubid = 1 AND ((l.classid::bigint << 32) | "
                                     "l.objid::bigint) = ") +
                         kLeaseKey + ")"));
  read.bind(1, name);
  SEMMAP_ASSIGN_OR_RETURN(const bool row, read.step());
  if (!row) return std::optional<std::string>();
  return std::optional<std::string>(read.columnText(0));
}

Status MapStore::releaseMap(const std::string& name) {
  MutexLock lock(state_->mutex);
  if (!state_->leased.contains(name)) return Status::Ok();
  return state_->unlock(name);
}

bool MapStore::leases(const std::string& name) const {
  MutexLock lock(state_->mutex);
  return !state_->shared() || state_->leased.contains(name);
}

}  // namespace semmap::storage
