// The SQLite backend of sql.h.
#include <sqlite3.h>

#include <utility>

#include "sql_backend.h"

namespace semmap::storage::sql_detail {
namespace {

Status statusFor(int rc, sqlite3* db, const std::string& path, const std::string& what) {
  const int primary = rc & 0xff;
  std::string message = what + " (" + path + "): " + (db ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
  if (db && std::string(sqlite3_errmsg(db)) != sqlite3_errstr(rc)) message += std::string(" [") + sqlite3_errstr(rc) + "]";
  // A failed write is nearly always a full disk or a file size limit (the
  // errno behind it is not reliably kept by SQLite).
  if (rc == SQLITE_IOERR_WRITE || rc == SQLITE_IOERR_FSYNC || rc == SQLITE_IOERR_TRUNCATE) {
    return Status::ResourceExhausted(message + " (could not write: disk full, file size limit or a failing disk); "
                                               "free disk space");
  }
  switch (primary) {
    case SQLITE_FULL:
      return Status::ResourceExhausted(message + "; free disk space (or raise the file size limit)");
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return Status::DataLoss(message + "; the file is not a semmap database or is damaged: restore a backup or "
                                        "move it away");
    case SQLITE_READONLY:
    case SQLITE_CANTOPEN:
    case SQLITE_PERM:
      return Status::FailedPrecondition(message + "; check that the path exists and is writable");
    case SQLITE_IOERR:
      return Status::Unavailable(message);
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      return Status::Unavailable(message + "; is another semmapd using this database?");
    default:
      return Status::Internal(message);
  }
}

class SqliteStatement final : public StatementImpl {
 public:
  SqliteStatement(sqlite3_stmt* statement, sqlite3* db, const std::string& path)
      : statement_(statement), db_(db), path_(path) {}
  ~SqliteStatement() override { sqlite3_finalize(statement_); }

  void bind(int index, std::int64_t value) override { bindResult(index, sqlite3_bind_int64(statement_, index, value)); }
  void bind(int index, double value) override { bindResult(index, sqlite3_bind_double(statement_, index, value)); }
  void bind(int index, std::string_view text) override {
    bindResult(index, sqlite3_bind_text64(statement_, index, text.data(), text.size(), SQLITE_TRANSIENT, SQLITE_UTF8));
  }
  void bindBlob(int index, std::span<const std::uint8_t> bytes) override {
    // A zero-length blob is still a blob, not NULL.
    static const std::uint8_t kEmpty = 0;
    bindResult(index, sqlite3_bind_blob64(statement_, index, bytes.empty() ? &kEmpty : bytes.data(), bytes.size(),
                                          SQLITE_TRANSIENT));
  }
  void bindNull(int index) override { bindResult(index, sqlite3_bind_null(statement_, index)); }

  StatusOr<bool> step() override {
    if (!bind_status_.ok()) return bind_status_;
    const int rc = sqlite3_step(statement_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    return statusFor(rc, db_, path_, std::string("running \"") + sqlite3_sql(statement_) + "\"");
  }

  void reset() override {
    sqlite3_reset(statement_);
    sqlite3_clear_bindings(statement_);
    bind_status_ = Status::Ok();
  }

  std::int64_t columnInt(int column) const override { return sqlite3_column_int64(statement_, column); }
  double columnDouble(int column) const override { return sqlite3_column_double(statement_, column); }
  std::string columnText(int column) const override {
    const auto* text = sqlite3_column_text(statement_, column);
    return text ? std::string(reinterpret_cast<const char*>(text),
                              static_cast<std::size_t>(sqlite3_column_bytes(statement_, column)))
                : std::string();
  }
  std::span<const std::uint8_t> columnBlob(int column) const override {
    const auto* data = static_cast<const std::uint8_t*>(sqlite3_column_blob(statement_, column));
    return {data, data ? static_cast<std::size_t>(sqlite3_column_bytes(statement_, column)) : 0};
  }
  bool columnIsNull(int column) const override { return sqlite3_column_type(statement_, column) == SQLITE_NULL; }

 private:
  // The first failed bind, reported by step().
  void bindResult(int index, int rc) {
    if (rc != SQLITE_OK && bind_status_.ok()) {
      bind_status_ = statusFor(rc, db_, path_, "binding parameter " + std::to_string(index));
    }
  }

  sqlite3_stmt* statement_;
  sqlite3* db_;
  const std::string& path_;  // the connection's, which outlives its statements
  Status bind_status_;
};

class SqliteConnection final : public ConnectionImpl {
 public:
  SqliteConnection(sqlite3* db, const std::string& path) : ConnectionImpl(path), db_(db) {}
  ~SqliteConnection() override { sqlite3_close(db_); }

  Dialect dialect() const override { return Dialect::kSqlite; }

  Status exec(const std::string& sql) override {
    char* message = nullptr;
    const int rc = sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &message);
    sqlite3_free(message);
    if (rc != SQLITE_OK) return error(rc, "running \"" + sql.substr(0, 60) + (sql.size() > 60 ? "...\"" : "\""));
    return Status::Ok();
  }

  StatusOr<std::unique_ptr<StatementImpl>> prepare(const std::string& sql) override {
    sqlite3_stmt* statement = nullptr;
    const int rc = sqlite3_prepare_v3(db_, sql.c_str(), static_cast<int>(sql.size()), SQLITE_PREPARE_PERSISTENT,
                                      &statement, nullptr);
    if (rc != SQLITE_OK) return error(rc, "preparing \"" + sql + "\"");
    return std::unique_ptr<StatementImpl>(std::make_unique<SqliteStatement>(statement, db_, location()));
  }

  Status beginWrite() override { return exec("BEGIN IMMEDIATE"); }
  Status beginRead() override { return exec("BEGIN DEFERRED"); }
  Status commit() override { return exec("COMMIT"); }
  Status rollback() override { return exec("ROLLBACK"); }
  std::int64_t changes() const override { return sqlite3_changes64(db_); }
  StatusOr<std::vector<std::string>> waitForNotifications(const std::string&, std::chrono::milliseconds) override {
    return Status::FailedPrecondition(location() + ": SQLite has no notifications; share maps through PostgreSQL");
  }

  StatusOr<std::string> integrityCheck() override {
    SEMMAP_ASSIGN_OR_RETURN(std::unique_ptr<StatementImpl> check, prepare("PRAGMA integrity_check"));
    std::string result;
    for (;;) {
      SEMMAP_ASSIGN_OR_RETURN(const bool row, check->step());
      if (!row) break;
      result += (result.empty() ? "" : "; ") + check->columnText(0);
    }
    return result;
  }

  Status backupTo(const std::string& path) override {
    sqlite3* target = nullptr;
    int rc = sqlite3_open_v2(path.c_str(), &target, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr);
    if (rc != SQLITE_OK) {
      Status s = statusFor(rc, target, path, "cannot create the backup file");
      sqlite3_close(target);
      return s;
    }
    sqlite3_backup* backup = sqlite3_backup_init(target, "main", db_, "main");
    if (!backup) {
      Status s = statusFor(sqlite3_errcode(target), target, path, "cannot start the backup");
      sqlite3_close(target);
      return s;
    }
    rc = sqlite3_backup_step(backup, -1);  // all pages at once: the copy is one consistent state
    sqlite3_backup_finish(backup);
    Status s = rc == SQLITE_DONE ? Status::Ok() : statusFor(rc, target, path, "backup failed");
    if (s.ok()) {
      rc = sqlite3_errcode(target);
      if (rc != SQLITE_OK) s = statusFor(rc, target, path, "backup failed");
    }
    sqlite3_close(target);
    return s;
  }

 private:
  Status error(int rc, const std::string& what) const { return statusFor(rc, db_, location(), what); }
  sqlite3* db_;
};

}  // namespace

StatusOr<std::unique_ptr<ConnectionImpl>> openSqlite(const std::string& path, Database::Mode mode,
                                                     const std::string& vfs) {
  sqlite3* db = nullptr;
  const int flags =
      (mode == Database::Mode::kReadOnly ? SQLITE_OPEN_READONLY : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE) |
      SQLITE_OPEN_NOMUTEX;
  const int rc = sqlite3_open_v2(path.c_str(), &db, flags, vfs.empty() ? nullptr : vfs.c_str());
  if (rc != SQLITE_OK) {
    Status s = statusFor(rc, db, path, "cannot open the database");
    sqlite3_close(db);
    return s;
  }
  sqlite3_extended_result_codes(db, 1);
  return std::unique_ptr<ConnectionImpl>(std::make_unique<SqliteConnection>(db, path));
}

}  // namespace semmap::storage::sql_detail
