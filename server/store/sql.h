// RAII wrappers over the service's SQL database (the shape of SQLiteCpp / Chromium sql/):
// Connection, Statement, Transaction, over one of two drivers. No sqlite3.h or libpq-fe.h here.
//
//   SQLite      a file path (or ":memory:"): the embedded default (server/store/sqlite.cc)
//   PostgreSQL  a "postgresql://" or "postgres://" URL (server/store/postgres.cc, built when
//               libpq-dev is found; otherwise Open() says it is not compiled in)
//
// The repositories (repository.h) are written once against this interface: parameters are
// SQLite's 1-based ?1, ?2, ... (the PostgreSQL driver rewrites them to $1, $2, ...), and the few
// dialect-specific fragments are in dialect.h.
//
// Every SQLite connection is opened with WAL, synchronous=FULL, foreign_keys=ON and a busy
// timeout. Writes go through Transaction(conn, TxMode::kImmediate) so the write lock is taken up
// front (a deferred transaction that reads first can hit SQLITE_BUSY despite the timeout). On
// PostgreSQL kImmediate is READ COMMITTED (writers serialize on the rows they lock) and kDeferred
// is REPEATABLE READ (one snapshot for the whole transaction, as SQLite's read transaction).
//
//   Connection db = Connection::Open("safetune.db");
//   Transaction tx(db, TxMode::kImmediate);
//   Statement st = db.Prepare("INSERT INTO t(a) VALUES (?1)");
//   st.Bind(1, 42);
//   st.Run();
//   tx.Commit();          // a Transaction that is destroyed uncommitted rolls back
//
// Errors (disk full, corrupt file, constraint violations, a lost server) throw StoreError with
// SQLite's extended result code (the PostgreSQL driver maps its SQLSTATE onto the same codes, so
// IsUnique() and the rest mean the same on both); callers that expect a constraint (e.g. UNIQUE)
// check IsUnique(), and the API turns a storage fault (Fault() != kNone) into 503
// `storage_unavailable`.
//
// A database file that Open() creates is created with mode 0600 whatever the umask; SQLite gives
// its -wal and -shm files the main file's mode (tests/unit/server/store_test.cc checks both).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

struct sqlite3;

namespace safetune::store {

// Which database a Connection talks to (append only).
enum class Dialect { kSqlite, kPostgres };
const char* ToString(Dialect dialect);
// True for "postgresql://..." and "postgres://..." (libpq's URI forms); anything else is a file.
bool IsPostgresUrl(std::string_view target);
// Whether this binary has the PostgreSQL driver (libpq found at build time).
bool PostgresCompiledIn();
// `target` fit for a log line: a PostgreSQL URL's password (user:PASSWORD@ or password=...)
// replaced by "***"; a file path as it is.
std::string RedactedTarget(std::string_view target);
// The dialect a --db target selects.
inline Dialect DialectOf(std::string_view target) {
  return IsPostgresUrl(target) ? Dialect::kPostgres : Dialect::kSqlite;
}

// Why the storage cannot serve a request, as far as the error tells (append only).
enum class StorageFault {
  kNone,         // not a storage fault (a constraint, a bug, busy: see IsBusy())
  kFull,         // SQLITE_FULL: the disk (or a quota) is full
  kReadOnly,     // SQLITE_READONLY*: file or directory permissions, an immutable file, a read-only
                 // mount, or the file was moved or replaced under the server
  kIoError,      // SQLITE_IOERR*: the operating system reported an I/O error
  kCantOpen,     // SQLITE_CANTOPEN*: a database, WAL or temporary file cannot be opened or created
  kCorrupt,      // SQLITE_CORRUPT* / SQLITE_NOTADB: the file is damaged; only a restore repairs it
  kUnreachable,  // PostgreSQL: the server cannot be reached or dropped the connection
};
const char* ToString(StorageFault fault);
// The fault an extended result code stands for (kNone for codes that are not storage faults).
StorageFault StorageFaultOf(int sqlite_code);
// A sentence for clients: what is wrong, without file names.
const char* StorageFaultMessage(StorageFault fault);

class StoreError : public std::runtime_error {
 public:
  StoreError(int code, const std::string& what) : std::runtime_error(what), code_(code) {}
  // A fault the code alone does not tell (kUnreachable).
  StoreError(int code, const std::string& what, StorageFault fault)
      : std::runtime_error(what), code_(code), fault_(fault) {}
  int code() const { return code_; }  // SQLite extended result code
  bool IsConstraint() const;          // any SQLITE_CONSTRAINT_*
  bool IsUnique() const;              // SQLITE_CONSTRAINT_UNIQUE or _PRIMARYKEY
  bool IsBusy() const;      // SQLITE_BUSY / SQLITE_LOCKED after the busy timeout (PostgreSQL: a
                            // serialization failure, deadlock, lock or statement timeout)
  bool IsFull() const;      // SQLITE_FULL
  bool IsReadOnly() const;  // any SQLITE_READONLY_*
  bool IsIoError() const;   // any SQLITE_IOERR_*
  bool IsCantOpen() const;  // any SQLITE_CANTOPEN_*
  bool IsCorrupt() const;   // any SQLITE_CORRUPT_*, or SQLITE_NOTADB
  StorageFault Fault() const { return fault_ ? *fault_ : StorageFaultOf(code_); }

 private:
  int code_;
  std::optional<StorageFault> fault_;
};

struct ConnectionOptions {
  // SQLite: the busy handler's bound. PostgreSQL: lock_timeout and the connect timeout.
  int busy_timeout_ms = 5000;
  bool read_only = false;
  // Create the file (mode 0600) when it does not exist; false: a missing file is SQLITE_CANTOPEN.
  // (PostgreSQL: the database must exist; this is ignored.)
  bool create = true;
};

enum class TxMode { kDeferred, kImmediate };

namespace detail {
class ConnectionDriver;
class StatementDriver;
}  // namespace detail

class Statement;

class Connection {
 public:
  // Opens a database file (creating it if needed, see ConnectionOptions::create), ":memory:",
  // or a PostgreSQL URL. Throws StoreError.
  static Connection Open(const std::string& target, const ConnectionOptions& options = {});
  explicit Connection(std::unique_ptr<detail::ConnectionDriver> driver);

  Connection(Connection&&) noexcept;
  Connection& operator=(Connection&&) noexcept;
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;
  ~Connection();

  Statement Prepare(std::string_view sql);
  // Runs one or more statements without results (DDL, PRAGMA with no row).
  void Exec(const std::string& sql);
  // SQLite only (0 on PostgreSQL: use RETURNING).
  std::int64_t LastInsertRowId() const;
  // Rows changed by the last INSERT, UPDATE or DELETE.
  int Changes() const;
  // The schema version: PRAGMA user_version (SQLite), table safetune_schema (PostgreSQL).
  int UserVersion();
  // Sets it, inside the caller's transaction (migrations).
  void SetUserVersion(int version);
  // Whether a transaction is open (PostgreSQL: also one in the aborted state, until ROLLBACK).
  bool InTransaction() const;
  // PostgreSQL: the connection to the server is lost (it must be replaced). SQLite: never.
  bool IsBroken() const;
  Dialect dialect() const;
  // The file path, ":memory:" or the URL Open() was given.
  const std::string& path() const;

  // The SQLite handle (backup, tests); nullptr on PostgreSQL.
  sqlite3* raw() const;

 private:
  friend class Transaction;
  std::unique_ptr<detail::ConnectionDriver> driver_;
};

class Statement {
 public:
  explicit Statement(std::unique_ptr<detail::StatementDriver> driver);
  Statement(Statement&&) noexcept;
  Statement& operator=(Statement&&) noexcept;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  ~Statement();

  // Parameters are 1-based (?1, ?2, ...).
  Statement& Bind(int index, std::int64_t value);
  Statement& Bind(int index, int value) { return Bind(index, static_cast<std::int64_t>(value)); }
  Statement& Bind(int index, double value);
  Statement& Bind(int index, std::string_view text);
  Statement& Bind(int index, const char* text) { return Bind(index, std::string_view(text)); }
  Statement& Bind(int index, const std::string& text) {
    return Bind(index, std::string_view(text));
  }
  Statement& BindBlob(int index, const std::vector<unsigned char>& blob);
  Statement& BindNull(int index);
  Statement& Bind(int index, const std::optional<std::string>& text);

  // Steps once: true when a row is available, false when done. Throws StoreError.
  bool Step();
  // Steps to completion, expecting no rows.
  void Run();
  // Back to before the first Step(), with every parameter cleared.
  void Reset();

  bool IsNull(int col) const;
  std::int64_t Int(int col) const;
  double Double(int col) const;
  std::string Text(int col) const;
  std::optional<std::string> OptionalText(int col) const;
  std::vector<unsigned char> Blob(int col) const;

 private:
  std::unique_ptr<detail::StatementDriver> driver_;
};

// Begins on construction; rolls back on destruction unless Commit() was called.
class Transaction {
 public:
  Transaction(Connection& db, TxMode mode);
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  ~Transaction();
  void Commit();
  void Rollback();

 private:
  Connection& db_;
  bool open_ = true;
};

}  // namespace safetune::store
