// A small RAII wrapper over SQLite 3: a connection, prepared statements with
// bound parameters, and transactions. Errors are Status values whose message
// carries SQLite's own text and the file; SQLITE_FULL becomes
// RESOURCE_EXHAUSTED, SQLITE_CORRUPT / NOTADB DATA_LOSS, SQLITE_READONLY /
// CANTOPEN FAILED_PRECONDITION.
//
// Threading: a Database and its Statements are used by one thread at a time
// (the caller serializes); SQLite itself is built thread-safe on Debian.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>

#include "semmap/core/status.h"

struct sqlite3;
struct sqlite3_stmt;

namespace semmap::storage {

class Statement {
 public:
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
  // Clears the bindings' results so the statement can run again.
  void reset();

  std::int64_t columnInt(int column) const;
  double columnDouble(int column) const;
  std::string columnText(int column) const;
  std::span<const std::uint8_t> columnBlob(int column) const;  // valid until the next step()
  bool columnIsNull(int column) const;

 private:
  friend class Database;
  Statement(sqlite3_stmt* statement, sqlite3* db, std::string path);
  Status bindError(int index, int rc);

  sqlite3_stmt* statement_ = nullptr;
  sqlite3* db_ = nullptr;
  std::string path_;
  Status bind_status_;  // the first failed bind, reported by step()
};

class Database {
 public:
  enum class Mode { kReadWriteCreate, kReadOnly };
  // `vfs` empty: SQLite's default VFS.
  static StatusOr<Database> open(const std::string& path, Mode mode = Mode::kReadWriteCreate,
                                 const std::string& vfs = "");
  Database(Database&&) noexcept;
  Database& operator=(Database&&) noexcept;
  ~Database();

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
  // BEGIN IMMEDIATE: takes the write lock now, so a commit cannot fail on
  // lock upgrade.
  StatusOr<Transaction> begin();
  // BEGIN (deferred): a read transaction, so that several statements read
  // one consistent state of the file.
  StatusOr<Transaction> beginRead();

  // "ok", or the problems PRAGMA integrity_check reports.
  StatusOr<std::string> integrityCheck();
  // A consistent copy of the whole database (SQLite's online backup API).
  Status backupTo(const std::string& path);

  const std::string& path() const { return path_; }
  // Rows changed by the last INSERT, UPDATE or DELETE.
  std::int64_t changes() const;
  // The Status for SQLite result code `rc`, with `what` as context.
  Status error(int rc, const std::string& what) const;

 private:
  Database(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  sqlite3* db_ = nullptr;
  std::string path_;
};

}  // namespace semmap::storage
