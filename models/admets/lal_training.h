// Offline training of the LAL regressor (Konyushkova et al. 2017, LAL-independent) on synthetic
// rats only (algorithm.md §5): the six real rats are the held-out test and are never seen here.
//
// The recipe: simulate many learning states, and for each measure what labelling a candidate
// really does to the error.
//   1. A state: draw a synthetic rat, observe the safe seeds, then take k ~ U{0..max_random_steps}
//      uniformly random steps inside the safe set (random safe sampling), refitting the GP after
//      each observation exactly like the replay (AdmetsSurrogate's MAP refit, SAFE-OPT priors).
//   2. For up to `candidates` distinct allowed points of that state: the features of
//      engine/policy/lal.h, and the target = e_before − e_after, averaged over `draws` simulated
//      observations of the rat at the candidate, where e_after comes from refitting the GP with the
//      observation added and e is the replay's error |â* − a*| / range (engine/eval/metrics.h).
//   3. A random forest (dlib) regresses the targets on the features.
// Deterministic for a given seed whatever the worker count (state s draws from its own stream).
//
//   LalTrainingReport report;
//   std::optional<policy::LalRegressor> forest = TrainLalRegressor(LalTrainingOptions{}, {},
//   &report); write(forest->Serialize());
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "engine/policy/lal.h"
#include "models/admets/admets_replay.h"
#include "models/admets/synthetic_rat.h"

namespace safetune::admets {

struct LalTrainingOptions {
  int states = 5000;          // simulated learning states, >= 1
  int candidates = 8;         // candidates evaluated per state, >= 1
  int draws = 2;              // simulated observations averaged per candidate, >= 1
  int max_random_steps = 15;  // random safe steps after the seeds: k ~ U{0..max_random_steps}
  std::uint64_t seed = 0;
  int workers = 2;  // threads generating states, in [1, 64]
  // The protocol the policy will be used under: space, limits, seed amplitudes, GP refit.
  ReplayOptions protocol;
  SyntheticRatOptions rats;
  // 100 trees, >= 200 samples per leaf: the committed artifact (906 KB;
  // docs/decisions/baselines.md).
  policy::LalRegressor::TrainOptions forest = {.num_trees = 100, .min_samples_per_leaf = 200};
  bool IsValid(std::string* why) const;
};

struct LalTrainingData {
  Eigen::MatrixXd x;    // samples × kLalFeatureCount
  Eigen::VectorXd y;    // error reductions (fractions of the amplitude range)
  int states_used = 0;  // states with at least one candidate
};

struct LalTrainingReport {
  std::string message;  // empty on success
  LalTrainingData data;
  policy::LalRegressor::TrainSummary forest;
  double generation_seconds = 0.0;  // wall clock of steps 1-2
  double training_seconds = 0.0;    // wall clock of step 3
  bool ok = false;
};

// Progress of the state generation: (states done, states total); called from the calling thread.
using LalProgress = std::function<void(int, int)>;

// Steps 1-2. Precondition: options.IsValid().
LalTrainingData GenerateLalTrainingData(const LalTrainingOptions& options,
                                        const LalProgress& progress);

// Steps 1-3; the regressor's metadata records the options, sizes, timings and OOB error.
// nullopt (report->message) when the options are invalid or the forest cannot be trained.
std::optional<policy::LalRegressor> TrainLalRegressor(const LalTrainingOptions& options,
                                                      const LalProgress& progress,
                                                      LalTrainingReport* report);

}  // namespace safetune::admets
