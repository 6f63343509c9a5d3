// The PostgreSQL driver behind sql.h, over libpq (built when libpq-dev is found; see
// server/CMakeLists.txt). One PGconn per Connection; statements run with PQexecParams in the
// extended protocol: parameters are sent as text (bytea as binary) and results read as text,
// which PostgreSQL prints exactly (integers; doubles in their shortest round-trip form since
// PostgreSQL 12; bytea as hex, decoded here).
//
// The shared SQL uses SQLite's ?N parameters; Prepare() rewrites them to $N outside quoted
// strings. SQLSTATEs map onto SQLite's result codes (ErrorCode below), so StoreError means the
// same on both backends.
#include <libpq-fe.h>
#include <sqlite3.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "server/store/sql_driver.h"

namespace safetune::store::detail {

namespace {
// Type OIDs of the parameters the driver types (catalog/pg_type_d.h is not a client header);
// text and NULL parameters stay untyped (0) and take the type their context gives them.
constexpr Oid kInt8Oid = 20;
constexpr Oid kFloat8Oid = 701;
constexpr Oid kByteaOid = 17;

// A SQLSTATE as the SQLite result code the callers already test for.
int ErrorCode(const char* sqlstate) {
  if (sqlstate == nullptr || std::strlen(sqlstate) != 5) return SQLITE_ERROR;
  const std::string s(sqlstate);
  const std::string cls = s.substr(0, 2);
  if (s == "23505") return SQLITE_CONSTRAINT_UNIQUE;
  if (s == "23502") return SQLITE_CONSTRAINT_NOTNULL;
  if (s == "23503") return SQLITE_CONSTRAINT_FOREIGNKEY;
  if (s == "23514") return SQLITE_CONSTRAINT_CHECK;
  if (cls == "23") return SQLITE_CONSTRAINT;
  // serialization_failure, deadlock_detected, lock_not_available, query_canceled (a timeout),
  // too_many_connections: retryable, as SQLite's busy.
  if (s == "40001" || s == "40P01" || s == "55P03" || s == "57014" || s == "53300") {
    return SQLITE_BUSY;
  }
  if (s == "53100") return SQLITE_FULL;                     // disk_full
  if (s == "25006") return SQLITE_READONLY;                 // read_only_sql_transaction (a standby)
  if (s == "XX001" || s == "XX002") return SQLITE_CORRUPT;  // data_corrupted, index_corrupted
  if (cls == "58" || cls == "53") return SQLITE_IOERR;      // system error, insufficient resources
  return SQLITE_ERROR;
}

// Class 08 (connection exception) and the server shutting down; no SQLSTATE at all is libpq's own
// error (no answer from the server).
bool IsConnectionLoss(const char* sqlstate) {
  if (sqlstate == nullptr) return true;
  const std::string s(sqlstate);
  return s.rfind("08", 0) == 0 || s == "57P01" || s == "57P02" || s == "57P03";
}

// Throws the StoreError for a failed result (or none: the connection is gone).
[[noreturn]] void Throw(PGconn* conn, const PGresult* res, const std::string& context) {
  const char* sqlstate = res ? PQresultErrorField(res, PG_DIAG_SQLSTATE) : nullptr;
  std::string msg = context + ": ";
  const char* text = res ? PQresultErrorMessage(res) : nullptr;
  msg += (text && *text) ? text : PQerrorMessage(conn);
  while (!msg.empty() && (msg.back() == '\n' || msg.back() == ' ')) msg.pop_back();
  if (IsConnectionLoss(sqlstate) || PQstatus(conn) != CONNECTION_OK) {
    throw StoreError(SQLITE_IOERR, msg, StorageFault::kUnreachable);
  }
  throw StoreError(ErrorCode(sqlstate), msg);
}

using Result = std::unique_ptr<PGresult, decltype(&PQclear)>;

// ?N -> $N outside '...' literals, "..." identifiers and -- comments.
std::string TranslatePlaceholders(std::string_view sql) {
  std::string out;
  out.reserve(sql.size());
  char quote = 0;
  for (std::size_t i = 0; i < sql.size(); ++i) {
    const char c = sql[i];
    if (quote != 0) {
      out += c;
      if (c == quote) quote = 0;
    } else if (c == '\'' || c == '"') {
      quote = c;
      out += c;
    } else if (c == '-' && i + 1 < sql.size() && sql[i + 1] == '-') {
      const std::size_t end = sql.find('\n', i);
      const std::size_t stop = end == std::string_view::npos ? sql.size() : end;
      out.append(sql.substr(i, stop - i));
      i = stop - 1;
    } else if (c == '?' && i + 1 < sql.size() && sql[i + 1] >= '0' && sql[i + 1] <= '9') {
      out += '$';
    } else {
      out += c;
    }
  }
  return out;
}

class PgConnection;

class PgStatement final : public StatementDriver {
 public:
  PgStatement(PgConnection* conn, std::string sql) : conn_(conn), sql_(std::move(sql)) {}

  void BindInt(int index, std::int64_t value) override {
    Set(index, std::to_string(value), kInt8Oid, 0);
  }
  void BindDouble(int index, double value) override {
    char buf[32];
    if (std::isnan(value)) {
      std::snprintf(buf, sizeof buf, "NaN");
    } else if (std::isinf(value)) {
      std::snprintf(buf, sizeof buf, value > 0 ? "Infinity" : "-Infinity");
    } else {
      std::snprintf(buf, sizeof buf, "%.17g", value);
    }
    Set(index, buf, kFloat8Oid, 0);
  }
  void BindText(int index, std::string_view text) override { Set(index, std::string(text), 0, 0); }
  void BindBlob(int index, const std::vector<unsigned char>& blob) override {
    Set(index, std::string(blob.begin(), blob.end()), kByteaOid, 1);
  }
  void BindNull(int index) override {
    Slot& s = SlotAt(index);
    s = Slot{};
  }

  bool Step() override;
  void Reset() override {
    result_.reset();
    row_ = -1;
    params_.clear();
  }

  bool IsNull(int col) const override { return PQgetisnull(result_.get(), row_, col) != 0; }
  std::int64_t Int(int col) const override {
    if (IsNull(col)) return 0;
    const char* v = PQgetvalue(result_.get(), row_, col);
    if (v[0] == 't' || v[0] == 'f') return v[0] == 't' ? 1 : 0;  // a boolean result
    return std::strtoll(v, nullptr, 10);
  }
  double Double(int col) const override {
    if (IsNull(col)) return 0.0;
    return std::strtod(PQgetvalue(result_.get(), row_, col), nullptr);
  }
  std::string Text(int col) const override {
    if (IsNull(col)) return {};
    return std::string(PQgetvalue(result_.get(), row_, col),
                       static_cast<std::size_t>(PQgetlength(result_.get(), row_, col)));
  }
  std::vector<unsigned char> Blob(int col) const override {
    if (IsNull(col)) return {};
    std::size_t n = 0;
    unsigned char* p = PQunescapeBytea(
        reinterpret_cast<const unsigned char*>(PQgetvalue(result_.get(), row_, col)), &n);
    if (p == nullptr) return {};
    std::vector<unsigned char> out(p, p + n);
    PQfreemem(p);
    return out;
  }

 private:
  struct Slot {
    std::optional<std::string> value;  // nullopt: NULL
    Oid type = 0;
    int format = 0;  // 0 text, 1 binary
  };
  Slot& SlotAt(int index) {
    if (index < 1)
      throw StoreError(SQLITE_RANGE,
                       "bind: parameter index " + std::to_string(index) + " out of range");
    if (params_.size() < static_cast<std::size_t>(index)) params_.resize(index);
    return params_[index - 1];
  }
  void Set(int index, std::string value, Oid type, int format) {
    Slot& s = SlotAt(index);
    s.value = std::move(value);
    s.type = type;
    s.format = format;
  }

  PgConnection* conn_;
  std::string sql_;
  std::vector<Slot> params_;
  Result result_{nullptr, &PQclear};
  int row_ = -1;
};

class PgConnection final : public ConnectionDriver {
 public:
  PgConnection(PGconn* conn, std::string url) : conn_(conn), url_(std::move(url)) {}
  ~PgConnection() override { PQfinish(conn_); }
  PgConnection(const PgConnection&) = delete;
  PgConnection& operator=(const PgConnection&) = delete;

  std::unique_ptr<StatementDriver> Prepare(std::string_view sql) override {
    return std::make_unique<PgStatement>(this, TranslatePlaceholders(sql));
  }
  void Exec(const std::string& sql) override {
    Result res(PQexec(conn_, sql.c_str()), &PQclear);
    Check(res.get(), "exec '" + sql.substr(0, 60) + "'");
    // COMMIT of a transaction that failed earlier rolls back and says so only in its tag.
    if (std::strcmp(PQcmdStatus(res.get()), "ROLLBACK") == 0 && sql.rfind("COMMIT", 0) == 0) {
      throw StoreError(SQLITE_ABORT, "commit: the transaction had failed and was rolled back");
    }
    changes_ = std::atoi(PQcmdTuples(res.get()));
  }
  std::int64_t LastInsertRowId() const override { return 0; }
  int Changes() const override { return changes_; }
  int UserVersion() override {
    // Two statements: a query naming a missing table fails at planning, whatever its CASE says.
    // pg_class is read with the statement's snapshot; to_regclass() would consult the backend's
    // catalog cache, which can still say "no such table" after another replica's migration
    // committed while this one waited for the migration lock.
    Result exists(PQexec(conn_,
                         "SELECT count(*) FROM pg_catalog.pg_class c JOIN pg_catalog.pg_namespace "
                         "n ON n.oid = c.relnamespace WHERE c.relname = 'safetune_schema' AND "
                         "n.nspname = current_schema()"),
                  &PQclear);
    Check(exists.get(), "schema version");
    if (std::strcmp(PQgetvalue(exists.get(), 0, 0), "0") == 0) return 0;
    Result res(PQexec(conn_, "SELECT coalesce(max(version), 0) FROM safetune_schema"), &PQclear);
    Check(res.get(), "schema version");
    return std::atoi(PQgetvalue(res.get(), 0, 0));
  }
  void SetUserVersion(int version) override {
    // PostgreSQL has no PRAGMA user_version: one row in safetune_schema stands for it (the
    // schema equivalence test leaves this table out).
    Exec(
        "CREATE TABLE IF NOT EXISTS safetune_schema (id integer PRIMARY KEY CHECK (id = 1), "
        "version integer NOT NULL); "
        "INSERT INTO safetune_schema (id, version) VALUES (1, " +
        std::to_string(version) + ") ON CONFLICT (id) DO UPDATE SET version = excluded.version");
  }
  bool InTransaction() const override {
    const PGTransactionStatusType s = PQtransactionStatus(conn_);
    return s == PQTRANS_INTRANS || s == PQTRANS_INERROR || s == PQTRANS_ACTIVE;
  }
  bool IsBroken() const override { return PQstatus(conn_) != CONNECTION_OK; }
  Dialect dialect() const override { return Dialect::kPostgres; }
  const std::string& path() const override { return url_; }
  const char* BeginSql(TxMode mode) const override {
    return mode == TxMode::kImmediate ? "BEGIN ISOLATION LEVEL READ COMMITTED"
                                      : "BEGIN ISOLATION LEVEL REPEATABLE READ";
  }

  PGconn* conn() const { return conn_; }
  void set_changes(int n) { changes_ = n; }
  void Check(const PGresult* res, const std::string& context) const {
    const ExecStatusType st = res ? PQresultStatus(res) : PGRES_FATAL_ERROR;
    if (st != PGRES_COMMAND_OK && st != PGRES_TUPLES_OK) Throw(conn_, res, context);
  }

 private:
  PGconn* conn_;
  std::string url_;
  int changes_ = 0;
};

bool PgStatement::Step() {
  if (!result_) {
    const int n = static_cast<int>(params_.size());
    std::vector<const char*> values(n);
    std::vector<int> lengths(n);
    std::vector<int> formats(n);
    std::vector<Oid> types(n);
    for (int i = 0; i < n; ++i) {
      values[i] = params_[i].value ? params_[i].value->data() : nullptr;
      lengths[i] = params_[i].value ? static_cast<int>(params_[i].value->size()) : 0;
      formats[i] = params_[i].format;
      types[i] = params_[i].type;
    }
    result_.reset(PQexecParams(conn_->conn(), sql_.c_str(), n, types.data(), values.data(),
                               lengths.data(), formats.data(), 0));
    conn_->Check(result_.get(), "step '" + sql_.substr(0, 60) + "'");
    const char* tuples = PQcmdTuples(result_.get());
    if (tuples && *tuples) conn_->set_changes(std::atoi(tuples));
    row_ = -1;
  }
  if (row_ + 1 >= PQntuples(result_.get())) {
    row_ = PQntuples(result_.get());
    return false;
  }
  ++row_;
  return true;
}
}  // namespace

std::unique_ptr<ConnectionDriver> OpenPostgres(const std::string& url,
                                               const ConnectionOptions& options) {
  // The URL first (expand_dbname), then what the driver sets: later keywords override it.
  const std::string connect_timeout =
      std::to_string(std::max(2, (options.busy_timeout_ms + 999) / 1000));
  std::string settings = "-c lock_timeout=" + std::to_string(options.busy_timeout_ms);
  if (options.read_only) settings += " -c default_transaction_read_only=on";
  const char* keywords[] = {"dbname",          "connect_timeout",  "options",
                            "client_encoding", "application_name", nullptr};
  const char* values[] = {
      url.c_str(), connect_timeout.c_str(), settings.c_str(), "UTF8", "safetune", nullptr};
  PGconn* conn = PQconnectdbParams(keywords, values, 1);
  if (conn == nullptr || PQstatus(conn) != CONNECTION_OK) {
    std::string msg = "cannot connect to PostgreSQL: ";
    msg += conn ? PQerrorMessage(conn) : "out of memory";
    while (!msg.empty() && (msg.back() == '\n' || msg.back() == ' ')) msg.pop_back();
    PQfinish(conn);
    throw StoreError(SQLITE_CANTOPEN, msg, StorageFault::kUnreachable);
  }
  // NOTICEs ("relation ... already exists, skipping") are not errors and not for stderr.
  PQsetNoticeProcessor(
      conn, [](void*, const char*) {}, nullptr);
  return std::make_unique<PgConnection>(conn, url);
}

}  // namespace safetune::store::detail
