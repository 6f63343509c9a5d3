#include "server/store/sql.h"

#include <sqlite3.h>

#include "server/store/sql_driver.h"

namespace safetune::store {

const char* ToString(Dialect dialect) {
  switch (dialect) {
    case Dialect::kSqlite: return "sqlite";
    case Dialect::kPostgres: return "postgresql";
  }
  return "unknown";
}

bool IsPostgresUrl(std::string_view target) {
  return target.rfind("postgresql://", 0) == 0 || target.rfind("postgres://", 0) == 0;
}

std::string RedactedTarget(std::string_view target) {
  std::string out(target);
  if (!IsPostgresUrl(target)) return out;
  const std::size_t scheme_end = out.find("://") + 3;
  const std::size_t at = out.find('@', scheme_end);
  const std::size_t colon = out.find(':', scheme_end);
  if (at != std::string::npos && colon != std::string::npos && colon < at) {
    out.replace(colon + 1, at - colon - 1, "***");
  }
  const std::size_t pw = out.find("password=");
  if (pw != std::string::npos) {
    const std::size_t end = out.find('&', pw);
    out.replace(pw + 9, (end == std::string::npos ? out.size() : end) - pw - 9, "***");
  }
  return out;
}

#ifdef SAFETUNE_HAVE_POSTGRESQL
bool PostgresCompiledIn() { return true; }
#else
bool PostgresCompiledIn() { return false; }
namespace detail {
std::unique_ptr<ConnectionDriver> OpenPostgres(const std::string&, const ConnectionOptions&) {
  throw StoreError(SQLITE_CANTOPEN,
                   "PostgreSQL support is not compiled into this safetune (libpq-dev was not "
                   "found when it was built; docker/install-deps.sh installs it)");
}
}  // namespace detail
#endif

bool StoreError::IsConstraint() const { return (code_ & 0xff) == SQLITE_CONSTRAINT; }
bool StoreError::IsUnique() const {
  return code_ == SQLITE_CONSTRAINT_UNIQUE || code_ == SQLITE_CONSTRAINT_PRIMARYKEY;
}
bool StoreError::IsBusy() const {
  return (code_ & 0xff) == SQLITE_BUSY || (code_ & 0xff) == SQLITE_LOCKED;
}
bool StoreError::IsFull() const { return (code_ & 0xff) == SQLITE_FULL; }
bool StoreError::IsReadOnly() const { return (code_ & 0xff) == SQLITE_READONLY; }
bool StoreError::IsIoError() const { return (code_ & 0xff) == SQLITE_IOERR; }
bool StoreError::IsCantOpen() const { return (code_ & 0xff) == SQLITE_CANTOPEN; }
bool StoreError::IsCorrupt() const {
  return (code_ & 0xff) == SQLITE_CORRUPT || (code_ & 0xff) == SQLITE_NOTADB;
}

const char* ToString(StorageFault fault) {
  switch (fault) {
    case StorageFault::kNone: return "none";
    case StorageFault::kFull: return "full";
    case StorageFault::kReadOnly: return "read_only";
    case StorageFault::kIoError: return "io_error";
    case StorageFault::kCantOpen: return "cant_open";
    case StorageFault::kCorrupt: return "corrupt";
    case StorageFault::kUnreachable: return "unreachable";
  }
  return "unknown";
}

StorageFault StorageFaultOf(int sqlite_code) {
  switch (sqlite_code & 0xff) {
    case SQLITE_FULL: return StorageFault::kFull;
    case SQLITE_READONLY: return StorageFault::kReadOnly;
    // SQLITE_IOERR_NOMEM is memory, not storage, but it is as transient as the others.
    case SQLITE_IOERR: return StorageFault::kIoError;
    case SQLITE_CANTOPEN: return StorageFault::kCantOpen;
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB: return StorageFault::kCorrupt;
    default: return StorageFault::kNone;
  }
}

const char* StorageFaultMessage(StorageFault fault) {
  switch (fault) {
    case StorageFault::kNone: return "the database is available";
    case StorageFault::kFull: return "the database disk is full";
    case StorageFault::kReadOnly:
      return "the database is read-only (file or directory permissions, an immutable file, a "
             "read-only mount, or the file was replaced under the server)";
    case StorageFault::kIoError: return "the database disk reported an I/O error";
    case StorageFault::kCantOpen: return "a database file cannot be opened or created";
    case StorageFault::kCorrupt:
      return "the database file is damaged; an operator must restore it from a backup";
    case StorageFault::kUnreachable:
      return "the database server cannot be reached or dropped the connection";
  }
  return "the database is unavailable";
}

Connection Connection::Open(const std::string& target, const ConnectionOptions& options) {
  return Connection(IsPostgresUrl(target) ? detail::OpenPostgres(target, options)
                                          : detail::OpenSqlite(target, options));
}

Connection::Connection(std::unique_ptr<detail::ConnectionDriver> driver)
    : driver_(std::move(driver)) {}
Connection::Connection(Connection&&) noexcept = default;
Connection& Connection::operator=(Connection&&) noexcept = default;
Connection::~Connection() = default;

Statement Connection::Prepare(std::string_view sql) { return Statement(driver_->Prepare(sql)); }
void Connection::Exec(const std::string& sql) { driver_->Exec(sql); }
std::int64_t Connection::LastInsertRowId() const { return driver_->LastInsertRowId(); }
int Connection::Changes() const { return driver_->Changes(); }
int Connection::UserVersion() { return driver_->UserVersion(); }
void Connection::SetUserVersion(int version) { driver_->SetUserVersion(version); }
bool Connection::InTransaction() const { return driver_->InTransaction(); }
bool Connection::IsBroken() const { return driver_->IsBroken(); }
Dialect Connection::dialect() const { return driver_->dialect(); }
const std::string& Connection::path() const { return driver_->path(); }
sqlite3* Connection::raw() const { return driver_->raw(); }

Statement::Statement(std::unique_ptr<detail::StatementDriver> driver)
    : driver_(std::move(driver)) {}
Statement::Statement(Statement&&) noexcept = default;
Statement& Statement::operator=(Statement&&) noexcept = default;
Statement::~Statement() = default;

Statement& Statement::Bind(int index, std::int64_t value) {
  driver_->BindInt(index, value);
  return *this;
}
Statement& Statement::Bind(int index, double value) {
  driver_->BindDouble(index, value);
  return *this;
}
Statement& Statement::Bind(int index, std::string_view text) {
  driver_->BindText(index, text);
  return *this;
}
Statement& Statement::BindBlob(int index, const std::vector<unsigned char>& blob) {
  driver_->BindBlob(index, blob);
  return *this;
}
Statement& Statement::BindNull(int index) {
  driver_->BindNull(index);
  return *this;
}
Statement& Statement::Bind(int index, const std::optional<std::string>& text) {
  return text ? Bind(index, std::string_view(*text)) : BindNull(index);
}

bool Statement::Step() { return driver_->Step(); }
void Statement::Run() {
  while (Step()) {
  }
}
void Statement::Reset() { driver_->Reset(); }
bool Statement::IsNull(int col) const { return driver_->IsNull(col); }
std::int64_t Statement::Int(int col) const { return driver_->Int(col); }
double Statement::Double(int col) const { return driver_->Double(col); }
std::string Statement::Text(int col) const { return driver_->Text(col); }
std::optional<std::string> Statement::OptionalText(int col) const {
  if (IsNull(col)) return std::nullopt;
  return Text(col);
}
std::vector<unsigned char> Statement::Blob(int col) const { return driver_->Blob(col); }

Transaction::Transaction(Connection& db, TxMode mode) : db_(db) {
  db_.Exec(db_.driver_->BeginSql(mode));
}
Transaction::~Transaction() {
  if (open_) {
    try {
      db_.Exec("ROLLBACK");
    } catch (const StoreError&) {
      // The transaction may already have been rolled back by SQLite (e.g. SQLITE_FULL), or the
      // PostgreSQL connection is gone (the server rolls back).
    }
  }
}
void Transaction::Commit() {
  db_.Exec("COMMIT");
  open_ = false;
}
void Transaction::Rollback() {
  open_ = false;
  db_.Exec("ROLLBACK");
}

}  // namespace safetune::store
