#include "models/admets/lal_training.h"

#include <algorithm>
#include <atomic>
#include <cassert>
#include <chrono>
#include <cmath>
#include <random>
#include <thread>
#include <vector>

#include "engine/eval/metrics.h"
#include "models/admets/admets_surrogate.h"

namespace safetune::admets {

bool LalTrainingOptions::IsValid(std::string* why) const {
  if (states < 1 || states > 10000000) {
    *why = "states must be in [1, 10000000]";
    return false;
  }
  if (candidates < 1 || candidates > 10000) {
    *why = "candidates must be in [1, 10000]";
    return false;
  }
  if (draws < 1 || draws > 1000) {
    *why = "draws must be in [1, 1000]";
    return false;
  }
  if (max_random_steps < 0 || max_random_steps > 1000) {
    *why = "max_random_steps must be in [0, 1000]";
    return false;
  }
  if (workers < 1 || workers > 64) {
    *why = "workers must be in [1, 64]";
    return false;
  }
  if (!protocol.IsValid(why)) {
    *why = "protocol: " + *why;
    return false;
  }
  if (!rats.IsValid(why)) {
    *why = "rats: " + *why;
    return false;
  }
  if (!forest.IsValid(why)) {
    *why = "forest: " + *why;
    return false;
  }
  return true;
}

namespace {

double Uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

// A uniform index in [0, n) from 53 explicit bits (no implementation-defined distribution).
std::size_t UniformIndex(std::mt19937_64& rng, std::size_t n) {
  return std::min(n - 1, static_cast<std::size_t>(Uniform01(rng) * static_cast<double>(n)));
}

struct StateSamples {
  std::vector<Eigen::VectorXd> features;
  std::vector<double> targets;
};

class StateSimulator {
 public:
  explicit StateSimulator(const LalTrainingOptions& o)
      : o_(o),
        limits_(o.protocol.limits()),
        metric_limits_(o.protocol.metric_limits()),
        grid_(GridOf(o.protocol.space)) {
    grid_points_.resize(grid_.size(), 1);
    grid_points_.col(0) = grid_;
    lo_ = o.protocol.space.min;
    hi_ = o.protocol.space.max;
  }

  StateSamples Run(int state) const {
    StateSamples out;
    const std::uint64_t seed = eval::DeriveSeed(o_.seed, static_cast<std::uint64_t>(state));
    std::mt19937_64 rng(seed);
    const SyntheticRat rat = SampleSyntheticRat(o_.rats, rng);
    std::vector<double> truth(static_cast<std::size_t>(grid_.size()));
    std::vector<double> grid_std(truth.size());
    for (Eigen::Index g = 0; g < grid_.size(); ++g) {
      grid_std[static_cast<std::size_t>(g)] = grid_(g);
      truth[static_cast<std::size_t>(g)] =
          grid_(g) > limits_.hard_max + 1e-12 ? -2.0 : rat.MeanDs(grid_(g));
    }
    const int a_star_index = SafeOptimumIndex(grid_std, truth, limits_.threshold);
    if (a_star_index < 0) return out;
    const double a_star = grid_(a_star_index);

    AdmetsSurrogate::Options so = o_.protocol.surrogate;
    so.fit.seed = seed;
    AdmetsSurrogate surrogate(o_.protocol.space, so);
    policy::History history;
    for (double a : o_.protocol.seed_amplitudes) history.push_back({a, rat.Observe(a, rng)});
    if (!surrogate.Update(history, nullptr)) return out;
    const int k =
        static_cast<int>(UniformIndex(rng, static_cast<std::size_t>(o_.max_random_steps) + 1));
    for (int step = 0; step < k; ++step) {
      const policy::SafeSet safe = policy::ComputeSafeSet(surrogate.model(), limits_, history);
      if (safe.allowed.empty()) return out;
      const int g = safe.allowed[UniformIndex(rng, safe.allowed.size())];
      history.push_back({grid_(g), rat.Observe(grid_(g), rng)});
      if (!surrogate.Update(history, nullptr)) return out;
    }
    const policy::GridModel& model = surrogate.model();
    const policy::SafeSet safe = policy::ComputeSafeSet(model, limits_, history);
    if (safe.allowed.empty()) return out;
    const double e_before = Error(model, history, a_star);
    const Eigen::MatrixXd features = policy::LalCandidateFeatures(history, model, safe, limits_);

    // Up to `candidates` distinct allowed rows (a partial Fisher-Yates shuffle).
    std::vector<std::size_t> rows(safe.allowed.size());
    for (std::size_t i = 0; i < rows.size(); ++i) rows[i] = i;
    const std::size_t take = std::min(rows.size(), static_cast<std::size_t>(o_.candidates));
    for (std::size_t i = 0; i < take; ++i) {
      std::swap(rows[i], rows[i + UniformIndex(rng, rows.size() - i)]);
    }
    Eigen::MatrixXd x(static_cast<Eigen::Index>(history.size()) + 1, 1);
    Eigen::VectorXd y(x.rows());
    for (std::size_t i = 0; i < history.size(); ++i) {
      x(static_cast<Eigen::Index>(i), 0) = history[i].setting;
      y(static_cast<Eigen::Index>(i)) = history[i].outcome;
    }
    const Eigen::Index last = x.rows() - 1;
    for (std::size_t c = 0; c < take; ++c) {
      const std::size_t row = rows[c];
      const int g = safe.allowed[row];
      double reduction = 0.0;
      int used = 0;
      for (int d = 0; d < o_.draws; ++d) {
        x(last, 0) = grid_(g);
        y(last) = rat.Observe(grid_(g), rng);
        // What AdmetsSurrogate::Update does with a new history: SetData, then the MAP refit,
        // warm-started from the state's fit.
        gp::GaussianProcess hypothetical = surrogate.gp();
        if (!hypothetical.SetData(x, y).IsUsable()) continue;
        if (so.refit_hyperparameters) hypothetical.Fit(so.fit);
        const policy::GridModel after =
            policy::MakeGridModel(hypothetical, hypothetical.Predict(grid_points_), grid_, grid_);
        policy::History extended = history;
        extended.push_back({grid_(g), y(last)});
        reduction += e_before - Error(after, extended, a_star);
        ++used;
      }
      if (used == 0) continue;
      out.features.push_back(features.row(static_cast<Eigen::Index>(row)).transpose());
      out.targets.push_back(reduction / used);
    }
    return out;
  }

 private:
  // The replay's error of the model's estimate (metrics.h; a_min when the safe set is empty), on
  // the replay's metric safe set (ReplayOptions::metric_limits).
  double Error(const policy::GridModel& model, const policy::History& history,
               double a_star) const {
    const policy::SafeSet safe = policy::ComputeSafeSet(model, metric_limits_, history);
    int e = eval::ModelSafeOptimumIndex(model, safe);
    if (e < 0) e = 0;
    return eval::NormalizedError(grid_(e), a_star, lo_, hi_);
  }

  const LalTrainingOptions& o_;
  policy::SafetyLimits limits_;         // the decisions' (candidates, features)
  policy::SafetyLimits metric_limits_;  // the error metric's
  Eigen::VectorXd grid_;
  Eigen::MatrixXd grid_points_;
  double lo_ = 0.0, hi_ = 1.0;
};

}  // namespace

LalTrainingData GenerateLalTrainingData(const LalTrainingOptions& options,
                                        const LalProgress& progress) {
  std::string why;
  assert(options.IsValid(&why));
  (void)why;
  const StateSimulator sim(options);
  std::vector<StateSamples> per_state(static_cast<std::size_t>(options.states));
  std::atomic<int> next{0}, done{0};
  auto work = [&] {
    for (int s = next.fetch_add(1); s < options.states; s = next.fetch_add(1)) {
      per_state[static_cast<std::size_t>(s)] = sim.Run(s);
      done.fetch_add(1);
    }
  };
  // With a progress callback every worker is a thread and the calling thread reports; without
  // one the calling thread is one of the workers.
  const int spawned = progress ? options.workers : options.workers - 1;
  std::vector<std::thread> threads;
  for (int w = 0; w < spawned; ++w) threads.emplace_back(work);
  if (!progress) {
    work();
  } else {
    while (done.load() < options.states) {
      progress(done.load(), options.states);
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
  for (std::thread& t : threads) t.join();
  if (progress) progress(options.states, options.states);

  LalTrainingData data;
  std::size_t total = 0;
  for (const StateSamples& s : per_state) total += s.targets.size();
  data.x.resize(static_cast<Eigen::Index>(total), policy::kLalFeatureCount);
  data.y.resize(static_cast<Eigen::Index>(total));
  Eigen::Index r = 0;
  for (const StateSamples& s : per_state) {
    data.states_used += s.targets.empty() ? 0 : 1;
    for (std::size_t i = 0; i < s.targets.size(); ++i, ++r) {
      data.x.row(r) = s.features[i].transpose();
      data.y(r) = s.targets[i];
    }
  }
  return data;
}

std::optional<policy::LalRegressor> TrainLalRegressor(const LalTrainingOptions& options,
                                                      const LalProgress& progress,
                                                      LalTrainingReport* report) {
  *report = LalTrainingReport{};
  if (!options.IsValid(&report->message)) return std::nullopt;
  const auto t0 = std::chrono::steady_clock::now();
  report->data = GenerateLalTrainingData(options, progress);
  const auto t1 = std::chrono::steady_clock::now();
  std::optional<policy::LalRegressor> forest =
      policy::LalRegressor::Train(report->data.x, report->data.y, options.forest, &report->forest);
  const auto t2 = std::chrono::steady_clock::now();
  report->generation_seconds = std::chrono::duration<double>(t1 - t0).count();
  report->training_seconds = std::chrono::duration<double>(t2 - t1).count();
  if (!forest) {
    report->message = "forest: " + report->forest.BriefReport();
    return std::nullopt;
  }
  nlohmann::json features = nlohmann::json::array();
  for (std::string_view n : policy::LalFeatureNames()) features.push_back(std::string(n));
  forest->set_metadata(
      {{"source", "synthetic_rat family (algorithm.md §5); never the six real rats"},
       {"recipe", "LAL-independent: random safe states, true error reduction by GP refit"},
       {"seed", options.seed},
       {"states", options.states},
       {"states_used", report->data.states_used},
       {"candidates_per_state", options.candidates},
       {"draws", options.draws},
       {"max_random_steps", options.max_random_steps},
       {"samples", static_cast<long long>(report->data.y.size())},
       {"features", features},
       {"num_trees", options.forest.num_trees},
       {"min_samples_per_leaf", options.forest.min_samples_per_leaf},
       {"feature_fraction", options.forest.feature_fraction},
       {"forest_seed", options.forest.seed},
       {"oob_mse", report->forest.oob_mse},
       {"oob_r2", report->forest.oob_r2},
       {"target_variance", report->forest.target_variance},
       {"generation_seconds", report->generation_seconds},
       {"training_seconds", report->training_seconds},
       {"protocol",
        {{"space",
          {options.protocol.space.min, options.protocol.space.max, options.protocol.space.step}},
         {"threshold", options.protocol.threshold},
         {"epsilon", options.protocol.epsilon},
         {"hard_max", options.protocol.hard_max},
         {"max_step", options.protocol.max_step},
         {"seed_amplitudes", options.protocol.seed_amplitudes}}}});
  report->ok = true;
  return forest;
}

}  // namespace safetune::admets
