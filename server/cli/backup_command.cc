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
  std::string why;
  std::optional<ParsedArgs> args = ParsedArgs::Parse(argv, kFlags, &why);
  if (!args) {
    std::cerr << "safetune backup: " << why << "\n";
    return 2;
  }
  if (args->help_requested()) {
    std::cout << "usage: safetune backup --out FILE [--db FILE] [--force]\n\n"
                 "Copies the database with SQLite's online backup API while the server keeps\n"
                 "serving: the copy holds every write acknowledged before the backup started. It\n"
                 "is checked with PRAGMA integrity_check before it is moved into place; an\n"
                 "existing FILE is never replaced without --force.\n\n"
              << FlagHelp(kFlags);
    return 0;
  }
  store::BackupOptions options;
  options.source = args->Get("db");
  options.destination = args->Get("out");
  options.overwrite = args->Has("force");
  if (options.destination.empty()) {
    std::cerr << "safetune backup: --out FILE is required\n";
    return 2;
  }
  if (!options.IsValid(&why)) {
    std::cerr << "safetune backup: " << why << "\n";
    return 2;
  }
  return Report("backup", store::BackupDatabase(options),
                "backup of " + options.source + " written to " + options.destination);
}

int RunRestore(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = {
      {"from", "BACKUP", "", "the backup file (from `safetune backup`)"},
      {"db", "FILE", "./safetune.db", "the database to create or replace (no server may use it)"},
      {"force", "", "", "replace FILE if it exists (its current content is lost)"}};
  std::string why;
  std::optional<ParsedArgs> args = ParsedArgs::Parse(argv, kFlags, &why);
  if (!args) {
    std::cerr << "safetune restore: " << why << "\n";
    return 2;
  }
  if (args->help_requested()) {
    std::cout << "usage: safetune restore --from BACKUP [--db FILE] [--force]\n\n"
                 "Stop the server first: restore refuses while any process has FILE open. The\n"
                 "backup must pass PRAGMA integrity_check and have a schema version this binary\n"
                 "knows (an older one is migrated when the server starts). The copy is written\n"
                 "beside FILE (mode 0600) and renamed over it, so FILE is always either the old\n"
                 "database or the restored one.\n\n"
              << FlagHelp(kFlags);
    return 0;
  }
  store::RestoreOptions options;
  options.backup = args->Get("from");
  options.target = args->Get("db");
  options.overwrite = args->Has("force");
  if (options.backup.empty()) {
    std::cerr << "safetune restore: --from BACKUP is required\n";
    return 2;
  }
  if (!options.IsValid(&why)) {
    std::cerr << "safetune restore: " << why << "\n";
    return 2;
  }
  return Report("restore", store::RestoreDatabase(options),
                options.backup + " restored to " + options.target);
}

}  // namespace safetune::cli
