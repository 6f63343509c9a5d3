// `safetune train lal --model-type admets --out models/admets/lal_forest.dat [--seed S --states N
// --candidates C --draws D --trees T --min-leaf L --workers W]`: trains the LAL baseline's random
// forest on synthetic rats (models/admets/lal_training.h) and writes the artifact. Progress with
// an ETA on stderr; a one-line summary on stdout.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "engine/common/seconds.h"
#include "engine/common/write_file_atomically.h"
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
  admets::LalTrainingOptions options;
  std::string model_type;
  std::filesystem::path out;
  constexpr IntRange kCount = {.min = 1, .max = 100000000};
  CommandLine cl("train lal",
                 "usage: safetune train lal --model-type admets --out FILE [FLAGS]\n\n", kFlags);
  if (const std::optional<int> exit =
          cl.Parse(argv, {BindString("model-type", &model_type), BindPath("out", &out),
                          BindInt("seed", &options.seed, {.min = 0, .max = 100000000}),
                          BindInt("states", &options.states, kCount),
                          BindInt("candidates", &options.candidates, kCount),
                          BindInt("draws", &options.draws, kCount),
                          BindInt("trees", &options.forest.num_trees, kCount),
                          BindInt("min-leaf", &options.forest.min_samples_per_leaf, kCount),
                          BindInt("workers", &options.workers, kCount)}))
    return *exit;
  if (model_type != "admets") {
    return cl.UsageError("unknown --model-type '" + model_type + "' (supported: admets)");
  }
  if (out.empty()) return cl.UsageError("--out is required");
  options.forest.seed = options.seed;
  if (std::string why; !options.IsValid(&why)) return cl.UsageError(why);
  const auto start = std::chrono::steady_clock::now();
  auto progress = [&](int done, int total) {
    const double elapsed = Seconds(start);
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
  if (!forest) return cl.Failure(report.message);
  const std::string bytes = forest->Serialize();
  std::string why;
  if (!WriteFileAtomically(out, bytes, &why)) return cl.Failure(why);
  std::cout << "wrote " << out.string() << " (" << bytes.size()
            << " bytes): " << report.data.y.size() << " samples from " << report.data.states_used
            << " states, " << forest->num_trees() << " trees, " << forest->num_nodes()
            << " nodes, OOB MSE " << report.forest.oob_mse << " (R^2 " << report.forest.oob_r2
            << "), generation " << report.generation_seconds << " s, forest "
            << report.training_seconds << " s\n";
  return 0;
}

}  // namespace safetune::cli
