// Schema migrations: migrations/<dialect>/NNNN_name.sql (sqlite/, postgresql/: one schema
// history, the same numbers and names in both), embedded into the binary at build time.
//
// ApplyMigrations() brings a database to the newest version this binary knows. Each migration
// runs in its own write transaction together with its version bump (SQLite: `PRAGMA
// user_version`; PostgreSQL: the row of table safetune_schema), so a crash leaves the database at
// a whole version. On PostgreSQL an advisory lock makes replicas that start together migrate one
// at a time. A database whose version is newer than the binary is refused (status
// kDatabaseNewer) and left untouched.
#pragma once

#include <string>
#include <vector>

#include "server/store/sql.h"

namespace safetune::store {

struct Migration {
  int version;       // NNNN; versions are 1, 2, 3, ... without gaps
  const char* name;  // file name without extension
  const char* sql;
};

// The migrations compiled into this binary for `dialect`, in version order.
const std::vector<Migration>& EmbeddedMigrations(Dialect dialect = Dialect::kSqlite);

enum class MigrationStatus { kUpToDate, kApplied, kDatabaseNewer, kFailed };
const char* ToString(MigrationStatus s);

struct MigrationSummary {
  MigrationStatus status = MigrationStatus::kFailed;
  int from_version = 0;
  int to_version = 0;
  std::vector<std::string> applied;  // names, in order
  std::string message;
  bool IsUsable() const {
    return status == MigrationStatus::kUpToDate || status == MigrationStatus::kApplied;
  }
  std::string BriefReport() const;
};

MigrationSummary ApplyMigrations(Connection& db, const std::vector<Migration>& migrations);
inline MigrationSummary ApplyMigrations(Connection& db) {
  return ApplyMigrations(db, EmbeddedMigrations(db.dialect()));
}

}  // namespace safetune::store
