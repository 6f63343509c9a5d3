// The SQL that differs between SQLite and PostgreSQL, in one place. Everything else the
// repositories send is the same text on both (sql.h rewrites ?N parameters for PostgreSQL).
//
//   what                   SQLite                         PostgreSQL
//   now as ISO-8601 text   strftime('%Y-%m-%dT%H:%M:%fZ')  to_char(clock_timestamp() UTC, ...)
//   a JSON text field      json_extract(c, '$.k')          c ->> 'k'  (c is a json column)
//   a float sum, 0 if none total(x)                        coalesce(sum(x), 0)
//   keyset order           the implicit rowid              a rowid identity column (migrations)
//   one writer a session   BEGIN IMMEDIATE serializes      SELECT ... FOR UPDATE (replicas)
//   migrating at once      BEGIN IMMEDIATE serializes      pg_advisory_xact_lock (replicas)
#pragma once

#include <string>

#include "server/store/sql.h"

namespace safetune::store {

// The current UTC time as 'YYYY-MM-DDTHH:MM:SS.mmmZ', the form of every stored time.
inline std::string SqlNowIso(Dialect d) {
  return d == Dialect::kSqlite
             ? "strftime('%Y-%m-%dT%H:%M:%fZ', 'now')"
             : "to_char(clock_timestamp() AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"')";
}

// The text of the top-level `key` of the JSON in `column` (NULL when absent). The audit index
// of migration 0006 is on exactly this expression.
inline std::string SqlJsonField(Dialect d, const std::string& column, const std::string& key) {
  return d == Dialect::kSqlite ? "json_extract(" + column + ", '$." + key + "')"
                               : "(" + column + " ->> '" + key + "')";
}

// A floating-point sum that is 0.0 over no rows.
inline std::string SqlSumOrZero(Dialect d, const std::string& expr) {
  return d == Dialect::kSqlite ? "total(" + expr + ")" : "coalesce(sum(" + expr + "), 0)";
}

// Appended to a SELECT in a write transaction: lock the rows it reads until the transaction
// ends (SQLite: the write transaction holds the whole database already; empty).
inline std::string SqlForUpdate(Dialect d) { return d == Dialect::kSqlite ? "" : " FOR UPDATE"; }

// Run first in a migration's transaction: replicas that start together migrate one at a time
// (SQLite: BEGIN IMMEDIATE already serializes them; empty).
inline std::string SqlMigrationLock(Dialect d) {
  return d == Dialect::kSqlite ? "" : "SELECT pg_advisory_xact_lock(7382011)";
}

}  // namespace safetune::store
