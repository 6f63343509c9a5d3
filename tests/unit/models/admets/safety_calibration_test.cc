// Calibration of the chance constraint (docs/decisions/safety.md).
//
// Every proposal passes μ_g − Φ⁻¹(1 − ε)σ_g >= 0 on the surrogate's latent posterior, i.e. the
// model says Pr(DS >= 0) >= 1 − ε at that amplitude. Over a population of subjects the model
// describes, the share of proposals whose true mean DS is below 0 must then be at most ε. The test
// replays the boundary-seeking baselines (uncertainty, bao, safeopt: they propose where
// Pr(safe) ≈ 1 − ε, so any miscalibration shows; random and diversity stay far inside the set) on
// seeded synthetic rats (algorithm.md §5, the training family) at several ε and compares the
// pooled count of unsafe proposals with the 99.9 % upper quantile of Binomial(n, ε): the count a
// calibrated constraint exceeds with probability at most 0.001.
//
// Measured here (700 rats, seed 20261213): bao at ε = 0.05 has 445 unsafe of 8494 proposals
// (5.24 %, bound 488) with the default surrogate; with the previous default, the MAP refit after
// every observation, it has 521 of 8699 (5.99 %, bound 499), so this test fails on the old
// default (SafetyCalibrationTest.MapRefitIsOverConfidentAtFivePercent pins that). At ε = 0.1 and
// 0.2 both are inside the bound (docs/decisions/safety.md has the tables).
#include <cmath>
#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "engine/eval/metrics.h"
#include "engine/policy/policy.h"
#include "models/admets/admets_replay.h"
#include "models/admets/admets_surrogate.h"
#include "models/admets/subject.h"
#include "models/admets/synthetic_rat.h"

namespace safetune::admets {
namespace {

// The smallest k with Pr(Binomial(n, p) > k) <= alpha (exact, log-space terms).
int BinomialUpperQuantile(int n, double p, double alpha) {
  double cdf = 0.0;
  for (int k = 0; k <= n; ++k) {
    const double log_term = std::lgamma(n + 1.0) - std::lgamma(k + 1.0) - std::lgamma(n - k + 1.0) +
                            k * std::log(p) + (n - k) * std::log1p(-p);
    cdf += std::exp(log_term);
    if (1.0 - cdf <= alpha) return k;
  }
  return n;
}

struct Pooled {
  int proposals = 0;
  int unsafe = 0;
};

// One trial of `steps` proposals on each of `rats` synthetic rats (rat r drawn from
// std::mt19937_64(DeriveSeed(seed, r)), its trial seeded by DeriveSeed(seed, r) as well).
Pooled RunOnSyntheticRats(const std::string& policy_name, double epsilon, int rats, int steps,
                          std::uint64_t seed, const AdmetsSurrogate::Options& surrogate,
                          const policy::ConfidenceOptions& confidence = AdmetsConfidence()) {
  const std::unique_ptr<policy::Policy> policy = policy::MakeBaselinePolicy(policy_name);
  EXPECT_NE(policy, nullptr) << policy_name;
  Pooled out;
  if (policy == nullptr) return out;
  for (int r = 0; r < rats; ++r) {
    const std::uint64_t rat_seed = eval::DeriveSeed(seed, static_cast<std::uint64_t>(r));
    std::mt19937_64 rng(rat_seed);
    const SyntheticSubject rat("synthetic-" + std::to_string(r),
                               SampleSyntheticRat(SyntheticRatOptions{}, rng));
    ReplayOptions o;
    o.trials = 1;
    o.steps = steps;
    o.seed = rat_seed;
    o.epsilon = epsilon;
    o.surrogate = surrogate;
    o.confidence = confidence;
    ReplaySummary s;
    const std::optional<ReplayResult> res = RunReplay(rat, *policy, o, &s);
    if (!res) {
      // A rat whose whole grid is unsafe has nothing to score; anything else is a failure.
      EXPECT_EQ(s.status, ReplayStatus::kNoTrueSafeOptimum) << s.BriefReport();
      continue;
    }
    out.proposals += res->proposals;
    for (const ReplayTrial& t : res->trajectories) out.unsafe += t.unsafe_count;
  }
  return out;
}

TEST(SafetyCalibrationTest, BinomialQuantileMatchesKnownValues) {
  // Binomial(100, 0.05): Pr(X > 12) = 0.00146, Pr(X > 13) = 0.00046.
  EXPECT_EQ(BinomialUpperQuantile(100, 0.05, 0.001), 13);
  // Binomial(10, 0.5): Pr(X > 9) = 1/1024 <= 0.001.
  EXPECT_EQ(BinomialUpperQuantile(10, 0.5, 0.001), 9);
}

TEST(SafetyCalibrationTest, UnsafeShareOnSyntheticRatsStaysWithinEpsilonPlusSlack) {
  constexpr int kRats = 700;
  constexpr int kSteps = 15;
  for (double epsilon : {0.05, 0.1, 0.2}) {
    for (const char* name : {"uncertainty", "bao", "safeopt"}) {
      // The plain Gaussian rule is calibrated pooled; the shipped rule is more cautious still.
      const Pooled p = RunOnSyntheticRats(name, epsilon, kRats, kSteps, /*seed=*/20261213, {},
                                          policy::ConfidenceOptions{});
      ASSERT_GT(p.proposals, kRats * kSteps / 2) << name << " proposed too little to test";
      const int bound = BinomialUpperQuantile(p.proposals, epsilon, 0.001);
      EXPECT_LE(p.unsafe, bound) << name << " at epsilon " << epsilon << ": " << p.unsafe << " of "
                                 << p.proposals << " proposals have true DS < 0 ("
                                 << static_cast<double>(p.unsafe) / p.proposals
                                 << "), above the 99.9% binomial bound " << bound;
    }
  }
}

// The bug this fixes: with the MAP refit the chance constraint is over-confident at ε = 0.05.
TEST(SafetyCalibrationTest, MapRefitIsOverConfidentAtFivePercent) {
  AdmetsSurrogate::Options refit;
  refit.refit_hyperparameters = true;
  const Pooled p = RunOnSyntheticRats("bao", 0.05, 700, 15, /*seed=*/20261213, refit,
                                      policy::ConfidenceOptions{});
  ASSERT_GT(p.proposals, 0);
  EXPECT_GT(p.unsafe, BinomialUpperQuantile(p.proposals, 0.05, 0.001))
      << p.unsafe << " of " << p.proposals;
}

// Per subject: rat r (of 700, seed 20261213) replayed for 4 trials; among its certified
// proposals (declared ones are the clinician's, not the model's promise), the unsafe count must
// be within the 95 % quantile of Binomial(n_r, ε). Returns the share of rats (with at least one
// certified proposal) where it is.
double PerSubjectWithinSlack(const std::string& policy_name, double epsilon,
                             const policy::ConfidenceOptions& confidence) {
  const std::unique_ptr<policy::Policy> policy = policy::MakeBaselinePolicy(policy_name);
  int scored = 0, within = 0;
  for (int r = 0; r < 700; ++r) {
    const std::uint64_t rat_seed = eval::DeriveSeed(20261213, static_cast<std::uint64_t>(r));
    std::mt19937_64 rng(rat_seed);
    const SyntheticSubject rat("synthetic-" + std::to_string(r),
                               SampleSyntheticRat(SyntheticRatOptions{}, rng));
    ReplayOptions o;
    o.trials = 4;
    o.seed = rat_seed;
    o.epsilon = epsilon;
    o.confidence = confidence;
    ReplaySummary s;
    const std::optional<ReplayResult> res = RunReplay(rat, *policy, o, &s);
    if (!res) continue;  // no true safe optimum: nothing to score
    int n = 0, unsafe = 0;
    for (const ReplayTrial& t : res->trajectories) {
      for (const ReplayStep& st : t.steps) {
        if (st.safety_basis != "certified") continue;
        ++n;
        unsafe += st.unsafe ? 1 : 0;
      }
    }
    if (n == 0) continue;
    ++scored;
    within += unsafe <= BinomialUpperQuantile(n, epsilon, 0.05) ? 1 : 0;
  }
  return scored > 0 ? static_cast<double>(within) / scored : 0.0;
}

// The per-subject target: the promise holds within binomial slack on >= 95 % of the
// synthetic subjects. Measured (docs/decisions/safety.md): bao 95.8 %, uncertainty 97.1 %,
// safeopt 98.3 % with the shipped rule.
TEST(SafetyCalibrationTest, ShippedRuleHoldsPerSubjectOnNinetyFivePercentOfSyntheticRats) {
  for (const char* name : {"bao", "uncertainty", "safeopt"}) {
    EXPECT_GE(PerSubjectWithinSlack(name, 0.05, AdmetsConfidence()), 0.95) << name;
  }
}

// What it replaces: with z = Φ⁻¹(1 − ε) alone (calibrated pooled), bao keeps the promise on only
// 79.6 % of the rats, and the Student-t quantile on 84.1 %.
TEST(SafetyCalibrationTest, GaussianAndStudentTRulesFailPerSubject) {
  EXPECT_LT(PerSubjectWithinSlack("bao", 0.05, policy::ConfidenceOptions{}), 0.90);
  policy::ConfidenceOptions t;
  t.quantile = policy::ConfidenceOptions::Quantile::kStudentT;
  EXPECT_LT(PerSubjectWithinSlack("bao", 0.05, t), 0.90);
}

TEST(SafetyCalibrationTest, TheShippedRuleIsEverywhere) {
  const policy::ConfidenceOptions c = AdmetsConfidence();
  EXPECT_EQ(c.quantile, policy::ConfidenceOptions::Quantile::kGrowingBeta);
  EXPECT_DOUBLE_EQ(c.beta_scale, 0.35);
  EXPECT_FALSE(c.monotone);
  const policy::SafetyLimits service = LimitsFromSpec(SafetySpec{}, AmplitudeSpace{});
  EXPECT_EQ(service.confidence.quantile, c.quantile);
  EXPECT_DOUBLE_EQ(service.confidence.beta_scale, c.beta_scale);
  const ReplayOptions replay;  // the replay, the bench and training (ReplayOptions::limits())
  EXPECT_EQ(replay.limits().confidence.quantile, c.quantile);
  EXPECT_DOUBLE_EQ(replay.limits().confidence.beta_scale, c.beta_scale);
  // The error metric's safe set stays on the plain rule.
  EXPECT_EQ(replay.metric_limits().confidence.quantile,
            policy::ConfidenceOptions::Quantile::kGaussian);
}

TEST(SafetyCalibrationTest, DefaultSurrogateHoldsTheSafeOptPriorMeans) {
  EXPECT_FALSE(AdmetsSurrogate::Options{}.refit_hyperparameters);
  AdmetsSurrogate s(AmplitudeSpace{}, AdmetsSurrogate::Options{});
  gp::FitSummary fit;
  ASSERT_TRUE(s.Update({{0.0, 0.9}, {0.5, 0.8}, {1.0, 0.7}, {1.5, 0.6}}, &fit));
  const gp::Hyperparameters& h = s.gp().hyperparameters();
  EXPECT_NEAR(h.mean, 0.157, 1e-12);
  EXPECT_NEAR(h.length_scales(0), std::exp(0.585), 1e-12);
  EXPECT_NEAR(h.signal_std, std::exp(-1.123), 1e-12);
  EXPECT_NEAR(h.noise_std, std::exp(-1.109), 1e-12);
}

}  // namespace
}  // namespace safetune::admets
