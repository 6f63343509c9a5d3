#include "models/admets/metabo_prior.h"

#include <cassert>
#include <cmath>
#include <random>
#include <vector>

#include "models/admets/admets_surrogate.h"

namespace safetune::admets {

bool AdmetsMetaBoPriorOptions::IsValid(std::string* why) const {
  if (!rats.IsValid(why)) {
    *why = "rats: " + *why;
    return false;
  }
  if (!(std::isfinite(space.min) && std::isfinite(space.max) && space.max > space.min &&
        space.step > 0.0 && (space.max - space.min) / space.step <= 2000.0)) {
    *why = "space must have finite min < max and at most 2001 grid points";
    return false;
  }
  const int g = static_cast<int>(GridOf(space).size());
  if (num_tasks < policy::MetaBoPrior::MinTasks(g) || num_tasks > 1000000) {
    *why = "num_tasks must be in [" + std::to_string(policy::MetaBoPrior::MinTasks(g)) +
           ", 1000000] for this grid";
    return false;
  }
  if (replicates < 2 || replicates > 100) {
    *why = "replicates must be in [2, 100]";
    return false;
  }
  if (!(noise_floor > 0.0 && std::isfinite(noise_floor))) {
    *why = "noise_floor must be finite and > 0";
    return false;
  }
  return true;
}

policy::MetaBoPrior EstimateAdmetsMetaBoPrior(const AdmetsMetaBoPriorOptions& options) {
  std::string why;
  assert(options.IsValid(&why));
  (void)why;
  const Eigen::VectorXd grid = GridOf(options.space);
  const Eigen::Index g = grid.size();
  std::vector<Eigen::MatrixXd> sweeps(static_cast<std::size_t>(options.replicates),
                                      Eigen::MatrixXd(options.num_tasks, g));
  std::mt19937_64 rng(options.seed);
  for (int i = 0; i < options.num_tasks; ++i) {
    const SyntheticRat rat = SampleSyntheticRat(options.rats, rng);
    for (Eigen::MatrixXd& s : sweeps) {
      for (Eigen::Index k = 0; k < g; ++k) s(i, k) = rat.Observe(grid(k), rng);
    }
  }
  policy::MetaBoPrior prior = policy::EstimateMetaBoPrior(grid, sweeps, options.noise_floor);
  prior.provenance = {
      {"source", "synthetic_rat family (algorithm.md §5); never the six real rats"},
      {"num_tasks", options.num_tasks},
      {"replicates", options.replicates},
      {"seed", options.seed},
      {"space",
       {{"min", options.space.min}, {"max", options.space.max}, {"step", options.space.step}}},
      {"noise_std", options.rats.noise_std},
      {"noise_floor", options.noise_floor}};
  return prior;
}

}  // namespace safetune::admets
