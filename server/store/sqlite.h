// RAII wrappers over SQLite (the shape of SQLiteCpp / Chromium sql/): Connection, Statement,
// Transaction. No sqlite3.h in this header.
//
// Every connection is opened with WAL, synchronous=FULL, foreign_keys=ON and a busy timeout.
// Writes go through Transaction(conn, TxMode::kImmediate) so the write lock is taken up front
// (a deferred transaction that reads first can hit SQLITE_BUSY despite the timeout).
//
//   Connection db = Connection::Open("safetune.db");
//   Transaction tx(db, TxMode::kImmediate);
//   Statement st = db.Prepare("INSERT INTO t(a) VALUES (?1)");
//   st.Bind(1, 42);
//   st.Run();
//   tx.Commit();          // a Transaction that is destroyed uncommitted rolls back
//
// Errors (disk full, corrupt file, constraint violations) throw StoreError with SQLite's
// extended result code; callers that expect a constraint (e.g. UNIQUE) check IsUnique(), and the
// API turns a storage fault (Fault() != kNone) into 503 `storage_unavailable`.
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
struct sqlite3_stmt;

namespace safetune::store {

// Why the storage cannot serve a request, as far as SQLite's result code tells (append only).
enum class StorageFault {
  kNone,      // not a storage fault (a constraint, a bug, busy: see IsBusy())
  kFull,      // SQLITE_FULL: the disk (or a quota) is full
  kReadOnly,  // SQLITE_READONLY*: file or directory permissions, an immutable file, a read-only
              // mount, or the file was moved or replaced under the server
  kIoError,   // SQLITE_IOERR*: the operating system reported an I/O error
  kCantOpen,  // SQLITE_CANTOPEN*: a database, WAL or temporary file cannot be opened or created
  kCorrupt,   // SQLITE_CORRUPT* / SQLITE_NOTADB: the file is damaged; only a restore repairs it
};
const char* ToString(StorageFault fault);
// The fault an extended result code stands for (kNone for codes that are not storage faults).
StorageFault StorageFaultOf(int sqlite_code);
// A sentence for clients: what is wrong, without file names.
const char* StorageFaultMessage(StorageFault fault);

class StoreError : public std::runtime_error {
 public:
  StoreError(int code, const std::string& what) : std::runtime_error(what), code_(code) {}
  int code() const { return code_; }  // SQLite extended result code
  bool IsConstraint() const;          // any SQLITE_CONSTRAINT_*
  bool IsUnique() const;              // SQLITE_CONSTRAINT_UNIQUE or _PRIMARYKEY
  bool IsBusy() const;                // SQLITE_BUSY / SQLITE_LOCKED after the busy timeout
  bool IsFull() const;                // SQLITE_FULL
  bool IsReadOnly() const;            // any SQLITE_READONLY_*
  bool IsIoError() const;             // any SQLITE_IOERR_*
  bool IsCantOpen() const;            // any SQLITE_CANTOPEN_*
  bool IsCorrupt() const;             // any SQLITE_CORRUPT_*, or SQLITE_NOTADB
  StorageFault Fault() const { return StorageFaultOf(code_); }

 private:
  int code_;
};

struct ConnectionOptions {
  int busy_timeout_ms = 5000;
  bool read_only = false;
  // Create the file (mode 0600) when it does not exist; false: a missing file is SQLITE_CANTOPEN.
  bool create = true;
};

class Statement;

class Connection {
 public:
  // Opens (creating if needed, see ConnectionOptions::create) a database file, or ":memory:".
  // Throws StoreError.
  static Connection Open(const std::string& path, const ConnectionOptions& options = {});

  Connection(Connection&&) noexcept;
  Connection& operator=(Connection&&) noexcept;
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;
  ~Connection();

  Statement Prepare(std::string_view sql);
  // Runs one or more statements without results (DDL, PRAGMA with no row).
  void Exec(const std::string& sql);
  std::int64_t LastInsertRowId() const;
  int Changes() const;
  // PRAGMA user_version.
  int UserVersion();
  const std::string& path() const { return path_; }

  sqlite3* raw() const { return db_; }

 private:
  Connection(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  sqlite3* db_ = nullptr;
  std::string path_;
};

class Statement {
 public:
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
  void Reset();

  bool IsNull(int col) const;
  std::int64_t Int(int col) const;
  double Double(int col) const;
  std::string Text(int col) const;
  std::optional<std::string> OptionalText(int col) const;
  std::vector<unsigned char> Blob(int col) const;

 private:
  friend class Connection;
  Statement(sqlite3* db, sqlite3_stmt* stmt) : db_(db), stmt_(stmt) {}
  void Check(int rc) const;
  sqlite3* db_ = nullptr;
  sqlite3_stmt* stmt_ = nullptr;
};

enum class TxMode { kDeferred, kImmediate };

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
