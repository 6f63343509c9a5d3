// Declared-safe settings (issue 11) over random sessions, for every ADMETS policy built by the
// factory with the shipped artifacts: a declared-safe setting inside the limits is always allowed
// (so no policy reports "no safe setting" while one is reachable), and no policy ever proposes a
// setting outside the hard limits or farther than max_step from its step reference (the anchor,
// or for a declared point also the last applied setting). The expected sets are computed by
// brute force here, independently of ComputeSafeSet.
#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "engine/safety/normal.h"
#include "models/admets/admets_policies.h"
#include "models/admets/admets_surrogate.h"
#include "models/admets/synthetic_rat.h"

namespace safetune::admets {
namespace {

double Uniform(std::mt19937_64& rng, double lo, double hi) {
  return lo + (hi - lo) * static_cast<double>(rng() >> 11) * 0x1.0p-53;
}

struct RandomSession {
  AmplitudeSpace space;
  SafetySpec spec;
  policy::History history;
};

// A session as a clinician could configure it over the API: the default grid, random limits,
// random declared-safe grid points and bound, and a history observed on a synthetic rat at random
// amplitudes (sometimes none, sometimes only unsafe outcomes).
RandomSession MakeSession(std::mt19937_64& rng, const SyntheticRat& rat) {
  RandomSession s;
  const int g_count = static_cast<int>(GridOf(s.space).size());
  s.spec.threshold = Uniform(rng, -0.1, 0.1);
  s.spec.epsilon = std::vector<double>{0.01, 0.05, 0.2, 0.5}[rng() % 4];
  s.spec.hard_max = 0.05 * std::floor(Uniform(rng, 2.0, 81.0));
  s.spec.max_step = Uniform(rng, 0.05, 1.5);
  const int declared = static_cast<int>(rng() % 5);
  for (int k = 0; k < declared; ++k)
    s.spec.safe_settings.push_back(s.space.min +
                                   s.space.step * static_cast<double>(rng() % g_count));
  std::sort(s.spec.safe_settings.begin(), s.spec.safe_settings.end());
  if (rng() % 3 == 0) s.spec.safe_below = Uniform(rng, 0.0, 2.0);
  const int n = static_cast<int>(rng() % 9);
  const bool all_unsafe = rng() % 6 == 0;
  for (int i = 0; i < n; ++i) {
    const double a = 0.05 * std::floor(Uniform(rng, 0.0, 81.0));
    double ds = rat.Observe(a, rng);
    if (all_unsafe) ds = std::min(ds, s.spec.threshold - 0.01);
    s.history.push_back({a, ds});
  }
  return s;
}

TEST(DeclaredSafeProperty, DeclaredSettingsInsideTheLimitsAreAlwaysAllowedForEveryPolicy) {
  std::string why;
  const std::optional<AdmetsArtifacts> art =
      LoadAdmetsArtifacts(SAFETUNE_SOURCE_DIR "/models/admets", &why);
  ASSERT_TRUE(art.has_value()) << why;
  std::vector<std::unique_ptr<policy::Policy>> policies;
  for (std::string_view name : AdmetsPolicyNames()) {
    policies.push_back(MakeAdmetsPolicy(name, *art, AdmetsPolicyOptions{}, &why));
    ASSERT_NE(policies.back(), nullptr) << name << ": " << why;
  }
  AdmetsPolicyOptions unconstrained;
  unconstrained.unconstrained = true;
  policies.push_back(MakeAdmetsPolicy("meta", *art, unconstrained, &why));
  ASSERT_NE(policies.back(), nullptr) << why;

  std::mt19937_64 rng(20261214);
  const std::vector<SyntheticRat> rats = SampleSyntheticRats(SyntheticRatOptions{}, 16, 77);
  int reachable_sessions = 0, empty_sessions = 0, declared_answers = 0, certified_answers = 0;
  for (int trial = 0; trial < 120; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    const RandomSession s = MakeSession(rng, rats[static_cast<std::size_t>(trial) % rats.size()]);
    AdmetsSurrogate surrogate(s.space, AdmetsSurrogate::Options{});
    if (!s.history.empty()) {
      ASSERT_TRUE(surrogate.Update(s.history, nullptr));
    }
    const policy::GridModel& m = surrogate.model();
    const policy::SafetyLimits limits = LimitsFromSpec(s.spec, s.space);

    // Brute force.
    std::optional<double> anchor;
    for (const policy::Observation& o : s.history)
      if (o.outcome >= s.spec.threshold) anchor = o.setting;
    const double reference =
        anchor ? *anchor : (s.history.empty() ? s.space.min : s.history.back().setting);
    // Declared points may also step from the last applied setting (where the subject is now).
    const double applied = s.history.empty() ? reference : s.history.back().setting;
    // The shipped confidence rule's multiplier (its formula:
    // GridSafeSetTest.ConfidenceMultipliers).
    const double z =
        AdmetsConfidence().Multiplier(s.spec.epsilon, static_cast<int>(s.history.size()));
    std::vector<char> in_limits(static_cast<std::size_t>(m.size())),
        declared(static_cast<std::size_t>(m.size())), certified(static_cast<std::size_t>(m.size()));
    bool any_declared = false, any_certified = false;
    for (int g = 0; g < m.size(); ++g) {
      const double a = m.grid(g);
      const std::size_t k = static_cast<std::size_t>(g);
      declared[k] = (s.spec.safe_below && a <= *s.spec.safe_below + 1e-9) ||
                    std::any_of(s.spec.safe_settings.begin(), s.spec.safe_settings.end(),
                                [&](double d) { return std::abs(d - a) <= 1e-9; });
      in_limits[k] = a >= s.space.min && a <= s.spec.hard_max &&
                     (std::abs(a - reference) <= s.spec.max_step + 1e-9 ||
                      (declared[k] && std::abs(a - applied) <= s.spec.max_step + 1e-9));
      // Certified points step from the anchor only.
      certified[k] = anchor.has_value() && m.mean(g) - z * m.std(g) >= s.spec.threshold &&
                     std::abs(a - reference) <= s.spec.max_step + 1e-9;
      any_declared = any_declared || (in_limits[k] && declared[k]);
      any_certified = any_certified || (in_limits[k] && certified[k]);
    }
    const policy::SafeSet safe = policy::ComputeSafeSet(m, limits, s.history);
    for (int g = 0; g < m.size(); ++g) {
      const std::size_t k = static_cast<std::size_t>(g);
      EXPECT_EQ(safe.IsAllowed(g), in_limits[k] && (declared[k] || certified[k])) << g;
    }
    reachable_sessions += any_declared ? 1 : 0;
    empty_sessions += !any_declared && !any_certified ? 1 : 0;

    for (std::size_t i = 0; i < policies.size(); ++i) {
      const policy::Policy& p = *policies[i];
      const bool is_unconstrained = i + 1 == policies.size();
      SCOPED_TRACE(std::string(p.name()) + (is_unconstrained ? " unconstrained" : ""));
      policy::ProposeOptions po;
      po.seed = rng();
      const policy::Proposal q = p.Propose(s.history, m, limits, po);
      ASSERT_NE(q.status, policy::ProposalStatus::kInvalidInput) << q.message;
      ASSERT_NE(q.status, policy::ProposalStatus::kSolverError) << q.message;
      if (any_declared) {
        ASSERT_EQ(q.status, policy::ProposalStatus::kOk)
            << "a declared-safe setting is reachable: " << q.BriefReport();
      }
      if (!q.IsUsable()) {
        EXPECT_FALSE(is_unconstrained ? false : any_certified) << q.BriefReport();
        EXPECT_FALSE(q.message.empty());
        continue;
      }
      const std::size_t k = static_cast<std::size_t>(q.grid_index);
      EXPECT_TRUE(in_limits[k]) << "outside the limits: " << q.BriefReport();
      if (is_unconstrained) {
        EXPECT_TRUE(q.safety_basis == "unconstrained" || declared[k] || certified[k]);
        continue;
      }
      ASSERT_TRUE(declared[k] || certified[k]) << q.BriefReport();
      if (declared[k]) {
        EXPECT_EQ(q.safety_basis, "declared_safe");
        ++declared_answers;
      } else {
        EXPECT_EQ(q.safety_basis, "certified");
        EXPECT_TRUE(q.certified);
        EXPECT_GE(q.probability_safe, 1.0 - s.spec.epsilon - 1e-9);
        ++certified_answers;
      }
    }
  }
  // The random sessions exercise every case.
  EXPECT_GT(reachable_sessions, 40);
  EXPECT_GT(empty_sessions, 5);
  EXPECT_GT(declared_answers, 100);
  EXPECT_GT(certified_answers, 100);
}

}  // namespace
}  // namespace safetune::admets
