// `safetune migrate --db PATH`: apply the embedded migrations and exit.
#include <iostream>

#include "server/cli/args.h"
#include "server/cli/commands.h"
#include "server/store/migrations.h"

namespace safetune::cli {

int RunMigrate(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = {
      {"db", "PATH", "./safetune.db", "SQLite database file"}};
  std::string why;
  std::optional<ParsedArgs> args = ParsedArgs::Parse(argv, kFlags, &why);
  if (!args) {
    std::cerr << "safetune migrate: " << why << "\n";
    return 2;
  }
  if (args->help_requested()) {
    std::cout << "usage: safetune migrate [--db PATH]\n\n" << FlagHelp(kFlags);
    return 0;
  }
  try {
    store::Connection db = store::Connection::Open(args->Get("db"));
    const store::MigrationSummary summary = store::ApplyMigrations(db);
    (summary.IsUsable() ? std::cout : std::cerr) << summary.BriefReport() << "\n";
    return summary.IsUsable() ? 0 : 1;
  } catch (const store::StoreError& e) {
    std::cerr << "safetune migrate: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace safetune::cli
