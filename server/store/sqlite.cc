#include "server/store/sqlite.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <sqlite3.h>

namespace safetune::store {

namespace {
// Creates `path` empty with mode 0600 when it does not exist yet, so SQLite opens a file nobody
// else can read (fchmod: the umask does not apply). SQLite creates -wal and -shm with the main
// file's mode. An existing file keeps its mode (the operator's choice). Errors are left for
// sqlite3_open_v2 to report.
void CreatePrivateFileIfMissing(const std::string& path) {
  if (path.empty() || path == ":memory:" || path.rfind("file:", 0) == 0) return;
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC | O_NOFOLLOW, 0600);
  if (fd < 0) return;
  (void)::fchmod(fd, 0600);
  ::close(fd);
}

[[noreturn]] void Throw(sqlite3* db, int rc, const std::string& context) {
  const int ext = db != nullptr ? sqlite3_extended_errcode(db) : rc;
  std::string msg = context + ": ";
  msg += db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  throw StoreError(ext, msg);
}
}  // namespace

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
  }
  return "the database is unavailable";
}

Connection Connection::Open(const std::string& path, const ConnectionOptions& options) {
  const bool create = options.create && !options.read_only;
  if (create) CreatePrivateFileIfMissing(path);
  sqlite3* db = nullptr;
  const int flags = (options.read_only ? SQLITE_OPEN_READONLY
                     : create          ? SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE
                                       : SQLITE_OPEN_READWRITE) |
                    SQLITE_OPEN_NOMUTEX | SQLITE_OPEN_EXRESCODE;
  const int rc = sqlite3_open_v2(path.c_str(), &db, flags, nullptr);
  if (rc != SQLITE_OK) {
    std::string msg =
        "cannot open database '" + path + "': " + (db ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
    sqlite3_close(db);
    throw StoreError(rc, msg);
  }
  Connection conn(db, path);
  sqlite3_busy_timeout(db, options.busy_timeout_ms);
  sqlite3_extended_result_codes(db, 1);
  if (path != ":memory:" && !options.read_only) {
    Statement wal = conn.Prepare("PRAGMA journal_mode=WAL");
    if (!wal.Step() || wal.Text(0) != "wal") {
      throw StoreError(SQLITE_ERROR, "cannot switch '" + path + "' to WAL journal mode");
    }
  }
  conn.Exec("PRAGMA synchronous=FULL; PRAGMA foreign_keys=ON;");
  return conn;
}

Connection::Connection(Connection&& o) noexcept : db_(o.db_), path_(std::move(o.path_)) {
  o.db_ = nullptr;
}
Connection& Connection::operator=(Connection&& o) noexcept {
  if (this != &o) {
    if (db_) sqlite3_close_v2(db_);
    db_ = o.db_;
    path_ = std::move(o.path_);
    o.db_ = nullptr;
  }
  return *this;
}
Connection::~Connection() {
  if (db_) sqlite3_close_v2(db_);
}

Statement Connection::Prepare(std::string_view sql) {
  sqlite3_stmt* stmt = nullptr;
  const int rc = sqlite3_prepare_v2(db_, sql.data(), static_cast<int>(sql.size()), &stmt, nullptr);
  if (rc != SQLITE_OK) Throw(db_, rc, "prepare '" + std::string(sql.substr(0, 60)) + "'");
  return Statement(db_, stmt);
}

void Connection::Exec(const std::string& sql) {
  char* err = nullptr;
  const int rc = sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err);
  if (rc != SQLITE_OK) {
    std::string msg = err ? err : sqlite3_errstr(rc);
    sqlite3_free(err);
    throw StoreError(sqlite3_extended_errcode(db_), "exec: " + msg);
  }
}

std::int64_t Connection::LastInsertRowId() const { return sqlite3_last_insert_rowid(db_); }
int Connection::Changes() const { return sqlite3_changes(db_); }

int Connection::UserVersion() {
  Statement st = Prepare("PRAGMA user_version");
  st.Step();
  return static_cast<int>(st.Int(0));
}

Statement::Statement(Statement&& o) noexcept : db_(o.db_), stmt_(o.stmt_) { o.stmt_ = nullptr; }
Statement& Statement::operator=(Statement&& o) noexcept {
  if (this != &o) {
    if (stmt_) sqlite3_finalize(stmt_);
    db_ = o.db_;
    stmt_ = o.stmt_;
    o.stmt_ = nullptr;
  }
  return *this;
}
Statement::~Statement() {
  if (stmt_) sqlite3_finalize(stmt_);
}

void Statement::Check(int rc) const {
  if (rc != SQLITE_OK) Throw(db_, rc, "bind");
}

Statement& Statement::Bind(int index, std::int64_t value) {
  Check(sqlite3_bind_int64(stmt_, index, value));
  return *this;
}
Statement& Statement::Bind(int index, double value) {
  Check(sqlite3_bind_double(stmt_, index, value));
  return *this;
}
Statement& Statement::Bind(int index, std::string_view text) {
  Check(sqlite3_bind_text(stmt_, index, text.data(), static_cast<int>(text.size()),
                          SQLITE_TRANSIENT));
  return *this;
}
Statement& Statement::BindBlob(int index, const std::vector<unsigned char>& blob) {
  Check(sqlite3_bind_blob(stmt_, index, blob.data(), static_cast<int>(blob.size()),
                          SQLITE_TRANSIENT));
  return *this;
}
Statement& Statement::BindNull(int index) {
  Check(sqlite3_bind_null(stmt_, index));
  return *this;
}
Statement& Statement::Bind(int index, const std::optional<std::string>& text) {
  return text ? Bind(index, std::string_view(*text)) : BindNull(index);
}

bool Statement::Step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  const std::string sql = sqlite3_sql(stmt_) ? sqlite3_sql(stmt_) : "";
  Throw(db_, rc, "step '" + sql.substr(0, 60) + "'");
}

void Statement::Run() {
  while (Step()) {
  }
}

void Statement::Reset() {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
}

bool Statement::IsNull(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
std::int64_t Statement::Int(int col) const { return sqlite3_column_int64(stmt_, col); }
double Statement::Double(int col) const { return sqlite3_column_double(stmt_, col); }
std::string Statement::Text(int col) const {
  const unsigned char* p = sqlite3_column_text(stmt_, col);
  return p ? std::string(reinterpret_cast<const char*>(p),
                         static_cast<std::size_t>(sqlite3_column_bytes(stmt_, col)))
           : std::string();
}
std::optional<std::string> Statement::OptionalText(int col) const {
  if (IsNull(col)) return std::nullopt;
  return Text(col);
}
std::vector<unsigned char> Statement::Blob(int col) const {
  const auto* p = static_cast<const unsigned char*>(sqlite3_column_blob(stmt_, col));
  const int n = sqlite3_column_bytes(stmt_, col);
  return p ? std::vector<unsigned char>(p, p + n) : std::vector<unsigned char>();
}

Transaction::Transaction(Connection& db, TxMode mode) : db_(db) {
  db_.Exec(mode == TxMode::kImmediate ? "BEGIN IMMEDIATE" : "BEGIN DEFERRED");
}
Transaction::~Transaction() {
  if (open_) {
    try {
      db_.Exec("ROLLBACK");
    } catch (const StoreError&) {
      // The transaction may already have been rolled back by SQLite (e.g. SQLITE_FULL).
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
