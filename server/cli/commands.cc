#include "server/cli/commands.h"

#include <cstdlib>
#include <iostream>

namespace safetune::cli {

const std::vector<Command>& AllCommands() {
  static const std::vector<Command> kCommands = {
      {{"serve"}, "run the HTTP service", &RunServe},
      {{"migrate"}, "apply the database migrations and exit", &RunMigrate},
      {{"token"}, "manage bearer tokens: create, list, revoke", &RunToken},
      {{"token", "create"}, "create a principal's bearer token (printed once)", &RunTokenCreate},
      {{"backup"},
       "a consistent, verified copy of the database (the server may be running)",
       &RunBackup},
      {{"restore"}, "put a backup back in place (the server must be stopped)", &RunRestore},
      {{"token", "list"},
       "list the tokens: scope, expiry, last use (never a secret)",
       &RunTokenList},
      {{"token", "revoke"}, "revoke a token at once", &RunTokenRevoke},
      {{"replay"}, "replay a policy on a dataset subject's simulated twin", &RunReplay},
      {{"sim", "aircraft", "trim"},
       "GTM T2 level-flight trim (optionally damaged)",
       &RunSimAircraftTrim},
      {{"sim", "aircraft", "modes"}, "GTM T2 linear modes at a trim", &RunSimAircraftModes},
      {{"sim", "aircraft", "run"},
       "GTM T2 open-loop time history after damage",
       &RunSimAircraftRun},
      {{"sim", "aircraft", "fly"},
       "fly a damaged GTM T2 against a running service over HTTP (ask, apply, tell)",
       &RunSimAircraftFly},
      {{"sim", "admets", "fly"},
       "stimulate a rat twin against a running service over HTTP (ask, apply, tell)",
       &RunSimAdmetsFly},
      {{"bench", "milp"},
       "MILP policy benchmark (solve times, agreement with brute force)",
       &RunBenchMilp},
      {{"train"},
       "meta-train an acquisition network (DQN; admets: synthetic rats, aircraft: damaged GTM)",
       &RunTrain},
      {{"train", "lal"}, "train the LAL baseline's random forest on synthetic rats", &RunTrainLal},
      {{"bench", "admets"},
       "the paper's ADMETS evaluation: every policy on every rat twin, SVG figures",
       &RunBenchAdmets},
      {{"bench", "aircraft"},
       "the paper's aircraft evaluation: every rule on the damaged GTM",
       &RunBenchAircraft},
  };
  return kCommands;
}

std::filesystem::path DefaultModelsDir() {
  if (const char* env = std::getenv("SAFETUNE_MODELS_DIR"); env != nullptr && *env != '\0') {
    return env;
  }
  return SAFETUNE_MODELS_DIR;
}

namespace {

void PrintUsage(std::ostream& os) {
  os << "safetune " << SAFETUNE_VERSION
     << " - probabilistically-safe meta-active learning as a REST service\n\n"
        "usage: safetune COMMAND [FLAGS]   (safetune COMMAND --help for its flags)\n\ncommands:\n";
  for (const Command& c : AllCommands()) {
    std::string name;
    for (std::string_view p : c.path) {
      if (!name.empty()) name += ' ';
      name += p;
    }
    if (name.size() < 24) name.resize(24, ' ');
    os << "  " << name << " " << c.summary << "\n";
  }
  os << "\n  --help                   this text\n  --version                the version\n";
}

}  // namespace

int RunCli(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty() || args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
    PrintUsage(args.empty() ? std::cerr : std::cout);
    return args.empty() ? 2 : 0;
  }
  if (args[0] == "--version") {
    std::cout << "safetune " << SAFETUNE_VERSION << "\n";
    return 0;
  }
  const Command* best = nullptr;
  for (const Command& c : AllCommands()) {
    if (c.path.size() > args.size()) continue;
    bool match = true;
    for (std::size_t i = 0; i < c.path.size(); ++i) match = match && args[i] == c.path[i];
    if (match && (best == nullptr || c.path.size() > best->path.size())) best = &c;
  }
  if (best == nullptr) {
    std::cerr << "safetune: unknown command '" << args[0] << "'\n\n";
    PrintUsage(std::cerr);
    return 2;
  }
  return best->run(std::vector<std::string>(args.begin() + best->path.size(), args.end()));
}

}  // namespace safetune::cli
