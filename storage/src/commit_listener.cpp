#include "semmap/storage/commit_listener.h"

#include "map_store_state.h"

namespace semmap::storage {

StatusOr<std::unique_ptr<CommitListener>> CommitListener::open(const std::string& location) {
  if (!isPostgresUrl(location)) {
    return Status::FailedPrecondition(location + ": only PostgreSQL stores notify their commits");
  }
  SEMMAP_ASSIGN_OR_RETURN(Database db, Database::open(location));
  SEMMAP_ASSIGN_OR_RETURN(Statement schema, db.prepare("SELECT current_schema()"));
  SEMMAP_ASSIGN_OR_RETURN(const bool row, schema.step());
  if (!row || schema.columnIsNull(0)) {
    return Status::FailedPrecondition(location + ": no current schema (is the search_path's schema missing?)");
  }
  std::string name = schema.columnText(0);
  return std::unique_ptr<CommitListener>(new CommitListener(std::move(db), std::move(name)));
}

StatusOr<std::set<std::string>> CommitListener::wait(std::chrono::milliseconds timeout) {
  SEMMAP_ASSIGN_OR_RETURN(const std::vector<std::string> payloads, db_.waitForNotifications(kCommitChannel, timeout));
  std::set<std::string> maps;
  const std::string prefix = schema_ + "/";
  for (const std::string& p : payloads) {
    if (p.starts_with(prefix)) maps.insert(p.substr(prefix.size()));
  }
  return maps;
}

}  // namespace semmap::storage
