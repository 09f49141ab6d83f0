// Opening a store's database and bringing its schema up to kSchemaVersion.
#pragma once

#include <string>

#include "semmap/core/status.h"
#include "semmap/storage/map_store.h"
#include "semmap/storage/sql.h"

namespace semmap::storage {

// The SQLite file (WAL mode, full syncs, foreign keys on) or PostgreSQL
// database at `location`.
StatusOr<Database> openStoreDatabase(const std::string& location, const StoreOptions& options);
// A store's PostgreSQL session, at open and after a reconnection: commits
// that wait for the disk, and, unless the store is shared, its lock on its
// database (schema): FAILED_PRECONDITION if another store holds it for
// `options.lock_wait_s`.
Status setUpPostgresSession(Database& db, const StoreOptions& options);
// Errors name the location: a newer schema is FAILED_PRECONDITION.
Status migrate(Database& db);

}  // namespace semmap::storage
