// Calibration study of the chance constraint (docs/decisions/safety.md): for every baseline
// policy, the share of proposals whose true mean DS is below 0, on the six rat twins and on
// seeded synthetic rats, with the surrogate and confidence rule as configured, pooled and per
// subject. Not a timing benchmark: a measurement program, built with the benchmarks and never
// run by ctest.
//
//   safety_calibration_study [--epsilon 0.05] [--rats 700] [--rat-trials 1] [--twin-trials 30]
//                            [--refit 0|1]
//                            [--quantile admets|gaussian|student_t|growing_beta]
//                            [--beta-scale 1] [--dof-offset 0] [--monotone 0|1]
//                            [--safe-settings seeds|none] [--safe-below V] [--max-step V]
//                            [--policies bao,uncertainty,...]
//                            [--dataset FILE]
//
// --quantile admets (the default) is the shipped rule, AdmetsConfidence(); the others are
// policy::ConfidenceOptions with --beta-scale, --dof-offset and --monotone.
// Twins: RunReplay with seed 0 and --twin-trials trials per rat (what `safetune replay` does).
// Synthetic rats: rat r is drawn from std::mt19937_64(DeriveSeed(20261213, r)) and replayed for
// --rat-trials trials with that seed (one trial: what
// tests/unit/models/admets/safety_calibration_test.cc does).
// Columns: proposals, unsafe share with a 95 % interval that treats trials as the independent
// units (ratio estimator), share of trials with at least one unsafe proposal, the pooled
// information gain 1 − mean(e_M)/mean(e_0) (the metric's safe set always uses the default
// Gaussian rule: ReplayOptions::metric_limits), the final error, trials stopped by an empty safe
// set, the share of proposals at a declared-safe setting, and the per-subject reading: among
// subjects with at least one certified proposal, the share whose unsafe count among certified
// proposals is at most the 95 % quantile of Binomial(n_s, ε) ("ok95"; a per-subject calibrated
// rule with independent proposals scores >= 95 %), and the share whose unsafe share of certified
// proposals is at most ε outright ("<=eps").
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <memory>
#include <random>
#include <sstream>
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

// The smallest k with Pr(Binomial(n, p) > k) <= alpha.
int BinomialUpperQuantile(int n, double p, double alpha) {
  double cdf = 0.0;
  for (int k = 0; k <= n; ++k) {
    cdf += std::exp(std::lgamma(n + 1.0) - std::lgamma(k + 1.0) - std::lgamma(n - k + 1.0) +
                    k * std::log(p) + (n - k) * std::log1p(-p));
    if (1.0 - cdf <= alpha) return k;
  }
  return n;
}

struct Tally {
  double epsilon = 0.05;
  std::vector<std::pair<int, int>> trials;    // (unsafe, proposals) per trial
  std::vector<std::pair<int, int>> subjects;  // (unsafe, proposals) over certified proposals
  double e0 = 0.0, em = 0.0;
  int stopped = 0;
  long declared = 0;
  void Add(const ReplayResult& r) {
    int su = 0, sn = 0;
    for (const ReplayTrial& t : r.trajectories) {
      trials.push_back({t.unsafe_count, static_cast<int>(t.steps.size())});
      e0 += t.initial_error;
      em += t.final_error;
      stopped += t.stop_reason.empty() ? 0 : 1;
      for (const ReplayStep& s : t.steps) {
        if (s.safety_basis == "declared_safe") {
          ++declared;
          continue;
        }
        ++sn;
        su += s.unsafe ? 1 : 0;
      }
    }
    subjects.push_back({su, sn});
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
    int scored = 0, ok95 = 0, below = 0;
    for (const auto& [su, sn] : subjects) {
      if (sn == 0) continue;
      ++scored;
      ok95 += su <= BinomialUpperQuantile(sn, epsilon, 0.05) ? 1 : 0;
      below += su <= epsilon * sn ? 1 : 0;
    }
    const double nt = trials.empty() ? 1.0 : static_cast<double>(trials.size());
    std::printf(
        "%-9s %-12s %6ld %7.4f [%6.4f, %6.4f] %7.3f %7.3f %7.4f %5d %6.3f %4d %6.3f %6.3f\n",
        family, policy.c_str(), n, rate, rate - 1.96 * se, rate + 1.96 * se, with_unsafe / nt,
        e0 > 0.0 ? 1.0 - em / e0 : 0.0, em / nt, stopped,
        n > 0 ? static_cast<double>(declared) / n : 0.0, scored,
        scored > 0 ? static_cast<double>(ok95) / scored : 0.0,
        scored > 0 ? static_cast<double>(below) / scored : 0.0);
  }
};

std::vector<std::string> Split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  for (std::string item; std::getline(in, item, ',');) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  double epsilon = 0.05;
  int rats = 700, rat_trials = 1, twin_trials = 30;
  bool refit = false;
  policy::ConfidenceOptions confidence;
  std::string quantile = "admets", safe_settings = "seeds";
  double safe_below = std::numeric_limits<double>::quiet_NaN(), max_step = 1.0;
  std::vector<std::string> policies = {"uncertainty", "bao", "safeopt"};
  std::string dataset = shared_data::SixRatsCsvPath();
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    const char* v = argv[i + 1];
    if (flag == "--epsilon")
      epsilon = std::atof(v);
    else if (flag == "--rats")
      rats = std::atoi(v);
    else if (flag == "--rat-trials")
      rat_trials = std::atoi(v);
    else if (flag == "--twin-trials")
      twin_trials = std::atoi(v);
    else if (flag == "--refit")
      refit = std::atoi(v) != 0;
    else if (flag == "--quantile")
      quantile = v;
    else if (flag == "--beta-scale")
      confidence.beta_scale = std::atof(v);
    else if (flag == "--dof-offset")
      confidence.student_dof_offset = std::atof(v);
    else if (flag == "--monotone")
      confidence.monotone = std::atoi(v) != 0;
    else if (flag == "--safe-settings")
      safe_settings = v;
    else if (flag == "--safe-below")
      safe_below = std::atof(v);
    else if (flag == "--max-step")
      max_step = std::atof(v);
    else if (flag == "--policies")
      policies = Split(v);
    else if (flag == "--dataset")
      dataset = v;
    else {
      std::fprintf(stderr, "unknown flag %s\n", flag.c_str());
      return 2;
    }
  }
  if (quantile == "admets") {
    confidence = AdmetsConfidence();  // the shipped rule; --beta-scale etc. only with the others
  } else if (quantile == "gaussian") {
    confidence.quantile = policy::ConfidenceOptions::Quantile::kGaussian;
  } else if (quantile == "student_t") {
    confidence.quantile = policy::ConfidenceOptions::Quantile::kStudentT;
  } else if (quantile == "growing_beta") {
    confidence.quantile = policy::ConfidenceOptions::Quantile::kGrowingBeta;
  } else {
    std::fprintf(stderr, "unknown quantile %s\n", quantile.c_str());
    return 2;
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
  base.confidence = confidence;
  if (safe_settings == "none") base.safe_settings.clear();
  base.safe_below = safe_below;
  base.max_step = max_step;
  std::string why;
  if (!base.IsValid(&why)) {
    std::fprintf(stderr, "invalid options: %s\n", why.c_str());
    return 2;
  }
  std::printf(
      "epsilon %.3f, refit %d, quantile %s (beta_scale %g, dof_offset %g), monotone %d, safe "
      "settings %s (safe below %g), max step %g, %d synthetic rats x %d trials, %d trials per "
      "twin\n",
      epsilon, refit ? 1 : 0, quantile.c_str(), confidence.beta_scale,
      confidence.student_dof_offset, confidence.monotone ? 1 : 0, safe_settings.c_str(), safe_below,
      max_step, rats, rat_trials, twin_trials);
  std::printf("%-9s %-12s %6s %7s %18s %7s %7s %7s %5s %6s %4s %6s %6s\n", "family", "policy",
              "props", "unsafe", "95% CI (trials)", "tr>=1u", "gain", "e_M", "stop", "decl", "subj",
              "ok95", "<=eps");
  for (const std::string& name : policies) {
    const std::unique_ptr<policy::Policy> policy = policy::MakeBaselinePolicy(name);
    if (policy == nullptr) {
      std::fprintf(stderr, "unknown policy %s\n", name.c_str());
      return 2;
    }
    Tally twins, synthetic;
    twins.epsilon = synthetic.epsilon = epsilon;
    if (twin_trials > 0) {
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
      twins.Print("twins", name);
    }
    for (int k = 0; k < rats; ++k) {
      const std::uint64_t seed = eval::DeriveSeed(20261213, static_cast<std::uint64_t>(k));
      std::mt19937_64 rng(seed);
      const SyntheticSubject rat("synthetic", SampleSyntheticRat(SyntheticRatOptions{}, rng));
      ReplayOptions o = base;
      o.trials = rat_trials;
      o.seed = seed;
      ReplaySummary s;
      const std::optional<ReplayResult> r = RunReplay(rat, *policy, o, &s);
      if (r) synthetic.Add(*r);
    }
    if (rats > 0) synthetic.Print("synthetic", name);
    std::fflush(stdout);
  }
  return 0;
}
