// The `safetune` command line: a table of subcommands, each implemented in its own file under
// server/cli/ as `int RunXxx(const std::vector<std::string>& args)` (args after the command path).
// A command returns the process exit code: 0 success, 1 failure while running, 2 bad usage.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace safetune::cli {

using CommandFn = int (*)(const std::vector<std::string>& args);

struct Command {
  std::vector<std::string_view> path;  // e.g. {"token", "create"}
  std::string_view summary;
  CommandFn run;
};

const std::vector<Command>& AllCommands();

// Where the shipped trained models live: $SAFETUNE_MODELS_DIR when set, else the directory compiled
// in (the source tree's models/, or the image's copy). Commands take --models to override it.
std::filesystem::path DefaultModelsDir();

// Dispatches argv to the longest matching command path; handles --help and --version.
int RunCli(int argc, char** argv);

// ---- commands (one file each) ----
int RunServe(const std::vector<std::string>& args);             // serve_command.cc
int RunMigrate(const std::vector<std::string>& args);           // migrate_command.cc
int RunToken(const std::vector<std::string>& args);             // token_command.cc (usage)
int RunTokenCreate(const std::vector<std::string>& args);       // token_command.cc
int RunBackup(const std::vector<std::string>& args);            // backup_command.cc
int RunRestore(const std::vector<std::string>& args);           // backup_command.cc
int RunTokenList(const std::vector<std::string>& args);         // token_command.cc
int RunTokenRevoke(const std::vector<std::string>& args);       // token_command.cc
int RunReplay(const std::vector<std::string>& args);            // replay_command.cc
int RunSimAircraftTrim(const std::vector<std::string>& args);   // sim_aircraft_command.cc
int RunSimAircraftModes(const std::vector<std::string>& args);  // sim_aircraft_command.cc
int RunSimAircraftRun(const std::vector<std::string>& args);    // sim_aircraft_command.cc
int RunSimAircraftFly(const std::vector<std::string>& args);    // sim_fly_command.cc
int RunSimAdmetsFly(const std::vector<std::string>& args);      // sim_fly_command.cc
int RunBenchMilp(const std::vector<std::string>& args);         // bench_milp_command.cc
int RunTrainLal(const std::vector<std::string>& args);          // train_lal_command.cc
int RunTrain(const std::vector<std::string>& args);             // train_command.cc
int RunBenchAdmets(const std::vector<std::string>& args);       // bench_admets_command.cc
int RunBenchAircraft(const std::vector<std::string>& args);     // bench_aircraft_command.cc

}  // namespace safetune::cli
