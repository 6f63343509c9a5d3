#include "server/store/database.h"

namespace safetune::store {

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
  return db;
}

Database::Lease Database::Acquire() {
  std::unique_lock<std::mutex> lock(mu_);
  cv_.wait(lock, [&] { return !idle_.empty(); });
  std::unique_ptr<Connection> conn = std::move(idle_.back());
  idle_.pop_back();
  return Lease(this, std::move(conn));
}

void Database::Release(std::unique_ptr<Connection> conn) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    idle_.push_back(std::move(conn));
  }
  cv_.notify_one();
}

Database::Lease::~Lease() {
  if (conn_) db_->Release(std::move(conn_));
}

}  // namespace safetune::store
