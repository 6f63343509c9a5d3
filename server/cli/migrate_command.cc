// `safetune migrate --db PATH`: apply the embedded migrations and exit.
#include <iostream>

#include "server/cli/args.h"
#include "server/cli/commands.h"
#include "server/store/migrations.h"

namespace safetune::cli {

int RunMigrate(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = {
      {"db", "PATH", "./safetune.db", "SQLite database file"}};
  std::string db_path;
  CommandLine cl("migrate", "usage: safetune migrate [--db PATH]\n\n", kFlags);
  if (const std::optional<int> exit = cl.Parse(argv, {BindString("db", &db_path)})) return *exit;
  try {
    store::Connection db = store::Connection::Open(db_path);
    const store::MigrationSummary summary = store::ApplyMigrations(db);
    (summary.IsUsable() ? std::cout : std::cerr) << summary.BriefReport() << "\n";
    return summary.IsUsable() ? 0 : 1;
  } catch (const store::StoreError& e) {
    std::cerr << "safetune migrate: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace safetune::cli
