// `safetune backup --db FILE --out FILE [--force]`: a consistent copy of a live database.
// `safetune restore --from BACKUP --db FILE [--force]`: put a backup back, server stopped.
// Both are server/store/backup.h; this file only parses flags and prints the summary.
#include <iostream>

#include "server/cli/args.h"
#include "server/cli/commands.h"
#include "server/store/backup.h"

namespace safetune::cli {

namespace {

int Report(const char* command, const store::BackupSummary& s, const std::string& what) {
  if (!s.IsUsable()) {
    std::cerr << "safetune " << command << ": " << s.BriefReport() << "\n";
    return 1;
  }
  std::cout << what << ": " << s.BriefReport() << "\n";
  return 0;
}

}  // namespace

int RunBackup(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = {
      {"db", "FILE", "./safetune.db", "the database to back up (a server may be running on it)"},
      {"out", "FILE", "", "the backup file to write (mode 0600)"},
      {"force", "", "", "replace FILE if it exists"}};
  store::BackupOptions options;
  CommandLine cl("backup",
                 "usage: safetune backup --out FILE [--db FILE] [--force]\n\n"
                 "Copies the database with SQLite's online backup API while the server keeps\n"
                 "serving: the copy holds every write acknowledged before the backup started. It\n"
                 "is checked with PRAGMA integrity_check before it is moved into place; an\n"
                 "existing FILE is never replaced without --force.\n\n",
                 kFlags);
  if (const std::optional<int> exit = cl.Parse(
          argv, {BindString("db", &options.source), BindString("out", &options.destination),
                 BindBool("force", &options.overwrite)}))
    return *exit;
  if (options.destination.empty()) return cl.UsageError("--out FILE is required");
  if (std::string why; !options.IsValid(&why)) return cl.UsageError(why);
  return Report("backup", store::BackupDatabase(options),
                "backup of " + options.source + " written to " + options.destination);
}

int RunRestore(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = {
      {"from", "BACKUP", "", "the backup file (from `safetune backup`)"},
      {"db", "FILE", "./safetune.db", "the database to create or replace (no server may use it)"},
      {"force", "", "", "replace FILE if it exists (its current content is lost)"}};
  store::RestoreOptions options;
  CommandLine cl("restore",
                 "usage: safetune restore --from BACKUP [--db FILE] [--force]\n\n"
                 "Stop the server first: restore refuses while any process has FILE open. The\n"
                 "backup must pass PRAGMA integrity_check and have a schema version this binary\n"
                 "knows (an older one is migrated when the server starts). The copy is written\n"
                 "beside FILE (mode 0600) and renamed over it, so FILE is always either the old\n"
                 "database or the restored one.\n\n",
                 kFlags);
  if (const std::optional<int> exit =
          cl.Parse(argv, {BindString("from", &options.backup), BindString("db", &options.target),
                          BindBool("force", &options.overwrite)}))
    return *exit;
  if (options.backup.empty()) return cl.UsageError("--from BACKUP is required");
  if (std::string why; !options.IsValid(&why)) return cl.UsageError(why);
  return Report("restore", store::RestoreDatabase(options),
                options.backup + " restored to " + options.target);
}

}  // namespace safetune::cli
