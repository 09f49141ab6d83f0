#include "semmap/storage/sql.h"

#include <utility>

#include "sql_backend.h"

namespace semmap::storage {

bool isPostgresUrl(std::string_view location) {
  return location.starts_with("postgresql://") || location.starts_with("postgres://");
}

// --- Statement ---

Statement::Statement(std::unique_ptr<sql_detail::StatementImpl> impl) : impl_(std::move(impl)) {}
Statement::Statement(Statement&&) noexcept = default;
Statement& Statement::operator=(Statement&&) noexcept = default;
Statement::~Statement() = default;

Statement& Statement::bind(int index, std::int64_t value) {
  impl_->bind(index, value);
  return *this;
}

Statement& Statement::bind(int index, double value) {
  impl_->bind(index, value);
  return *this;
}

Statement& Statement::bind(int index, std::string_view text) {
  impl_->bind(index, text);
  return *this;
}

Statement& Statement::bindBlob(int index, std::span<const std::uint8_t> bytes) {
  impl_->bindBlob(index, bytes);
  return *this;
}

Statement& Statement::bindNull(int index) {
  impl_->bindNull(index);
  return *this;
}

StatusOr<bool> Statement::step() { return impl_->step(); }

Status Statement::run() {
  for (;;) {
    SEMMAP_ASSIGN_OR_RETURN(const bool row, step());
    if (!row) return Status::Ok();
  }
}

void Statement::reset() { impl_->reset(); }
std::int64_t Statement::columnInt(int column) const { return impl_->columnInt(column); }
double Statement::columnDouble(int column) const { return impl_->columnDouble(column); }
std::string Statement::columnText(int column) const { return impl_->columnText(column); }
std::span<const std::uint8_t> Statement::columnBlob(int column) const { return impl_->columnBlob(column); }
bool Statement::columnIsNull(int column) const { return impl_->columnIsNull(column); }

// --- Database ---

StatusOr<Database> Database::open(const std::string& location, Mode mode, const std::string& vfs) {
  if (isPostgresUrl(location)) {
    SEMMAP_ASSIGN_OR_RETURN(std::unique_ptr<sql_detail::ConnectionImpl> impl, sql_detail::openPostgres(location, mode));
    return Database(std::move(impl));
  }
  SEMMAP_ASSIGN_OR_RETURN(std::unique_ptr<sql_detail::ConnectionImpl> impl,
                          sql_detail::openSqlite(location, mode, vfs));
  return Database(std::move(impl));
}

Database::Database(std::unique_ptr<sql_detail::ConnectionImpl> impl) : impl_(std::move(impl)) {}
Database::Database(Database&&) noexcept = default;
Database& Database::operator=(Database&&) noexcept = default;
Database::~Database() = default;

Dialect Database::dialect() const { return impl_->dialect(); }
Status Database::exec(const std::string& sql) { return impl_->exec(sql); }

StatusOr<Statement> Database::prepare(const std::string& sql) {
  SEMMAP_ASSIGN_OR_RETURN(std::unique_ptr<sql_detail::StatementImpl> impl, impl_->prepare(sql));
  return Statement(std::move(impl));
}

Database::Transaction::Transaction(Transaction&& other) noexcept : db_(std::exchange(other.db_, nullptr)) {}

Database::Transaction::~Transaction() {
  if (db_) (void)db_->impl_->rollback();
}

Status Database::Transaction::commit() {
  Database* db = std::exchange(db_, nullptr);
  Status s = db->impl_->commit();
  if (!s.ok()) (void)db->impl_->rollback();  // a failed COMMIT may leave the transaction open
  return s;
}

StatusOr<Database::Transaction> Database::begin() {
  SEMMAP_RETURN_IF_ERROR(impl_->beginWrite());
  return Transaction(this);
}

StatusOr<Database::Transaction> Database::beginRead() {
  SEMMAP_RETURN_IF_ERROR(impl_->beginRead());
  return Transaction(this);
}

StatusOr<std::string> Database::integrityCheck() { return impl_->integrityCheck(); }
Status Database::backupTo(const std::string& path) { return impl_->backupTo(path); }
StatusOr<std::vector<std::string>> Database::waitForNotifications(const std::string& channel,
                                                                  std::chrono::milliseconds timeout) {
  return impl_->waitForNotifications(channel, timeout);
}
void Database::onReconnect(std::function<Status()> setup) { impl_->onReconnect(std::move(setup)); }
const std::string& Database::location() const { return impl_->location(); }
std::int64_t Database::changes() const { return impl_->changes(); }

}  // namespace semmap::storage
