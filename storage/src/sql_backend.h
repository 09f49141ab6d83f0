// What a database backend implements for the handles of sql.h: one SQLite
// (sqlite.cpp) and one PostgreSQL (postgres.cpp).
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
#include "semmap/storage/sql.h"

namespace semmap::storage::sql_detail {

class StatementImpl {
 public:
  virtual ~StatementImpl() = default;
  virtual void bind(int index, std::int64_t value) = 0;
  virtual void bind(int index, double value) = 0;
  virtual void bind(int index, std::string_view text) = 0;
  virtual void bindBlob(int index, std::span<const std::uint8_t> bytes) = 0;
  virtual void bindNull(int index) = 0;
  virtual StatusOr<bool> step() = 0;
  virtual void reset() = 0;
  virtual std::int64_t columnInt(int column) const = 0;
  virtual double columnDouble(int column) const = 0;
  virtual std::string columnText(int column) const = 0;
  virtual std::span<const std::uint8_t> columnBlob(int column) const = 0;
  virtual bool columnIsNull(int column) const = 0;
};

class ConnectionImpl {
 public:
  explicit ConnectionImpl(std::string location) : location_(std::move(location)) {}
  virtual ~ConnectionImpl() = default;
  virtual Dialect dialect() const = 0;
  virtual Status exec(const std::string& sql) = 0;
  virtual StatusOr<std::unique_ptr<StatementImpl>> prepare(const std::string& sql) = 0;
  virtual Status beginWrite() = 0;
  virtual Status beginRead() = 0;
  virtual Status commit() = 0;
  virtual Status rollback() = 0;
  virtual StatusOr<std::string> integrityCheck() = 0;
  virtual Status backupTo(const std::string& path) = 0;
  virtual std::int64_t changes() const = 0;
  virtual StatusOr<std::vector<std::string>> waitForNotifications(const std::string& channel,
                                                                  std::chrono::milliseconds timeout) = 0;
  const std::string& location() const { return location_; }
  void onReconnect(std::function<Status()> setup) { on_reconnect_ = std::move(setup); }

 protected:
  Status reconnected() const { return on_reconnect_ ? on_reconnect_() : Status::Ok(); }

 private:
  std::string location_;
  std::function<Status()> on_reconnect_;
};

StatusOr<std::unique_ptr<ConnectionImpl>> openSqlite(const std::string& path, Database::Mode mode,
                                                     const std::string& vfs);
StatusOr<std::unique_ptr<ConnectionImpl>> openPostgres(const std::string& url, Database::Mode mode);

}  // namespace semmap::storage::sql_detail
