// `safetune token create --db PATH --name NAME`: prints a new bearer token once.
#include <iostream>

#include "server/cli/args.h"
#include "server/cli/commands.h"
#include "server/cli/token_issuer.h"

namespace safetune::cli {

int RunTokenCreate(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = {
      {"db", "PATH", "./safetune.db", "SQLite database file"},
      {"name", "NAME", "", "the principal (created if new), e.g. a clinician or an integration"}};
  std::string why;
  std::optional<ParsedArgs> args = ParsedArgs::Parse(argv, kFlags, &why);
  if (!args) {
    std::cerr << "safetune token create: " << why << "\n";
    return 2;
  }
  if (args->help_requested()) {
    std::cout << "usage: safetune token create --name NAME [--db PATH]\n\n" << FlagHelp(kFlags);
    return 0;
  }
  const std::string name = args->Get("name");
  if (name.empty() || name.size() > 128) {
    std::cerr << "safetune token create: --name is required (1 to 128 characters)\n";
    return 2;
  }
  store::Database::Options options;
  options.path = args->Get("db");
  options.connections = 1;
  std::unique_ptr<store::Database> db = store::Database::Open(options, &why);
  if (!db) {
    std::cerr << "safetune token create: " << why << "\n";
    return 1;
  }
  std::optional<std::string> token = IssueToken(*db, name, &why);
  if (!token) {
    std::cerr << "safetune token create: " << why << "\n";
    return 1;
  }
  std::cout << *token << "\n";
  return 0;
}

}  // namespace safetune::cli
