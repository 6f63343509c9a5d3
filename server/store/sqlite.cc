// The SQLite driver behind sql.h.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <sqlite3.h>

#include "server/store/sql_driver.h"

namespace safetune::store::detail {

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

class SqliteStatement final : public StatementDriver {
 public:
  SqliteStatement(sqlite3* db, sqlite3_stmt* stmt) : db_(db), stmt_(stmt) {}
  ~SqliteStatement() override { sqlite3_finalize(stmt_); }
  SqliteStatement(const SqliteStatement&) = delete;
  SqliteStatement& operator=(const SqliteStatement&) = delete;

  void BindInt(int index, std::int64_t value) override {
    Check(sqlite3_bind_int64(stmt_, index, value));
  }
  void BindDouble(int index, double value) override {
    Check(sqlite3_bind_double(stmt_, index, value));
  }
  void BindText(int index, std::string_view text) override {
    Check(sqlite3_bind_text(stmt_, index, text.data(), static_cast<int>(text.size()),
                            SQLITE_TRANSIENT));
  }
  void BindBlob(int index, const std::vector<unsigned char>& blob) override {
    Check(sqlite3_bind_blob(stmt_, index, blob.data(), static_cast<int>(blob.size()),
                            SQLITE_TRANSIENT));
  }
  void BindNull(int index) override { Check(sqlite3_bind_null(stmt_, index)); }

  bool Step() override {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    const std::string sql = sqlite3_sql(stmt_) ? sqlite3_sql(stmt_) : "";
    Throw(db_, rc, "step '" + sql.substr(0, 60) + "'");
  }
  void Reset() override {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }

  bool IsNull(int col) const override { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
  std::int64_t Int(int col) const override { return sqlite3_column_int64(stmt_, col); }
  double Double(int col) const override { return sqlite3_column_double(stmt_, col); }
  std::string Text(int col) const override {
    const unsigned char* p = sqlite3_column_text(stmt_, col);
    return p ? std::string(reinterpret_cast<const char*>(p),
                           static_cast<std::size_t>(sqlite3_column_bytes(stmt_, col)))
             : std::string();
  }
  std::vector<unsigned char> Blob(int col) const override {
    const auto* p = static_cast<const unsigned char*>(sqlite3_column_blob(stmt_, col));
    const int n = sqlite3_column_bytes(stmt_, col);
    return p ? std::vector<unsigned char>(p, p + n) : std::vector<unsigned char>();
  }

 private:
  void Check(int rc) const {
    if (rc != SQLITE_OK) Throw(db_, rc, "bind");
  }
  sqlite3* db_;
  sqlite3_stmt* stmt_;
};

class SqliteConnection final : public ConnectionDriver {
 public:
  SqliteConnection(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  ~SqliteConnection() override { sqlite3_close_v2(db_); }
  SqliteConnection(const SqliteConnection&) = delete;
  SqliteConnection& operator=(const SqliteConnection&) = delete;

  std::unique_ptr<StatementDriver> Prepare(std::string_view sql) override {
    sqlite3_stmt* stmt = nullptr;
    const int rc =
        sqlite3_prepare_v2(db_, sql.data(), static_cast<int>(sql.size()), &stmt, nullptr);
    if (rc != SQLITE_OK) Throw(db_, rc, "prepare '" + std::string(sql.substr(0, 60)) + "'");
    return std::make_unique<SqliteStatement>(db_, stmt);
  }
  void Exec(const std::string& sql) override {
    char* err = nullptr;
    const int rc = sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err);
    if (rc != SQLITE_OK) {
      std::string msg = err ? err : sqlite3_errstr(rc);
      sqlite3_free(err);
      throw StoreError(sqlite3_extended_errcode(db_), "exec: " + msg);
    }
  }
  std::int64_t LastInsertRowId() const override { return sqlite3_last_insert_rowid(db_); }
  int Changes() const override { return sqlite3_changes(db_); }
  int UserVersion() override {
    std::unique_ptr<StatementDriver> st = Prepare("PRAGMA user_version");
    st->Step();
    return static_cast<int>(st->Int(0));
  }
  void SetUserVersion(int version) override {
    Exec("PRAGMA user_version = " + std::to_string(version));
  }
  bool InTransaction() const override { return sqlite3_get_autocommit(db_) == 0; }
  Dialect dialect() const override { return Dialect::kSqlite; }
  const std::string& path() const override { return path_; }
  sqlite3* raw() const override { return db_; }
  const char* BeginSql(TxMode mode) const override {
    return mode == TxMode::kImmediate ? "BEGIN IMMEDIATE" : "BEGIN DEFERRED";
  }

 private:
  sqlite3* db_;
  std::string path_;
};
}  // namespace

std::unique_ptr<ConnectionDriver> OpenSqlite(const std::string& path,
                                             const ConnectionOptions& options) {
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
  auto conn = std::make_unique<SqliteConnection>(db, path);
  sqlite3_busy_timeout(db, options.busy_timeout_ms);
  sqlite3_extended_result_codes(db, 1);
  if (path != ":memory:" && !options.read_only) {
    std::unique_ptr<StatementDriver> wal = conn->Prepare("PRAGMA journal_mode=WAL");
    if (!wal->Step() || wal->Text(0) != "wal") {
      throw StoreError(SQLITE_ERROR, "cannot switch '" + path + "' to WAL journal mode");
    }
  }
  conn->Exec("PRAGMA synchronous=FULL; PRAGMA foreign_keys=ON;");
  return conn;
}

}  // namespace safetune::store::detail
