// Online backup and offline restore of the service's SQLite file (`safetune backup`,
// `safetune restore`).
//
// BackupDatabase copies a live database with SQLite's online backup API in one step, that is
// inside one read transaction: the copy is the database as of one commit, every write
// acknowledged before the backup began is in it, and under WAL the server keeps writing
// meanwhile (a plain `cp` of the file can miss what is still in the -wal file, or tear a page).
// The copy goes to a temporary file (mode 0600) beside the destination, is switched to a
// self-contained rollback-journal file, passes `PRAGMA integrity_check`, and is then renamed
// into place; without `overwrite` an existing destination is never replaced.
//
// RestoreDatabase is the way back, with the server stopped. It verifies the backup (integrity,
// a schema version this binary can migrate), copies it to a temporary file (0600, WAL) beside the
// target, takes the target's exclusive lock (refused when any other connection has it open,
// e.g. a running server), folds and deletes the target's WAL so that no stale frame can be
// replayed onto the restored file, and renames the copy over the target. A crash at any point
// leaves either the old database or the restored one. A target that is no database at all
// (SQLITE_NOTADB: the usual reason to restore) cannot be locked; it is replaced with its side
// files.
//
//   BackupSummary s = BackupDatabase({.source = "safetune.db", .destination = "b.db"});
//   if (!s.IsUsable()) { fatal(s.message); }
//
// Both return a summary and never throw.
#pragma once

#include <cstdint>
#include <string>

namespace safetune::store {

// Append only.
enum class BackupStatus {
  kOk,
  kInvalidOptions,  // see the message
  kExists,          // the destination (restore: target) exists and overwrite is false
  kNotFound,        // the source (restore: backup) does not exist
  kNotSafetune,     // schema version 0: not a database this service created
  kNewerSchema,     // written by a newer safetune; this binary cannot migrate it
  kDamaged,         // PRAGMA integrity_check failed
  kInUse,           // restore: another connection has the target open (stop the server)
  kFailed,          // I/O or SQLite error; see the message
};
const char* ToString(BackupStatus status);

struct BackupSummary {
  BackupStatus status = BackupStatus::kFailed;
  std::string message;
  int schema_version = 0;
  std::int64_t pages = 0;
  std::int64_t bytes = 0;
  double seconds = 0.0;
  bool IsUsable() const { return status == BackupStatus::kOk; }
  std::string BriefReport() const;
};

struct BackupOptions {
  std::string source;       // the database (it may be in use by a server)
  std::string destination;  // the backup file to create
  bool overwrite = false;   // replace an existing destination
  int busy_timeout_ms = 5000;
  bool IsValid(std::string* why) const;
};

struct RestoreOptions {
  std::string backup;      // a file written by BackupDatabase (or any safetune database)
  std::string target;      // the database to create or replace; no process may have it open
  bool overwrite = false;  // replace an existing target (its content is lost)
  bool IsValid(std::string* why) const;
};

BackupSummary BackupDatabase(const BackupOptions& options);
BackupSummary RestoreDatabase(const RestoreOptions& options);

// Checks a database file without changing it: integrity_check, and a schema version in
// [1, newest_version]. kOk, kNotFound, kNotSafetune, kNewerSchema, kDamaged or kFailed.
BackupSummary VerifyDatabaseFile(const std::string& path, int newest_version);

}  // namespace safetune::store
