// Shared PostgreSQL stores (StoreOptions::lease_address): the maps that
// other stores commit to, as they commit (LISTEN / NOTIFY), on a connection
// of its own. A notification may be missed (a reconnection): a follower
// also looks at its maps' versions now and then.
//
// Threading: one thread at a time.
#pragma once

#include <chrono>
#include <memory>
#include <set>
#include <string>

#include "semmap/core/status.h"
#include "semmap/storage/sql.h"

namespace semmap::storage {

class CommitListener {
 public:
  static StatusOr<std::unique_ptr<CommitListener>> open(const std::string& location);

  // The maps of this database (schema) committed to within `timeout`, not
  // waiting longer than that: empty if none was.
  StatusOr<std::set<std::string>> wait(std::chrono::milliseconds timeout);

 private:
  CommitListener(Database db, std::string schema) : db_(std::move(db)), schema_(std::move(schema)) {}
  Database db_;
  std::string schema_;
};

}  // namespace semmap::storage
