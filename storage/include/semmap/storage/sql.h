// A small RAII wrapper over the two SQL databases semmap stores maps in:
// SQLite 3 (a file, the embedded default) and PostgreSQL (libpq, chosen by a
// postgresql:// URL). A connection, statements with bound parameters, and
// transactions; the SQL is written once with ?1, ?2 ... parameters.
//
// Errors are Status values whose message carries the database's own text and
// where it is (the file, or the URL): a full disk becomes RESOURCE_EXHAUSTED,
// a damaged file or page DATA_LOSS, a read-only file or a refused login
// FAILED_PRECONDITION, a lost connection UNAVAILABLE, a duplicate key
// ALREADY_EXISTS.
//
// Threading: a Database and its Statements are used by one thread at a time
// (the caller serializes); a Statement does not outlive its Database.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "semmap/core/status.h"

namespace semmap::storage {

enum class Dialect { kSqlite, kPostgres };

// Whether `location` names a PostgreSQL database (postgresql:// or
// postgres://) rather than an SQLite file.
bool isPostgresUrl(std::string_view location);

namespace sql_detail {
class StatementImpl;
class ConnectionImpl;
}  // namespace sql_detail

class Statement {
 public:
  explicit Statement(std::unique_ptr<sql_detail::StatementImpl> impl);
  Statement(Statement&&) noexcept;
  Statement& operator=(Statement&&) noexcept;
  ~Statement();

  // Parameters are 1-based, as in SQL (?1, ?2, ...).
  Statement& bind(int index, std::int64_t value);
  Statement& bind(int index, double value);
  Statement& bind(int index, std::string_view text);
  Statement& bindBlob(int index, std::span<const std::uint8_t> bytes);
  Statement& bindNull(int index);

  // Runs to the next row: true while a row is available, false when done.
  StatusOr<bool> step();
  // step() until done, for statements without result rows.
  Status run();
  // Clears the bindings and results so the statement can run again.
  void reset();

  std::int64_t columnInt(int column) const;
  double columnDouble(int column) const;
  std::string columnText(int column) const;
  std::span<const std::uint8_t> columnBlob(int column) const;  // valid until the next step()
  bool columnIsNull(int column) const;

 private:
  std::unique_ptr<sql_detail::StatementImpl> impl_;
};

class Database {
 public:
  enum class Mode { kReadWriteCreate, kReadOnly };
  // An SQLite file (`vfs` empty: SQLite's default VFS), or a PostgreSQL
  // database by URL (libpq's, e.g. postgresql://user@host/db?sslmode=...;
  // the password comes from PGPASSWORD or a password file, never the URL:
  // one in it is INVALID_ARGUMENT). kReadOnly opens a PostgreSQL session
  // whose transactions are read only.
  static StatusOr<Database> open(const std::string& location, Mode mode = Mode::kReadWriteCreate,
                                 const std::string& vfs = "");
  Database(Database&&) noexcept;
  Database& operator=(Database&&) noexcept;
  ~Database();

  Dialect dialect() const;

  // Statements without parameters (schema, pragmas); several may be given.
  Status exec(const std::string& sql);
  StatusOr<Statement> prepare(const std::string& sql);

  // Commits on commit(); rolls back if destroyed before.
  class Transaction {
   public:
    Transaction(Transaction&&) noexcept;
    ~Transaction();
    Status commit();

   private:
    friend class Database;
    explicit Transaction(Database* db) : db_(db) {}
    Database* db_;
  };
  // A write transaction. SQLite: BEGIN IMMEDIATE, which takes the write lock
  // now so a commit cannot fail on lock upgrade.
  StatusOr<Transaction> begin();
  // A read transaction: several statements read one consistent state
  // (PostgreSQL: REPEATABLE READ, READ ONLY).
  StatusOr<Transaction> beginRead();

  // SQLite only: "ok", or the problems PRAGMA integrity_check reports.
  StatusOr<std::string> integrityCheck();
  // SQLite only: a consistent copy of the whole file (the online backup API).
  Status backupTo(const std::string& path);

  // PostgreSQL: LISTEN on `channel` (from the first call on, and again
  // after a reconnection), then the payloads of the notifications that came
  // within `timeout`: empty if none did. SQLite: FAILED_PRECONDITION.
  StatusOr<std::vector<std::string>> waitForNotifications(const std::string& channel,
                                                          std::chrono::milliseconds timeout);

  // PostgreSQL: run once a connection found broken (outside a transaction)
  // is made again, to set the session up as before; an error fails the
  // call that reconnected. Replaces the one set before.
  void onReconnect(std::function<Status()> setup);

  // The file, or the URL.
  const std::string& location() const;
  // Rows changed by the last INSERT, UPDATE or DELETE.
  std::int64_t changes() const;

 private:
  explicit Database(std::unique_ptr<sql_detail::ConnectionImpl> impl);
  std::unique_ptr<sql_detail::ConnectionImpl> impl_;
};

}  // namespace semmap::storage
