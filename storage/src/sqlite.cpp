#include "semmap/storage/sqlite.h"

#include <sqlite3.h>

#include <utility>

namespace semmap::storage {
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

}  // namespace

// --- Statement ---

Statement::Statement(sqlite3_stmt* statement, sqlite3* db, std::string path)
    : statement_(statement), db_(db), path_(std::move(path)) {}

Statement::Statement(Statement&& other) noexcept
    : statement_(std::exchange(other.statement_, nullptr)),
      db_(other.db_),
      path_(std::move(other.path_)),
      bind_status_(std::move(other.bind_status_)) {}

Statement& Statement::operator=(Statement&& other) noexcept {
  if (this != &other) {
    sqlite3_finalize(statement_);
    statement_ = std::exchange(other.statement_, nullptr);
    db_ = other.db_;
    path_ = std::move(other.path_);
    bind_status_ = std::move(other.bind_status_);
  }
  return *this;
}

Statement::~Statement() { sqlite3_finalize(statement_); }

Status Statement::bindError(int index, int rc) {
  if (rc != SQLITE_OK && bind_status_.ok()) {
    bind_status_ = statusFor(rc, db_, path_, "binding parameter " + std::to_string(index));
  }
  return bind_status_;
}

Statement& Statement::bind(int index, std::int64_t value) {
  (void)bindError(index, sqlite3_bind_int64(statement_, index, value));
  return *this;
}

Statement& Statement::bind(int index, double value) {
  (void)bindError(index, sqlite3_bind_double(statement_, index, value));
  return *this;
}

Statement& Statement::bind(int index, std::string_view text) {
  (void)bindError(index, sqlite3_bind_text64(statement_, index, text.data(), text.size(), SQLITE_TRANSIENT,
                                             SQLITE_UTF8));
  return *this;
}

Statement& Statement::bindBlob(int index, std::span<const std::uint8_t> bytes) {
  // A zero-length blob is still a blob, not NULL.
  static const std::uint8_t kEmpty = 0;
  (void)bindError(index, sqlite3_bind_blob64(statement_, index, bytes.empty() ? &kEmpty : bytes.data(), bytes.size(),
                                             SQLITE_TRANSIENT));
  return *this;
}

Statement& Statement::bindNull(int index) {
  (void)bindError(index, sqlite3_bind_null(statement_, index));
  return *this;
}

StatusOr<bool> Statement::step() {
  if (!bind_status_.ok()) return bind_status_;
  const int rc = sqlite3_step(statement_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  return statusFor(rc, db_, path_, std::string("running \"") + sqlite3_sql(statement_) + "\"");
}

Status Statement::run() {
  for (;;) {
    SEMMAP_ASSIGN_OR_RETURN(const bool row, step());
    if (!row) return Status::Ok();
  }
}

void Statement::reset() {
  sqlite3_reset(statement_);
  sqlite3_clear_bindings(statement_);
  bind_status_ = Status::Ok();
}

std::int64_t Statement::columnInt(int column) const { return sqlite3_column_int64(statement_, column); }

double Statement::columnDouble(int column) const { return sqlite3_column_double(statement_, column); }

std::string Statement::columnText(int column) const {
  const auto* text = sqlite3_column_text(statement_, column);
  return text ? std::string(reinterpret_cast<const char*>(text),
                            static_cast<std::size_t>(sqlite3_column_bytes(statement_, column)))
              : std::string();
}

std::span<const std::uint8_t> Statement::columnBlob(int column) const {
  const auto* data = static_cast<const std::uint8_t*>(sqlite3_column_blob(statement_, column));
  return {data, data ? static_cast<std::size_t>(sqlite3_column_bytes(statement_, column)) : 0};
}

bool Statement::columnIsNull(int column) const { return sqlite3_column_type(statement_, column) == SQLITE_NULL; }

// --- Database ---

StatusOr<Database> Database::open(const std::string& path, Mode mode, const std::string& vfs) {
  sqlite3* db = nullptr;
  const int flags = (mode == Mode::kReadOnly ? SQLITE_OPEN_READONLY : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE) |
                    SQLITE_OPEN_NOMUTEX;
  const int rc = sqlite3_open_v2(path.c_str(), &db, flags, vfs.empty() ? nullptr : vfs.c_str());
  if (rc != SQLITE_OK) {
    Status s = statusFor(rc, db, path, "cannot open the database");
    sqlite3_close(db);
    return s;
  }
  sqlite3_extended_result_codes(db, 1);
  return Database(db, path);
}

Database::Database(Database&& other) noexcept
    : db_(std::exchange(other.db_, nullptr)), path_(std::move(other.path_)) {}

Database& Database::operator=(Database&& other) noexcept {
  if (this != &other) {
    sqlite3_close(db_);
    db_ = std::exchange(other.db_, nullptr);
    path_ = std::move(other.path_);
  }
  return *this;
}

Database::~Database() { sqlite3_close(db_); }

std::int64_t Database::changes() const { return sqlite3_changes64(db_); }

Status Database::error(int rc, const std::string& what) const { return statusFor(rc, db_, path_, what); }

Status Database::exec(const std::string& sql) {
  char* message = nullptr;
  const int rc = sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &message);
  sqlite3_free(message);
  if (rc != SQLITE_OK) return error(rc, "running \"" + sql.substr(0, 60) + (sql.size() > 60 ? "...\"" : "\""));
  return Status::Ok();
}

StatusOr<Statement> Database::prepare(const std::string& sql) {
  sqlite3_stmt* statement = nullptr;
  const int rc = sqlite3_prepare_v3(db_, sql.c_str(), static_cast<int>(sql.size()), SQLITE_PREPARE_PERSISTENT,
                                    &statement, nullptr);
  if (rc != SQLITE_OK) return error(rc, "preparing \"" + sql + "\"");
  return Statement(statement, db_, path_);
}

Database::Transaction::Transaction(Transaction&& other) noexcept : db_(std::exchange(other.db_, nullptr)) {}

Database::Transaction::~Transaction() {
  if (db_) (void)db_->exec("ROLLBACK");
}

Status Database::Transaction::commit() {
  Database* db = std::exchange(db_, nullptr);
  Status s = db->exec("COMMIT");
  if (!s.ok()) (void)db->exec("ROLLBACK");  // a failed COMMIT may leave the transaction open
  return s;
}

StatusOr<Database::Transaction> Database::begin() {
  SEMMAP_RETURN_IF_ERROR(exec("BEGIN IMMEDIATE"));
  return Transaction(this);
}

StatusOr<Database::Transaction> Database::beginRead() {
  SEMMAP_RETURN_IF_ERROR(exec("BEGIN DEFERRED"));
  return Transaction(this);
}

StatusOr<std::string> Database::integrityCheck() {
  SEMMAP_ASSIGN_OR_RETURN(Statement check, prepare("PRAGMA integrity_check"));
  std::string result;
  for (;;) {
    SEMMAP_ASSIGN_OR_RETURN(const bool row, check.step());
    if (!row) break;
    result += (result.empty() ? "" : "; ") + check.columnText(0);
  }
  return result;
}

Status Database::backupTo(const std::string& path) {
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

}  // namespace semmap::storage
