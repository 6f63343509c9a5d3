// Database: the service's database (a SQLite file, or PostgreSQL: sql.h), migrated, with a
// bounded pool of connections (one per concurrently running handler; a connection must not be
// shared between threads).
//
// The pool never holds more than `connections`. Acquire() waits at most acquire_timeout_ms for
// one to come back, then throws a busy StoreError (the API's 503 with Retry-After): back-pressure
// instead of an unbounded queue. A connection that broke (PostgreSQL: the server restarted or
// dropped it) is not put back; the next Acquire() opens a new one in its place, so a replica
// recovers by itself once the server answers again.
//
//   std::string why;
//   auto db = Database::Open({.path = "safetune.db", .connections = 4}, &why);
//   if (!db) { fatal(why); }
//   Database::Lease conn = db->Acquire();   // blocks until a connection is free
//   Transaction tx(*conn, TxMode::kImmediate); ...
#pragma once

#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "server/store/migrations.h"
#include "server/store/sql.h"

namespace safetune::store {

class Database {
 public:
  struct Options {
    std::string path = "safetune.db";  // ":memory:" for tests (forces one connection)
    int connections = 4;
    int busy_timeout_ms = 5000;
    int acquire_timeout_ms = 0;  // 0: Acquire() waits as long as it takes
    bool IsValid(std::string* why) const;
  };

  // Opens, applies migrations, and opens the pool. std::nullopt-like: nullptr and *why set when
  // the file cannot be opened, a migration fails, or the database is newer than the binary.
  static std::unique_ptr<Database> Open(const Options& options, std::string* why,
                                        MigrationSummary* migrations = nullptr);

  class Lease {
   public:
    Lease(Database* db, std::unique_ptr<Connection> conn) : db_(db), conn_(std::move(conn)) {}
    Lease(Lease&&) = default;
    Lease& operator=(Lease&&) = delete;
    Lease(const Lease&) = delete;
    ~Lease();
    Connection& operator*() { return *conn_; }
    Connection* operator->() { return conn_.get(); }
    Database& database() { return *db_; }

   private:
    Database* db_;
    std::unique_ptr<Connection> conn_;
  };

  // A free connection (opening one if a broken one was dropped). Throws StoreError: busy when
  // none came back within acquire_timeout_ms, or why a new connection could not be opened.
  Lease Acquire();
  // The file, ":memory:" or the PostgreSQL URL.
  const std::string& path() const { return options_.path; }
  Dialect dialect() const { return DialectOf(options_.path); }

  // Writers of this process queue here before BEGIN IMMEDIATE, so they wait for each other on a
  // mutex instead of in SQLite's busy handler, which sleeps in steps up to 100 ms (long p99
  // tails under concurrent writes). Other processes are still serialized by SQLite's lock.
  std::mutex& write_mutex() { return write_mu_; }

 private:
  explicit Database(Options options) : options_(std::move(options)) {}
  void Release(std::unique_ptr<Connection> conn);

  Options options_;
  std::mutex mu_;
  std::mutex write_mu_;
  std::condition_variable cv_;
  std::vector<std::unique_ptr<Connection>> idle_;
  int open_ = 0;  // connections idle or leased (guarded by mu_)
};

// A write transaction on a leased connection: takes the database's write mutex, then
// BEGIN IMMEDIATE; rolls back unless committed; releases the mutex when destroyed.
class WriteTransaction {
 public:
  explicit WriteTransaction(Database::Lease& lease)
      : lock_(lease.database().write_mutex()), tx_(*lease, TxMode::kImmediate) {}
  void Commit() { tx_.Commit(); }
  void Rollback() { tx_.Rollback(); }

 private:
  std::unique_lock<std::mutex> lock_;
  Transaction tx_;
};

}  // namespace safetune::store
