#include "server/store/migrations.h"

#include "server/store/dialect.h"

namespace safetune::store {

const char* ToString(MigrationStatus s) {
  switch (s) {
    case MigrationStatus::kUpToDate: return "up_to_date";
    case MigrationStatus::kApplied: return "applied";
    case MigrationStatus::kDatabaseNewer: return "database_newer";
    case MigrationStatus::kFailed: return "failed";
  }
  return "unknown";
}

std::string MigrationSummary::BriefReport() const {
  std::string s = std::string("migrations ") + ToString(status) + ": version " +
                  std::to_string(from_version) + " -> " + std::to_string(to_version);
  if (!applied.empty()) {
    s += " (applied";
    for (const std::string& a : applied) s += " " + a;
    s += ")";
  }
  if (!message.empty()) s += ": " + message;
  return s;
}

MigrationSummary ApplyMigrations(Connection& db, const std::vector<Migration>& migrations) {
  MigrationSummary summary;
  const int newest = migrations.empty() ? 0 : migrations.back().version;
  try {
    summary.from_version = db.UserVersion();
    summary.to_version = summary.from_version;
    if (summary.from_version > newest) {
      summary.status = MigrationStatus::kDatabaseNewer;
      summary.message = "database schema version " + std::to_string(summary.from_version) +
                        " is newer than this binary's " + std::to_string(newest) +
                        "; upgrade safetune instead";
      return summary;
    }
    for (const Migration& m : migrations) {
      Transaction tx(db, TxMode::kImmediate);
      if (const std::string lock = SqlMigrationLock(db.dialect()); !lock.empty()) db.Exec(lock);
      // Re-read inside the write lock: another process may have migrated meanwhile.
      const int current = db.UserVersion();
      if (m.version <= current) continue;
      if (m.version != current + 1) {
        summary.message = std::string("migration ") + m.name + " skips a version (database at " +
                          std::to_string(current) + ")";
        return summary;
      }
      db.Exec(m.sql);
      db.SetUserVersion(m.version);
      tx.Commit();
      summary.applied.push_back(m.name);
      summary.to_version = m.version;
    }
    summary.to_version = db.UserVersion();
    summary.status =
        summary.applied.empty() ? MigrationStatus::kUpToDate : MigrationStatus::kApplied;
  } catch (const StoreError& e) {
    summary.status = MigrationStatus::kFailed;
    summary.message = e.what();
  }
  return summary;
}

}  // namespace safetune::store
