#include "server/store/database.h"

#include <sqlite3.h>

#include <chrono>

namespace safetune::store {

namespace {
constexpr int kBusyCode = SQLITE_BUSY;  // StoreError::IsBusy(): the API's 503 with Retry-After
}  // namespace

bool Database::Options::IsValid(std::string* why) const {
  if (path.empty()) {
    *why = "database path is empty";
    return false;
  }
  if (connections < 1 || connections > 64) {
    *why = "connections must be in [1, 64]";
    return false;
  }
  if (busy_timeout_ms < 0) {
    *why = "busy_timeout_ms must be >= 0";
    return false;
  }
  if (acquire_timeout_ms < 0) {
    *why = "acquire_timeout_ms must be >= 0";
    return false;
  }
  return true;
}

std::unique_ptr<Database> Database::Open(const Options& options, std::string* why,
                                         MigrationSummary* migrations) {
  if (!options.IsValid(why)) return nullptr;
  std::unique_ptr<Database> db(new Database(options));
  const int n = options.path == ":memory:" ? 1 : options.connections;
  try {
    auto first = std::make_unique<Connection>(
        Connection::Open(options.path, {.busy_timeout_ms = options.busy_timeout_ms}));
    MigrationSummary summary = ApplyMigrations(*first);
    if (migrations) *migrations = summary;
    if (!summary.IsUsable()) {
      *why = summary.BriefReport();
      return nullptr;
    }
    db->idle_.push_back(std::move(first));
    for (int i = 1; i < n; ++i) {
      db->idle_.push_back(std::make_unique<Connection>(
          Connection::Open(options.path, {.busy_timeout_ms = options.busy_timeout_ms})));
    }
  } catch (const StoreError& e) {
    *why = e.what();
    return nullptr;
  }
  db->open_ = static_cast<int>(db->idle_.size());
  return db;
}

Database::Lease Database::Acquire() {
  std::unique_lock<std::mutex> lock(mu_);
  const int capacity = options_.path == ":memory:" ? 1 : options_.connections;
  const auto available = [&] { return !idle_.empty() || open_ < capacity; };
  if (options_.acquire_timeout_ms == 0) {
    cv_.wait(lock, available);
  } else if (!cv_.wait_for(lock, std::chrono::milliseconds(options_.acquire_timeout_ms),
                           available)) {
    throw StoreError(kBusyCode, "all " + std::to_string(capacity) +
                                    " database connections stayed in use for " +
                                    std::to_string(options_.acquire_timeout_ms) + " ms");
  }
  if (!idle_.empty()) {
    std::unique_ptr<Connection> conn = std::move(idle_.back());
    idle_.pop_back();
    return Lease(this, std::move(conn));
  }
  // A broken connection was dropped: open its replacement outside the lock.
  ++open_;
  lock.unlock();
  try {
    return Lease(this, std::make_unique<Connection>(Connection::Open(
                           options_.path, {.busy_timeout_ms = options_.busy_timeout_ms})));
  } catch (...) {
    {
      std::lock_guard<std::mutex> relock(mu_);
      --open_;
    }
    cv_.notify_one();
    throw;
  }
}

void Database::Release(std::unique_ptr<Connection> conn) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (conn->IsBroken()) {
      --open_;  // dropped; Acquire() opens a new one
    } else {
      idle_.push_back(std::move(conn));
    }
  }
  cv_.notify_one();
}

Database::Lease::~Lease() {
  if (conn_) db_->Release(std::move(conn_));
}

}  // namespace safetune::store
