// Calibration study of the chance constraint (docs/decisions/safety.md): for every baseline
// policy, the share of proposals whose true mean DS is below 0, on the six rat twins and on
// seeded synthetic rats, with the surrogate as configured. Not a timing benchmark: a measurement
// program, built with the benchmarks and never run by ctest.
//
//   safety_calibration_study [--epsilon 0.05] [--rats 700] [--twin-trials 30] [--refit 0|1]
//                            [--dataset FILE]
//
// Twins: RunReplay with seed 0 and --twin-trials trials per rat (what `safetune replay` does).
// Synthetic rats: rat r is drawn from std::mt19937_64(DeriveSeed(20261213, r)) and replayed for
// one trial with that seed (what tests/unit/models/admets/safety_calibration_test.cc does).
// Columns: proposals, unsafe share with a 95 % interval that treats trials as the independent
// units (ratio estimator), share of trials with at least one unsafe proposal, the pooled
// information gain 1 − mean(e_M)/mean(e_0), trials stopped by an empty safe set.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "engine/eval/metrics.h"
#include "engine/policy/policy.h"
#include "models/admets/admets_replay.h"
#include "models/admets/dataset.h"
#include "models/admets/rat_twin.h"
#include "models/admets/subject.h"
#include "models/admets/synthetic_rat.h"
#include "tests/shared_data.h"

namespace {

using namespace safetune;
using namespace safetune::admets;

struct Tally {
  std::vector<std::pair<int, int>> trials;  // (unsafe, proposals) per trial
  double e0 = 0.0, em = 0.0;
  int stopped = 0;
  void Add(const ReplayResult& r) {
    for (const ReplayTrial& t : r.trajectories) {
      trials.push_back({t.unsafe_count, static_cast<int>(t.steps.size())});
      e0 += t.initial_error;
      em += t.final_error;
      stopped += t.stop_reason.empty() ? 0 : 1;
    }
  }
  void Print(const char* family, const std::string& policy) const {
    long u = 0, n = 0;
    int with_unsafe = 0;
    for (const auto& [tu, tn] : trials) {
      u += tu;
      n += tn;
      with_unsafe += tu > 0 ? 1 : 0;
    }
    const double rate = n > 0 ? static_cast<double>(u) / n : 0.0;
    double ss = 0.0;
    for (const auto& [tu, tn] : trials) ss += (tu - rate * tn) * (tu - rate * tn);
    const double se = n > 0 ? std::sqrt(ss) / n : 0.0;
    std::printf("%-9s %-12s %6ld %7.4f [%6.4f, %6.4f] %7.3f %8.3f %5d\n", family, policy.c_str(), n,
                rate, rate - 1.96 * se, rate + 1.96 * se,
                trials.empty() ? 0.0 : static_cast<double>(with_unsafe) / trials.size(),
                e0 > 0.0 ? 1.0 - em / e0 : 0.0, stopped);
  }
};

}  // namespace

int main(int argc, char** argv) {
  double epsilon = 0.05;
  int rats = 700, twin_trials = 30;
  bool refit = false;
  std::string dataset = shared_data::SixRatsCsvPath();
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    const char* v = argv[i + 1];
    if (flag == "--epsilon") epsilon = std::atof(v);
    else if (flag == "--rats") rats = std::atoi(v);
    else if (flag == "--twin-trials") twin_trials = std::atoi(v);
    else if (flag == "--refit") refit = std::atoi(v) != 0;
    else if (flag == "--dataset") dataset = v;
    else {
      std::fprintf(stderr, "unknown flag %s\n", flag.c_str());
      return 2;
    }
  }
  const std::optional<std::string> text = shared_data::ReadFile(dataset);
  if (!text) {
    std::fprintf(stderr, "%s (or pass --dataset FILE)\n", shared_data::Absent(dataset).c_str());
    return 1;
  }
  DatasetSummary ds;
  const std::optional<Dataset> data = ParseDatasetCsv(*text, DatasetOptions{}, &ds);
  if (!data) {
    std::fprintf(stderr, "%s: %s\n", dataset.c_str(), ds.message.c_str());
    return 1;
  }
  ReplayOptions base;
  base.epsilon = epsilon;
  base.surrogate.refit_hyperparameters = refit;
  std::printf("epsilon %.3f, refit_hyperparameters %d, %d synthetic rats, %d trials per twin\n",
              epsilon, refit ? 1 : 0, rats, twin_trials);
  std::printf("%-9s %-12s %6s %7s %18s %7s %8s %5s\n", "family", "policy", "props", "unsafe",
              "95% CI (trials)", "tr>=1u", "gain", "stop");
  for (std::string_view name : policy::BaselinePolicyNames()) {
    const std::unique_ptr<policy::Policy> policy = policy::MakeBaselinePolicy(name);
    Tally twins, synthetic;
    for (const auto& [id, samples] : data->subjects) {
      RatTwinSummary ts;
      const std::optional<RatTwin> twin = RatTwin::Fit(id, samples, RatTwinOptions{}, &ts);
      if (!twin) continue;
      ReplayOptions o = base;
      o.trials = twin_trials;
      o.seed = 0;
      ReplaySummary s;
      const std::optional<ReplayResult> r = RunReplay(*twin, *policy, o, &s);
      if (r) twins.Add(*r);
    }
    for (int k = 0; k < rats; ++k) {
      const std::uint64_t seed = eval::DeriveSeed(20261213, static_cast<std::uint64_t>(k));
      std::mt19937_64 rng(seed);
      const SyntheticSubject rat("synthetic", SampleSyntheticRat(SyntheticRatOptions{}, rng));
      ReplayOptions o = base;
      o.trials = 1;
      o.seed = seed;
      ReplaySummary s;
      const std::optional<ReplayResult> r = RunReplay(rat, *policy, o, &s);
      if (r) synthetic.Add(*r);
    }
    twins.Print("twins", std::string(name));
    synthetic.Print("synthetic", std::string(name));
  }
  return 0;
}
