// `safetune bench milp [--json] [--solves N --solves-large N --samples N --time-limit S
// --seed S --case NAME[,NAME]]`: the MILP policy benchmark (engine/milp/milp_bench.h).
// Thin: parses flags, calls RunMilpBenchmark, prints its JSON object {"cases": [...]} (or one
// line per case without --json).

#include <iostream>
#include <sstream>

#include "engine/milp/milp_bench.h"
#include "server/cli/args.h"
#include "server/cli/commands.h"

namespace safetune::cli {

int RunBenchMilp(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = {
      {"solves", "N", "30", "networks per small case (1-D grid, 4-D 2x32)"},
      {"solves-large", "N", "6", "networks per large case (8-D 2x32, 4-D 2x64)"},
      {"samples", "N", "20000", "random feasible actions for the sampling bound"},
      {"time-limit", "SECONDS", "30", "wall-clock limit per MILP solve"},
      {"seed", "S", "1", "base seed of the random networks"},
      {"case", "NAMES", "",
       "comma-separated subset of grid_1d_2x32, box_4d_2x32, seq_8d_2x32, box_4d_2x64"},
      {"json", "", "", "print the JSON object (default: one line per case)"}};
  std::string why;
  std::optional<ParsedArgs> args = ParsedArgs::Parse(argv, kFlags, &why);
  if (!args) {
    std::cerr << "safetune bench milp: " << why << "\n";
    return 2;
  }
  if (args->help_requested()) {
    std::cout << "usage: safetune bench milp [FLAGS]\n\n" << FlagHelp(kFlags);
    return 0;
  }
  MilpBenchOptions o;
  const std::optional<long long> solves = args->GetInt("solves", &why);
  const std::optional<long long> large = solves ? args->GetInt("solves-large", &why) : std::nullopt;
  const std::optional<long long> samples = large ? args->GetInt("samples", &why) : std::nullopt;
  const std::optional<double> limit = samples ? args->GetDouble("time-limit", &why) : std::nullopt;
  const std::optional<long long> seed = limit ? args->GetInt("seed", &why) : std::nullopt;
  if (!seed) {
    std::cerr << "safetune bench milp: " << why << "\n";
    return 2;
  }
  o.solves_small = static_cast<int>(*solves);
  o.solves_large = static_cast<int>(*large);
  o.samples = static_cast<int>(*samples);
  o.time_limit_seconds = *limit;
  o.seed = static_cast<std::uint64_t>(*seed);
  std::stringstream cases(args->Get("case"));
  for (std::string c; std::getline(cases, c, ',');)
    if (!c.empty()) o.only.push_back(c);
  if (!o.IsValid(&why)) {
    std::cerr << "safetune bench milp: " << why << "\n";
    return 2;
  }
  // The allocator is tuned for Clp once, in main.cc (ConfigureAllocatorForSolvers).
  const nlohmann::json result = RunMilpBenchmark(o);
  if (args->Has("json")) {
    std::cout << result.dump() << "\n";
    return 0;
  }
  for (const nlohmann::json& c : result["cases"]) {
    std::cout << c["name"].get<std::string>() << ": " << c["solves"] << " solves, median "
              << c["median_ms"] << " ms, p95 " << c["p95_ms"] << " ms, optimal "
              << c["optimal_rate"] << ", agree " << c["agree_rate"] << "\n";
  }
  return 0;
}

}  // namespace safetune::cli
