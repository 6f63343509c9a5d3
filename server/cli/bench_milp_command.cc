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
  MilpBenchOptions o;
  std::string cases;
  bool json = false;
  CommandLine cl("bench milp", "usage: safetune bench milp [FLAGS]\n\n", kFlags);
  if (const std::optional<int> exit = cl.Parse(
          argv, {BindInt("solves", &o.solves_small), BindInt("solves-large", &o.solves_large),
                 BindInt("samples", &o.samples), BindDouble("time-limit", &o.time_limit_seconds),
                 BindInt("seed", &o.seed), BindString("case", &cases), BindBool("json", &json)}))
    return *exit;
  std::stringstream list(cases);
  for (std::string c; std::getline(list, c, ',');)
    if (!c.empty()) o.only.push_back(c);
  if (std::string why; !o.IsValid(&why)) return cl.UsageError(why);
  // The allocator is tuned for Clp once, in main.cc (ConfigureAllocatorForSolvers).
  const nlohmann::json result = RunMilpBenchmark(o);
  if (json) {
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
