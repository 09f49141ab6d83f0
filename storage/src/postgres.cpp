// The PostgreSQL backend of sql.h, over libpq. Parameters go as text (numbers,
// strings) or binary (blobs, as bytea); results come back binary and are
// decoded by column type. A statement runs unnamed (parsed each time) until
// it runs a second time, when it is prepared on the server once.
#include <endian.h>
#include <libpq-fe.h>
#include <poll.h>

#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <utility>
#include <vector>

#include "sql_backend.h"

namespace semmap::storage::sql_detail {
namespace {

// PostgreSQL's built-in type oids (catalog/pg_type.h, stable across releases).
constexpr Oid kBoolOid = 16, kByteaOid = 17, kInt8Oid = 20, kInt2Oid = 21, kInt4Oid = 23, kFloat4Oid = 700,
              kFloat8Oid = 701;

// The Status for a failed command, by its SQLSTATE.
Status statusFor(const PGresult* result, PGconn* conn, const std::string& url, const std::string& what) {
  const char* state = result ? PQresultErrorField(result, PG_DIAG_SQLSTATE) : nullptr;
  std::string text = result ? PQresultErrorMessage(result) : PQerrorMessage(conn);
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
  const std::string sqlstate = state ? state : "";
  const std::string message =
      what + " (" + url + "): " + text + (sqlstate.empty() ? "" : " [SQLSTATE " + sqlstate + "]");
  if (PQstatus(conn) == CONNECTION_BAD || sqlstate.starts_with("08") || sqlstate.starts_with("57P")) {
    return Status::Unavailable(message + "; the connection to PostgreSQL was lost: is the server up?");
  }
  if (sqlstate == "23505") return Status::AlreadyExists(message);
  if (sqlstate.starts_with("23")) return Status::FailedPrecondition(message);
  if (sqlstate == "53100") return Status::ResourceExhausted(message + "; free disk space on the PostgreSQL server");
  if (sqlstate == "53300") return Status::Unavailable(message + "; the PostgreSQL server has no free connection");
  if (sqlstate.starts_with("53")) return Status::ResourceExhausted(message);
  if (sqlstate.starts_with("40")) return Status::Unavailable(message + "; retry");
  if (sqlstate == "XX001" || sqlstate == "XX002") {
    return Status::DataLoss(message + "; the PostgreSQL database is damaged: restore a backup");
  }
  if (sqlstate.starts_with("28") || sqlstate == "42501" || sqlstate == "25006" || sqlstate == "3D000") {
    return Status::FailedPrecondition(message + "; check the role's login and privileges on the database");
  }
  return Status::Internal(message);
}

// `sql` with SQLite's ?N parameters as PostgreSQL's $N (outside quoted text),
// and the highest N.
std::pair<std::string, int> toDollarParameters(const std::string& sql) {
  std::string out;
  out.reserve(sql.size());
  int highest = 0;
  char quote = 0;
  for (std::size_t i = 0; i < sql.size(); ++i) {
    const char c = sql[i];
    if (quote) {
      if (c == quote) quote = 0;
    } else if (c == '\'' || c == '"') {
      quote = c;
    } else if (c == '?' && i + 1 < sql.size() && std::isdigit(static_cast<unsigned char>(sql[i + 1]))) {
      std::size_t end = i + 1;
      while (end < sql.size() && std::isdigit(static_cast<unsigned char>(sql[end]))) ++end;
      highest = std::max(highest, std::stoi(sql.substr(i + 1, end - i - 1)));
      out += '$';
      continue;
    }
    out += c;
  }
  return {out, highest};
}

template <typename T>
T bigEndian(const char* bytes) {
  using Bits = std::conditional_t<sizeof(T) == 8, std::uint64_t,
                                  std::conditional_t<sizeof(T) == 4, std::uint32_t, std::uint16_t>>;
  Bits bits;
  std::memcpy(&bits, bytes, sizeof(bits));
  if constexpr (sizeof(T) == 8) bits = be64toh(bits);
  if constexpr (sizeof(T) == 4) bits = be32toh(bits);
  if constexpr (sizeof(T) == 2) bits = be16toh(bits);
  return std::bit_cast<T>(bits);
}

class PgConnection;

void ignoreNotice(void*, const char*) {}  // CREATE ... IF NOT EXISTS and the like; errors come as results

class PgStatement final : public StatementImpl {
 public:
  PgStatement(PgConnection& connection, std::string sql, int parameters)
      : connection_(connection),
        sql_(std::move(sql)),
        values_(static_cast<std::size_t>(parameters)),
        is_null_(values_.size(), 1),
        formats_(values_.size(), 0) {}
  ~PgStatement() override;

  void bind(int index, std::int64_t value) override { setText(index, std::to_string(value)); }
  void bind(int index, double value) override {
    if (std::isnan(value)) return setText(index, "NaN");
    if (std::isinf(value)) return setText(index, value > 0 ? "Infinity" : "-Infinity");
    char buffer[32];
    const auto end = std::to_chars(buffer, buffer + sizeof(buffer), value).ptr;  // shortest that reads back exactly
    setText(index, std::string(buffer, end));
  }
  void bind(int index, std::string_view text) override { setText(index, std::string(text)); }
  void bindBlob(int index, std::span<const std::uint8_t> bytes) override {
    if (!slot(index)) return;
    values_[index - 1].assign(reinterpret_cast<const char*>(bytes.data()), bytes.size());
    is_null_[index - 1] = 0;
    formats_[index - 1] = 1;
  }
  void bindNull(int index) override {
    if (slot(index)) is_null_[index - 1] = 1;
  }

  StatusOr<bool> step() override;
  void reset() override {
    clearResult();
    std::fill(is_null_.begin(), is_null_.end(), 1);
    bind_status_ = Status::Ok();
  }

  std::int64_t columnInt(int column) const override {
    if (PQgetisnull(result_, row_, column)) return 0;
    const char* v = PQgetvalue(result_, row_, column);
    switch (PQftype(result_, column)) {
      case kInt8Oid:
        return bigEndian<std::int64_t>(v);
      case kInt4Oid:
        return bigEndian<std::int32_t>(v);
      case kInt2Oid:
        return bigEndian<std::int16_t>(v);
      case kBoolOid:
        return v[0] != 0;
      default:
        return static_cast<std::int64_t>(columnDouble(column));
    }
  }
  double columnDouble(int column) const override {
    if (PQgetisnull(result_, row_, column)) return 0.0;
    const char* v = PQgetvalue(result_, row_, column);
    switch (PQftype(result_, column)) {
      case kFloat8Oid:
        return bigEndian<double>(v);
      case kFloat4Oid:
        return bigEndian<float>(v);
      case kInt8Oid:
      case kInt4Oid:
      case kInt2Oid:
      case kBoolOid:
        return static_cast<double>(columnInt(column));
      default:
        return 0.0;
    }
  }
  std::string columnText(int column) const override {
    const std::span<const std::uint8_t> bytes = columnBlob(column);
    return {reinterpret_cast<const char*>(bytes.data()), bytes.size()};
  }
  std::span<const std::uint8_t> columnBlob(int column) const override {
    if (PQgetisnull(result_, row_, column)) return {};
    return {reinterpret_cast<const std::uint8_t*>(PQgetvalue(result_, row_, column)),
            static_cast<std::size_t>(PQgetlength(result_, row_, column))};
  }
  bool columnIsNull(int column) const override { return PQgetisnull(result_, row_, column) != 0; }

 private:
  bool slot(int index) {
    if (index >= 1 && index <= static_cast<int>(values_.size())) return true;
    if (bind_status_.ok()) {
      bind_status_ = Status::Internal("binding parameter " + std::to_string(index) + " of \"" + sql_ +
                                      "\", which has " + std::to_string(values_.size()));
    }
    return false;
  }
  void setText(int index, std::string text) {
    if (!slot(index)) return;
    values_[index - 1] = std::move(text);
    is_null_[index - 1] = 0;
    formats_[index - 1] = 0;
  }
  void clearResult() {
    PQclear(result_);
    result_ = nullptr;
    row_ = -1;
  }
  Status execute();

  PgConnection& connection_;
  const std::string sql_;
  std::vector<std::string> values_;
  std::vector<char> is_null_;
  std::vector<int> formats_;  // 0 text, 1 binary
  Status bind_status_;
  PGresult* result_ = nullptr;
  int row_ = -1;  // -1: not run since the last reset
  int runs_ = 0;
  std::string name_;  // prepared on the server under this name; empty: not (yet)
  std::uint64_t prepared_generation_ = 0;
};

class PgConnection final : public ConnectionImpl {
 public:
  PgConnection(PGconn* conn, const std::string& url) : ConnectionImpl(url), conn_(conn) {}
  ~PgConnection() override { PQfinish(conn_); }

  Dialect dialect() const override { return Dialect::kPostgres; }

  Status exec(const std::string& sql) override {
    SEMMAP_RETURN_IF_ERROR(ensureConnected());
    PGresult* result = PQexec(conn_, sql.c_str());
    const ExecStatusType st = PQresultStatus(result);
    Status s = st == PGRES_COMMAND_OK || st == PGRES_TUPLES_OK
                   ? Status::Ok()
                   : error(result, "running \"" + sql.substr(0, 60) + (sql.size() > 60 ? "...\"" : "\""));
    noteChanges(result);
    PQclear(result);
    return s;
  }

  StatusOr<std::unique_ptr<StatementImpl>> prepare(const std::string& sql) override {
    auto [converted, parameters] = toDollarParameters(sql);
    return std::unique_ptr<StatementImpl>(std::make_unique<PgStatement>(*this, std::move(converted), parameters));
  }

  Status beginWrite() override { return begin("BEGIN"); }
  Status beginRead() override { return begin("BEGIN ISOLATION LEVEL REPEATABLE READ, READ ONLY"); }
  // A COMMIT whose answer was lost may have happened or not: UNAVAILABLE
  // either way, as for a transaction whose connection broke before.
  Status commit() override {
    in_transaction_ = false;
    if (PQstatus(conn_) != CONNECTION_OK) return lostInTransaction();
    PGresult* result = PQexec(conn_, "COMMIT");
    Status s = PQresultStatus(result) == PGRES_COMMAND_OK ? Status::Ok() : error(result, "running \"COMMIT\"");
    // A transaction that had failed ends in a ROLLBACK, reported as a success.
    if (s.ok() && std::strcmp(PQcmdStatus(result), "COMMIT") != 0) {
      s = Status::Internal(location() + ": the transaction had failed and was rolled back, nothing of it is stored");
    }
    PQclear(result);
    return s;
  }
  Status rollback() override {
    in_transaction_ = false;
    if (PQstatus(conn_) != CONNECTION_OK) return Status::Ok();  // the server rolled it back when the connection went
    return exec("ROLLBACK");
  }
  std::int64_t changes() const override { return changes_; }

  StatusOr<std::vector<std::string>> waitForNotifications(const std::string& channel,
                                                          std::chrono::milliseconds timeout) override {
    SEMMAP_RETURN_IF_ERROR(ensureConnected());
    if (listening_generation_ != generation_ || listening_ != channel) {
      char* quoted = PQescapeIdentifier(conn_, channel.c_str(), channel.size());
      if (!quoted) return error(nullptr, "quoting the channel " + channel);
      const std::string listen = std::string("LISTEN ") + quoted;
      PQfreemem(quoted);
      SEMMAP_RETURN_IF_ERROR(exec(listen));
      listening_ = channel;
      listening_generation_ = generation_;
    }
    std::vector<std::string> payloads = takeNotifications();
    if (!payloads.empty()) return payloads;
    pollfd socket{PQsocket(conn_), POLLIN, 0};
    const int ready = ::poll(&socket, 1, static_cast<int>(timeout.count()));
    if (ready > 0 && !PQconsumeInput(conn_)) return error(nullptr, "waiting for notifications on " + channel);
    return takeNotifications();
  }

  StatusOr<std::string> integrityCheck() override {
    return Status::FailedPrecondition(location() + ": PostgreSQL checks its own pages; use amcheck or pg_amcheck");
  }
  Status backupTo(const std::string&) override {
    return Status::FailedPrecondition(location() + ": copy a PostgreSQL database with the map store's backupTo");
  }

  // Reconnects a connection found broken and sets its session up again
  // (until that succeeds, every call fails); the statements prepared on the
  // old one are prepared again.
  Status ensureConnected() {
    if (setting_up_ || (PQstatus(conn_) == CONNECTION_OK && session_ready_)) return Status::Ok();
    if (in_transaction_) return lostInTransaction();  // a new session would run the rest outside it
    if (PQstatus(conn_) != CONNECTION_OK) {
      session_ready_ = false;
      PQreset(conn_);
      if (PQstatus(conn_) != CONNECTION_OK) return error(nullptr, "reconnecting");
      ++generation_;
      PQsetNoticeProcessor(conn_, ignoreNotice, nullptr);
      if (read_only_) {
        PQclear(PQexec(conn_, "SET default_transaction_read_only = on"));  // a failure shows at the next statement
      }
    }
    setting_up_ = true;
    const Status set_up = reconnected();
    setting_up_ = false;
    session_ready_ = set_up.ok();
    return set_up;
  }
  void noteChanges(const PGresult* result) {
    const char* tuples = PQcmdTuples(const_cast<PGresult*>(result));
    changes_ = tuples && *tuples ? std::stoll(tuples) : 0;
  }
  Status error(const PGresult* result, const std::string& what) const {
    return statusFor(result, conn_, location(), what);
  }
  PGconn* conn() const { return conn_; }
  Status makeReadOnly() {
    read_only_ = true;
    return exec("SET default_transaction_read_only = on");
  }

 private:
  Status begin(const char* sql) {
    SEMMAP_RETURN_IF_ERROR(exec(sql));
    in_transaction_ = true;
    return Status::Ok();
  }
  Status lostInTransaction() const {
    return Status::Unavailable("the connection to PostgreSQL at " + location() +
                               " was lost in a transaction, which is not stored (or, lost in its COMMIT, may be)");
  }

 public:
  std::uint64_t generation() const { return generation_; }
  std::string nextStatementName() { return "semmap_" + std::to_string(++statements_named_); }

 private:
  PGconn* conn_;
  std::int64_t changes_ = 0;
  std::uint64_t generation_ = 1;
  std::uint64_t statements_named_ = 0;
  bool session_ready_ = true;  // false from a reconnection until its setup succeeded
  bool setting_up_ = false;
  bool in_transaction_ = false;
  bool read_only_ = false;  // Database::Mode::kReadOnly, set again on a new session
  std::string listening_;  // the channel LISTENed to on connection generation listening_generation_
  std::uint64_t listening_generation_ = 0;

  std::vector<std::string> takeNotifications() {
    std::vector<std::string> payloads;
    while (PGnotify* n = PQnotifies(conn_)) {
      payloads.emplace_back(n->extra ? n->extra : "");
      PQfreemem(n);
    }
    return payloads;
  }
};

PgStatement::~PgStatement() {
  PQclear(result_);
  if (!name_.empty() && prepared_generation_ == connection_.generation() &&
      PQstatus(connection_.conn()) == CONNECTION_OK) {
    PQclear(PQexec(connection_.conn(), ("DEALLOCATE " + name_).c_str()));
  }
}

Status PgStatement::execute() {
  SEMMAP_RETURN_IF_ERROR(bind_status_);
  SEMMAP_RETURN_IF_ERROR(connection_.ensureConnected());
  PGconn* conn = connection_.conn();
  if (!name_.empty() && prepared_generation_ != connection_.generation()) name_.clear();
  if (name_.empty() && ++runs_ >= 2) {  // a statement run again is worth preparing
    std::string name = connection_.nextStatementName();
    PGresult* prepared = PQprepare(conn, name.c_str(), sql_.c_str(), static_cast<int>(values_.size()), nullptr);
    const bool ok = PQresultStatus(prepared) == PGRES_COMMAND_OK;
    Status s = ok ? Status::Ok() : connection_.error(prepared, "preparing \"" + sql_ + "\"");
    PQclear(prepared);
    SEMMAP_RETURN_IF_ERROR(s);
    name_ = std::move(name);
    prepared_generation_ = connection_.generation();
  }
  std::vector<const char*> values(values_.size());
  std::vector<int> lengths(values_.size());
  for (std::size_t i = 0; i < values_.size(); ++i) {
    values[i] = is_null_[i] ? nullptr : values_[i].data();
    lengths[i] = static_cast<int>(values_[i].size());
  }
  const int n = static_cast<int>(values_.size());
  constexpr int kBinaryResults = 1;
  result_ =
      name_.empty()
          ? PQexecParams(conn, sql_.c_str(), n, nullptr, values.data(), lengths.data(), formats_.data(), kBinaryResults)
          : PQexecPrepared(conn, name_.c_str(), n, values.data(), lengths.data(), formats_.data(), kBinaryResults);
  const ExecStatusType st = PQresultStatus(result_);
  if (st != PGRES_TUPLES_OK && st != PGRES_COMMAND_OK) {
    Status s = connection_.error(result_, "running \"" + sql_ + "\"");
    clearResult();
    return s;
  }
  connection_.noteChanges(result_);
  return Status::Ok();
}

StatusOr<bool> PgStatement::step() {
  if (row_ < 0) {
    SEMMAP_RETURN_IF_ERROR(execute());
    row_ = 0;
  } else if (result_ && row_ < PQntuples(result_)) {
    ++row_;
  }
  return result_ && row_ < PQntuples(result_);
}

}  // namespace

StatusOr<std::unique_ptr<ConnectionImpl>> openPostgres(const std::string& url, Database::Mode mode) {
  char* parse_error = nullptr;
  PQconninfoOption* options = PQconninfoParse(url.c_str(), &parse_error);
  if (!options) {
    std::string why = parse_error ? parse_error : "out of memory";
    PQfreemem(parse_error);
    while (!why.empty() && why.back() == '\n') why.pop_back();
    return Status::InvalidArgument("the PostgreSQL URL " + url + " is not valid: " + why);
  }
  bool has_password = false;
  for (const PQconninfoOption* o = options; o->keyword; ++o) {
    if (std::strcmp(o->keyword, "password") == 0 && o->val && *o->val) has_password = true;
  }
  PQconninfoFree(options);
  if (has_password) {
    return Status::InvalidArgument(
        "the PostgreSQL URL carries a password: leave it out and give it in PGPASSWORD or a password file "
        "(PGPASSFILE, ~/.pgpass), where other users cannot read it");
  }
  PGconn* conn = PQconnectdb(url.c_str());
  if (PQstatus(conn) != CONNECTION_OK) {
    std::string why = PQerrorMessage(conn);
    while (!why.empty() && why.back() == '\n') why.pop_back();
    const bool needs_password = PQconnectionNeedsPassword(conn);
    PQfinish(conn);
    const std::string message = "cannot connect to PostgreSQL at " + url + ": " + why;
    if (needs_password) return Status::FailedPrecondition(message + "; give the password in PGPASSWORD or PGPASSFILE");
    return Status::Unavailable(message);
  }
  PQsetNoticeProcessor(conn, ignoreNotice, nullptr);
  auto connection = std::make_unique<PgConnection>(conn, url);
  if (mode == Database::Mode::kReadOnly) {
    SEMMAP_RETURN_IF_ERROR(connection->makeReadOnly());
  }
  return std::unique_ptr<ConnectionImpl>(std::move(connection));
}

}  // namespace semmap::storage::sql_detail
