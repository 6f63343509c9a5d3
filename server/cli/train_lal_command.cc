// `safetune train lal --model-type admets --out models/admets/lal_forest.dat [--seed S --states N
// --candidates C --draws D --trees T --min-leaf L --workers W]`: trains the LAL baseline's random
// forest on synthetic rats (models/admets/lal_training.h) and writes the artifact. Progress with
// an ETA on stderr; a one-line summary on stdout.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "models/admets/lal_training.h"
#include "server/cli/args.h"
#include "server/cli/commands.h"

namespace safetune::cli {

int RunTrainLal(const std::vector<std::string>& argv) {
  const admets::LalTrainingOptions defaults;
  static const std::vector<FlagSpec> kFlags = {
      {"model-type", "NAME", "admets", "model type (only admets has a LAL baseline)"},
      {"out", "FILE", "", "where to write the forest (e.g. models/admets/lal_forest.dat)"},
      {"seed", "S", "0", "seed of the simulated states"},
      {"states", "N", std::to_string(defaults.states), "simulated learning states"},
      {"candidates", "C", std::to_string(defaults.candidates), "candidates evaluated per state"},
      {"draws", "D", std::to_string(defaults.draws), "simulated observations per candidate"},
      {"trees", "T", std::to_string(defaults.forest.num_trees), "trees in the forest"},
      {"min-leaf", "L", std::to_string(defaults.forest.min_samples_per_leaf),
       "minimum samples per leaf (the forest's depth control)"},
      {"workers", "W", "2", "threads generating states (the forest uses every core)"}};
  std::string why;
  std::optional<ParsedArgs> args = ParsedArgs::Parse(argv, kFlags, &why);
  if (!args) {
    std::cerr << "safetune train lal: " << why << "\n";
    return 2;
  }
  if (args->help_requested()) {
    std::cout << "usage: safetune train lal --model-type admets --out FILE [FLAGS]\n\n"
              << FlagHelp(kFlags);
    return 0;
  }
  if (args->Get("model-type") != "admets") {
    std::cerr << "safetune train lal: unknown --model-type '" << args->Get("model-type")
              << "' (supported: admets)\n";
    return 2;
  }
  if (!args->Has("out")) {
    std::cerr << "safetune train lal: --out is required\n";
    return 2;
  }
  admets::LalTrainingOptions options;
  struct IntFlag {
    const char* name;
    long long lo;
  };
  long long values[7];
  const IntFlag ints[7] = {{"seed", 0},  {"states", 1},   {"candidates", 1}, {"draws", 1},
                           {"trees", 1}, {"min-leaf", 1}, {"workers", 1}};
  for (int i = 0; i < 7; ++i) {
    const std::optional<long long> v = args->GetInt(ints[i].name, &why);
    if (!v || *v < ints[i].lo || *v > 100000000) {
      std::cerr << "safetune train lal: --" << ints[i].name
                << " must be an integer >= " << ints[i].lo << (v ? "" : " (" + why + ")") << "\n";
      return 2;
    }
    values[i] = *v;
  }
  options.seed = static_cast<std::uint64_t>(values[0]);
  options.states = static_cast<int>(values[1]);
  options.candidates = static_cast<int>(values[2]);
  options.draws = static_cast<int>(values[3]);
  options.forest.num_trees = static_cast<int>(values[4]);
  options.forest.min_samples_per_leaf = static_cast<int>(values[5]);
  options.workers = static_cast<int>(values[6]);
  options.forest.seed = options.seed;
  if (!options.IsValid(&why)) {
    std::cerr << "safetune train lal: " << why << "\n";
    return 2;
  }
  const auto start = std::chrono::steady_clock::now();
  auto progress = [&](int done, int total) {
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const double eta = done > 0 ? elapsed * (total - done) / done : 0.0;
    const int width = 30;
    const int filled = total > 0 ? width * done / total : width;
    std::fprintf(stderr, "\rstates [%-*s] %d/%d  %.0fs elapsed, ETA %.0fs   ", width,
                 std::string(static_cast<std::size_t>(filled), '#').c_str(), done, total, elapsed,
                 eta);
    std::fflush(stderr);
  };
  admets::LalTrainingReport report;
  std::optional<policy::LalRegressor> forest =
      admets::TrainLalRegressor(options, progress, &report);
  std::fprintf(stderr, "\n");
  if (!forest) {
    std::cerr << "safetune train lal: " << report.message << "\n";
    return 1;
  }
  const std::string bytes = forest->Serialize();
  const std::filesystem::path out = args->Get("out");
  const std::filesystem::path tmp = out.string() + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!f) {
      std::cerr << "safetune train lal: cannot write " << tmp << "\n";
      return 1;
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, out, ec);
  if (ec) {
    std::cerr << "safetune train lal: cannot move " << tmp << " to " << out << ": " << ec.message()
              << "\n";
    return 1;
  }
  std::cout << "wrote " << out.string() << " (" << bytes.size()
            << " bytes): " << report.data.y.size() << " samples from " << report.data.states_used
            << " states, " << forest->num_trees() << " trees, " << forest->num_nodes()
            << " nodes, OOB MSE " << report.forest.oob_mse << " (R^2 " << report.forest.oob_r2
            << "), generation " << report.generation_seconds << " s, forest "
            << report.training_seconds << " s\n";
  return 0;
}

}  // namespace safetune::cli
