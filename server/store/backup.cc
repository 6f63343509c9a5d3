#include "server/store/backup.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <optional>
#include <random>
#include <system_error>

#include <sqlite3.h>

#include "server/store/migrations.h"
#include "server/store/sql.h"

namespace safetune::store {

namespace fs = std::filesystem;

namespace {

BackupSummary Fail(BackupStatus status, std::string message) {
  BackupSummary s;
  s.status = status;
  s.message = std::move(message);
  return s;
}

bool IsRegularFile(const std::string& path) {
  std::error_code ec;
  return fs::is_regular_file(path, ec);
}

bool Exists(const std::string& path) {
  std::error_code ec;
  return fs::exists(fs::symlink_status(path, ec));
}

// A non-empty WAL beside a database file that is about to be created or replaced would be
// replayed onto the new file by the next opener.
bool HasNonEmptyWal(const std::string& db_path) {
  std::error_code ec;
  const auto size = fs::file_size(db_path + "-wal", ec);
  return !ec && size > 0;
}

// "DIR/.NAME.tmp-PID-RANDOM": beside `path`, so the final rename stays on one file system.
std::string TempPathBeside(const std::string& path, const char* what) {
  const fs::path p(path);
  std::random_device rd;
  const std::string name = "." + p.filename().string() + "." + what + "-" +
                           std::to_string(::getpid()) + "-" + std::to_string(rd() % 1000000);
  return (p.parent_path() / name).string();
}

// Removes a temporary database and its side files unless released.
class TempDatabase {
 public:
  explicit TempDatabase(std::string path) : path_(std::move(path)) {}
  ~TempDatabase() {
    if (path_.empty()) return;
    for (const char* suffix : {"", "-wal", "-shm", "-journal"}) ::unlink((path_ + suffix).c_str());
  }
  TempDatabase(const TempDatabase&) = delete;
  TempDatabase& operator=(const TempDatabase&) = delete;
  const std::string& path() const { return path_; }
  void Release() { path_.clear(); }

 private:
  std::string path_;
};

// Copies every page of `from` into `to` in one backup step (one read transaction on `from`).
void CopyPages(Connection& from, Connection& to, std::int64_t* pages) {
  sqlite3_backup* b = sqlite3_backup_init(to.raw(), "main", from.raw(), "main");
  if (b == nullptr) {
    throw StoreError(sqlite3_extended_errcode(to.raw()),
                     std::string("backup: ") + sqlite3_errmsg(to.raw()));
  }
  const int rc = sqlite3_backup_step(b, -1);
  *pages = sqlite3_backup_pagecount(b);
  sqlite3_backup_finish(b);
  if (rc != SQLITE_DONE) {
    const int code =
        sqlite3_extended_errcode(to.raw()) != SQLITE_OK ? sqlite3_extended_errcode(to.raw()) : rc;
    throw StoreError(code, std::string("backup step: ") + sqlite3_errstr(rc));
  }
}

// A new, empty database at `path` (0600) in rollback-journal mode, ready to receive pages of any
// page size (a WAL database cannot change its page size).
Connection OpenEmptyDestination(const std::string& path) {
  Connection c = Connection::Open(path);
  c.Exec("PRAGMA journal_mode=DELETE");
  return c;
}

void SyncDirectoryOf(const std::string& path) {
  fs::path dir = fs::path(path).parent_path();
  if (dir.empty()) dir = ".";
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  (void)::fsync(fd);
  ::close(fd);
}

// Renames `from` to `to`; with `replace` false, fails with EEXIST instead of replacing `to`.
// Returns 0 or the errno.
int RenameInto(const std::string& from, const std::string& to, bool replace) {
  int rc = 0;
  if (replace) {
    rc = std::rename(from.c_str(), to.c_str());
  } else {
    rc = ::renameat2(AT_FDCWD, from.c_str(), AT_FDCWD, to.c_str(), RENAME_NOREPLACE);
    if (rc != 0 && (errno == EINVAL || errno == ENOSYS)) {
      // A file system without RENAME_NOREPLACE: link() refuses an existing name too.
      rc = ::link(from.c_str(), to.c_str());
      if (rc == 0) ::unlink(from.c_str());
    }
  }
  if (rc != 0) return errno;
  SyncDirectoryOf(to);
  return 0;
}

std::int64_t FileSize(const std::string& path) {
  std::error_code ec;
  const auto n = fs::file_size(path, ec);
  return ec ? 0 : static_cast<std::int64_t>(n);
}

int NewestSchemaVersion() {
  const auto& m = EmbeddedMigrations();
  return m.empty() ? 0 : m.back().version;
}

}  // namespace

const char* ToString(BackupStatus status) {
  switch (status) {
    case BackupStatus::kOk: return "ok";
    case BackupStatus::kInvalidOptions: return "invalid_options";
    case BackupStatus::kExists: return "exists";
    case BackupStatus::kNotFound: return "not_found";
    case BackupStatus::kNotSafetune: return "not_safetune";
    case BackupStatus::kNewerSchema: return "newer_schema";
    case BackupStatus::kDamaged: return "damaged";
    case BackupStatus::kInUse: return "in_use";
    case BackupStatus::kFailed: return "failed";
  }
  return "unknown";
}

std::string BackupSummary::BriefReport() const {
  std::string s = ToString(status);
  if (status == BackupStatus::kOk) {
    s += ": " + std::to_string(pages) + " pages (" + std::to_string(bytes) + " bytes), schema " +
         std::to_string(schema_version) + ", integrity ok, in " +
         std::to_string(static_cast<int>(seconds * 1000.0)) + " ms";
  }
  if (!message.empty()) s += ": " + message;
  return s;
}

namespace {
constexpr const char* kPostgresBackup =
    "a PostgreSQL database is backed up with PostgreSQL's own tools, not safetune backup: "
    "pg_dump --format=custom (one consistent snapshot, taken while the replicas keep writing) "
    "and pg_restore; see docs/deploy.md";
}  // namespace

bool BackupOptions::IsValid(std::string* why) const {
  if (source.empty() || destination.empty()) {
    *why = "source and destination must be set";
    return false;
  }
  if (source == ":memory:" || destination == ":memory:") {
    *why = "an in-memory database cannot be backed up or written";
    return false;
  }
  if (IsPostgresUrl(source) || IsPostgresUrl(destination)) {
    *why = kPostgresBackup;
    return false;
  }
  if (busy_timeout_ms < 0) {
    *why = "busy_timeout_ms must be >= 0";
    return false;
  }
  return true;
}

bool RestoreOptions::IsValid(std::string* why) const {
  if (backup.empty() || target.empty()) {
    *why = "backup and target must be set";
    return false;
  }
  if (backup == ":memory:" || target == ":memory:") {
    *why = "an in-memory database cannot be restored";
    return false;
  }
  if (IsPostgresUrl(backup) || IsPostgresUrl(target)) {
    *why = kPostgresBackup;
    return false;
  }
  return true;
}

BackupSummary VerifyDatabaseFile(const std::string& path, int newest_version) {
  if (!IsRegularFile(path)) return Fail(BackupStatus::kNotFound, "'" + path + "' is not a file");
  try {
    Connection c = Connection::Open(path, {.read_only = true});
    BackupSummary s;
    s.schema_version = c.UserVersion();
    Statement check = c.Prepare("PRAGMA integrity_check");
    std::string result;
    while (check.Step()) result += (result.empty() ? "" : "; ") + check.Text(0);
    if (result != "ok") {
      return Fail(BackupStatus::kDamaged,
                  "integrity_check of '" + path + "' failed: " + result.substr(0, 500));
    }
    if (s.schema_version < 1) {
      return Fail(BackupStatus::kNotSafetune,
                  "'" + path + "' has schema version 0: not a safetune database");
    }
    if (s.schema_version > newest_version) {
      return Fail(BackupStatus::kNewerSchema,
                  "'" + path + "' has schema version " + std::to_string(s.schema_version) +
                      ", newer than this binary's " + std::to_string(newest_version) +
                      "; use a newer safetune");
    }
    Statement pages = c.Prepare("PRAGMA page_count");
    pages.Step();
    s.pages = pages.Int(0);
    s.bytes = FileSize(path);
    s.status = BackupStatus::kOk;
    return s;
  } catch (const StoreError& e) {
    return Fail(e.IsCorrupt() ? BackupStatus::kDamaged : BackupStatus::kFailed, e.what());
  }
}

BackupSummary BackupDatabase(const BackupOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  std::string why;
  if (!options.IsValid(&why)) return Fail(BackupStatus::kInvalidOptions, why);
  if (!IsRegularFile(options.source)) {
    return Fail(BackupStatus::kNotFound, "no database file at '" + options.source + "'");
  }
  if (Exists(options.destination)) {
    std::error_code ec;
    if (fs::equivalent(options.source, options.destination, ec)) {
      return Fail(BackupStatus::kInvalidOptions, "the destination is the source");
    }
    if (!options.overwrite) {
      return Fail(BackupStatus::kExists,
                  "'" + options.destination + "' exists (pass --force to replace it)");
    }
  }
  if (HasNonEmptyWal(options.destination)) {
    return Fail(BackupStatus::kInUse,
                "'" + options.destination + "-wal' exists: is the destination open somewhere?");
  }

  TempDatabase temp(TempPathBeside(options.destination, "backup"));
  BackupSummary s;
  try {
    // Read-write (never created) like any other client of the live file, so that when it is
    // the last connection its close removes the -wal and -shm it needed (a read-only connection
    // would leave them behind); nothing is written through it.
    Connection source = Connection::Open(
        options.source, {.busy_timeout_ms = options.busy_timeout_ms, .create = false});
    {
      Connection dest = OpenEmptyDestination(temp.path());
      CopyPages(source, dest, &s.pages);
      // The copy carries the source's WAL flag; a backup is one self-contained file.
      dest.Exec("PRAGMA journal_mode=DELETE");
    }
  } catch (const StoreError& e) {
    return Fail(BackupStatus::kFailed, std::string("copy failed: ") + e.what());
  }
  BackupSummary verified = VerifyDatabaseFile(temp.path(), NewestSchemaVersion());
  if (!verified.IsUsable()) {
    verified.message = "the copy did not verify: " + verified.message;
    return verified;
  }
  if (const int err = RenameInto(temp.path(), options.destination, options.overwrite); err != 0) {
    return Fail(err == EEXIST ? BackupStatus::kExists : BackupStatus::kFailed,
                "cannot move the copy to '" + options.destination + "': " + std::strerror(err));
  }
  temp.Release();
  verified.bytes = FileSize(options.destination);
  verified.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return verified;
}

BackupSummary RestoreDatabase(const RestoreOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  std::string why;
  if (!options.IsValid(&why)) return Fail(BackupStatus::kInvalidOptions, why);
  BackupSummary verified = VerifyDatabaseFile(options.backup, NewestSchemaVersion());
  if (!verified.IsUsable()) return verified;
  const bool target_exists = Exists(options.target);
  if (target_exists) {
    std::error_code ec;
    if (fs::equivalent(options.backup, options.target, ec)) {
      return Fail(BackupStatus::kInvalidOptions, "the backup is the target");
    }
    if (!options.overwrite) {
      return Fail(BackupStatus::kExists, "'" + options.target +
                                             "' exists (pass --force to replace it; its "
                                             "content is lost, so back it up first)");
    }
  } else if (HasNonEmptyWal(options.target)) {
    return Fail(BackupStatus::kInUse, "'" + options.target +
                                          "-wal' exists without its database: refusing to restore "
                                          "beside a stray WAL (move it away first)");
  }

  // 1. The copy, beside the target: pages, verified, then WAL mode like every service database
  // (the connection that switches it is the last one, so its close leaves no -wal or -shm).
  TempDatabase temp(TempPathBeside(options.target, "restore"));
  try {
    Connection backup = Connection::Open(options.backup, {.read_only = true});
    Connection dest = OpenEmptyDestination(temp.path());
    CopyPages(backup, dest, &verified.pages);
    dest.Exec("PRAGMA journal_mode=DELETE");
  } catch (const StoreError& e) {
    return Fail(BackupStatus::kFailed, std::string("copy failed: ") + e.what());
  }
  BackupSummary copy = VerifyDatabaseFile(temp.path(), NewestSchemaVersion());
  if (!copy.IsUsable()) {
    copy.message = "the restored copy did not verify: " + copy.message;
    return copy;
  }
  try {
    Connection::Open(temp.path(), {.create = false});  // switches to WAL
  } catch (const StoreError& e) {
    return Fail(BackupStatus::kFailed, std::string("cannot switch the copy to WAL: ") + e.what());
  }

  // 2. Exclusive use of the target while it is replaced.
  std::optional<Connection> target;
  if (target_exists) {
    try {
      target.emplace(Connection::Open(options.target, {.busy_timeout_ms = 0, .create = false}));
      target->Exec("PRAGMA locking_mode=EXCLUSIVE");
      target->Exec("BEGIN EXCLUSIVE");
      target->Exec("COMMIT");  // the lock stays: locking_mode=EXCLUSIVE
      // Fold the old WAL into the old file and delete it (leaving WAL mode, which only the one
      // connection may do), so no stale frame is left to be replayed onto the restored file.
      Statement mode = target->Prepare("PRAGMA journal_mode=DELETE");
      if (!mode.Step() || mode.Text(0) != "delete") {
        return Fail(BackupStatus::kInUse, "cannot fold the WAL of '" + options.target + "'");
      }
    } catch (const StoreError& e) {
      if (e.IsBusy()) {
        return Fail(BackupStatus::kInUse,
                    "'" + options.target +
                        "' is in use by another process (stop the server before restoring)");
      }
      if (!e.IsCorrupt()) {
        return Fail(BackupStatus::kFailed,
                    "cannot lock '" + options.target + "': " + std::string(e.what()));
      }
      // Not a database any more (the usual reason to restore): no server can be running on it,
      // and its side files belong to the damaged file, so they go.
      target.reset();
      ::unlink((options.target + "-wal").c_str());
      ::unlink((options.target + "-shm").c_str());
    }
  }

  // 3. The switch: one rename; then the old file's connection lets its lock go.
  if (const int err = RenameInto(temp.path(), options.target, target_exists); err != 0) {
    return Fail(err == EEXIST ? BackupStatus::kExists : BackupStatus::kFailed,
                "cannot move the restored copy to '" + options.target + "': " + std::strerror(err));
  }
  temp.Release();
  target.reset();
  copy.bytes = FileSize(options.target);
  copy.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return copy;
}

}  // namespace safetune::store
