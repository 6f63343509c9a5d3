#include "engine/safety/grid_safety.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "engine/safety/normal.h"

namespace safetune {
namespace {

GridSafetySpec Spec() {
  GridSafetySpec s;
  const int G = 41;
  s.grid.resize(G);
  s.mu.resize(G);
  s.sigma.resize(G);
  for (int g = 0; g < G; ++g) {
    s.grid(g) = 0.05 * g;
    s.mu(g) = 1.0 - 0.4 * s.grid(g);
    s.sigma(g) = 0.05 + 0.05 * s.grid(g);
  }
  s.threshold = 0.4;
  s.epsilon = 0.05;
  return s;
}

TEST(GridSafety, ValidatesFields) {
  GridSafetySpec s = Spec();
  std::string why;
  EXPECT_TRUE(s.IsValid(&why)) << why;
  s.sigma(3) = 0.0;
  EXPECT_FALSE(s.IsValid(&why));
  EXPECT_NE(why.find("sigma"), std::string::npos);
  s = Spec();
  s.epsilon = 1.0;
  EXPECT_FALSE(s.IsValid(&why));
  EXPECT_NE(why.find("epsilon"), std::string::npos);
}

// Monte Carlo over the GP posterior: every admitted grid point is safe with probability >= 1−ε,
// and the first excluded point is not (the rule is exact at grid points).
TEST(GridSafety, ChanceRuleIsSoundByMonteCarlo) {
  std::mt19937_64 rng(7);
  for (double eps : {0.01, 0.05, 0.1, 0.3}) {
    GridSafetySpec s = Spec();
    s.epsilon = eps;
    const GridSafetyTable t = EvaluateGridSafety(s);
    ASSERT_FALSE(t.allowed.empty());
    const int n = 200000;
    for (int g = 0; g < static_cast<int>(s.grid.size()); ++g) {
      std::normal_distribution<double> outcome(s.mu(g), s.sigma(g));
      int safe = 0;
      for (int i = 0; i < n; ++i) safe += outcome(rng) >= s.threshold;
      const double p = static_cast<double>(safe) / n;
      const double se = std::sqrt(eps * (1 - eps) / n);
      EXPECT_NEAR(p, t.prob_safe(g), 5 * se + 1e-3) << g;
      if (t.chance_ok[g]) {
        EXPECT_GE(p, 1.0 - eps - 5 * se) << "eps " << eps << " g " << g;
      }
    }
    // Monotone here, so the excluded points start after the last admitted one.
    const int last = t.allowed.back();
    if (last + 1 < static_cast<int>(s.grid.size())) {
      EXPECT_LT(t.prob_safe(last + 1), 1.0 - eps);
    }
  }
}

TEST(GridSafety, DiagnosesTheFamilyThatEmptiesTheSet) {
  GridSafetySpec s = Spec();
  // Chance alone: impossible threshold.
  s.threshold = 5.0;
  EXPECT_EQ(EvaluateGridSafety(s).InfeasibleFamily(), "chance");
  // Hard limit alone.
  s = Spec();
  s.hard_max = -1.0;
  EXPECT_EQ(EvaluateGridSafety(s).InfeasibleFamily(), "hard_limit");
  // Max step alone: last safe far outside the grid.
  s = Spec();
  s.last_safe = 10.0;
  s.max_step = 0.5;
  EXPECT_EQ(EvaluateGridSafety(s).InfeasibleFamily(), "max_step");
  // Each family alone is satisfiable, but the chance-safe points are far from the last setting.
  s = Spec();
  s.mu = 1.0 - 2.0 * s.grid.array();  // safe only for small a
  s.last_safe = 2.0;
  s.max_step = 0.3;
  const GridSafetyTable t = EvaluateGridSafety(s);
  EXPECT_TRUE(t.allowed.empty());
  EXPECT_EQ(t.InfeasibleFamily(), "chance+max_step");
  EXPECT_EQ(t.Diagnose(),
            "no grid point satisfies the chance constraint within max_step of the last safe "
            "setting; no setting is declared safe (safety.safe_settings is empty and "
            "safety.safe_below is null)");
  // Feasible: nothing to diagnose.
  EXPECT_EQ(EvaluateGridSafety(Spec()).Diagnose(), "");
}

// Without the chance constraint every point passes that family with probability term 1; the hard
// limits still decide, and an impossible threshold no longer empties the set.
TEST(GridSafety, WithoutTheChanceConstraintOnlyTheHardLimitsDecide) {
  GridSafetySpec s = Spec();
  s.threshold = 5.0;
  s.chance_constraint = false;
  s.hard_max = 1.0;
  s.last_safe = 0.5;
  s.max_step = 0.3;
  const GridSafetyTable t = EvaluateGridSafety(s);
  ASSERT_FALSE(t.allowed.empty());
  for (int g = 0; g < static_cast<int>(s.grid.size()); ++g) {
    EXPECT_TRUE(t.chance_ok[g]);
    EXPECT_EQ(t.prob_safe(g), 1.0);
    const bool inside = s.grid(g) <= 1.0 && std::abs(s.grid(g) - 0.5) <= 0.3;
    EXPECT_EQ(std::find(t.allowed.begin(), t.allowed.end(), g) != t.allowed.end(), inside) << g;
  }
  s.hard_max = -1.0;
  EXPECT_EQ(EvaluateGridSafety(s).InfeasibleFamily(), "hard_limit");
}

// Declared-safe points (SafeOpt's S0) pass the safety family without the chance constraint, and
// still need the hard limits and the step limit; the chance constraint governs the others.
TEST(GridSafety, DeclaredSafePointsNeedNoChanceConstraintButKeepTheLimits) {
  GridSafetySpec s = Spec();
  s.threshold = 5.0;  // nothing is certified
  s.declared_safe.assign(static_cast<std::size_t>(s.grid.size()), 0);
  for (int g : {0, 10, 20, 30}) s.declared_safe[static_cast<std::size_t>(g)] = 1;  // 0, .5, 1, 1.5
  s.hard_max = 1.2;
  s.last_safe = 0.4;
  s.max_step = 0.7;  // reaches [0, 1.1]
  GridSafetyTable t = EvaluateGridSafety(s);
  EXPECT_EQ(t.allowed, (std::vector<int>{0, 10, 20}));
  for (int g : t.allowed) {
    EXPECT_STREQ(t.Basis(g), "declared_safe");
    EXPECT_FALSE(t.chance_ok[g]);
    EXPECT_LT(t.prob_safe(g), 0.5) << "the model's probability is kept at declared points";
  }
  EXPECT_EQ(t.declared_settings, (std::vector<double>{0.0, 0.5, 1.0, 1.5}));
  // A point both declared and certified is labelled declared.
  s = Spec();
  s.declared_safe.assign(static_cast<std::size_t>(s.grid.size()), 0);
  s.declared_safe[0] = 1;
  t = EvaluateGridSafety(s);
  EXPECT_TRUE(t.chance_ok[0]);
  EXPECT_STREQ(t.Basis(0), "declared_safe");
  EXPECT_STREQ(t.Basis(1), "certified");
  // Without a safe anchor only declared points may be allowed, whatever the chance constraint says.
  s.declared_safe[10] = 1;
  s.certified_allowed = false;
  s.last_safe = 0.0;
  s.max_step = 1.0;
  t = EvaluateGridSafety(s);
  EXPECT_EQ(t.allowed, (std::vector<int>{0, 10}));
  EXPECT_TRUE(t.chance_ok[5]);
  EXPECT_TRUE(t.step_ok[5]) << "inside the window: the missing anchor is a rule of its own";
  EXPECT_TRUE(t.IsSafe(5));
  EXPECT_FALSE(t.SafetyUsable(5));
  EXPECT_FALSE(t.IsAllowed(5));
  // The spec must have no entry or one per grid point.
  s.declared_safe.pop_back();
  std::string why;
  EXPECT_FALSE(s.IsValid(&why));
  EXPECT_NE(why.find("declared_safe"), std::string::npos);
}

TEST(GridSafety, DiagnosisSaysWhatExcludesEveryDeclaredSetting) {
  GridSafetySpec s = Spec();
  s.threshold = 5.0;
  s.declared_safe.assign(static_cast<std::size_t>(s.grid.size()), 0);
  s.declared_safe[10] = s.declared_safe[20] = 1;  // 0.5, 1.0
  s.hard_max = 0.4;
  GridSafetyTable t = EvaluateGridSafety(s);
  EXPECT_TRUE(t.allowed.empty());
  EXPECT_EQ(t.InfeasibleFamily(), "chance+hard_limit");
  EXPECT_NE(t.Diagnose().find("the hard limits exclude every declared-safe setting (0.5, 1)"),
            std::string::npos)
      << t.Diagnose();
  s.hard_max = 4.0;
  s.last_safe = 1.9;
  s.max_step = 0.5;
  t = EvaluateGridSafety(s);
  EXPECT_EQ(t.InfeasibleFamily(), "chance+max_step");
  EXPECT_NE(t.Diagnose().find("farther than max_step (0.5) from 1.9"), std::string::npos)
      << t.Diagnose();
  s.max_step = 1.0;
  EXPECT_EQ(EvaluateGridSafety(s).allowed, (std::vector<int>{20}));
  EXPECT_EQ(EvaluateGridSafety(s).DeclaredDiagnosis(), "");
  // A second reference reaches declared points only: 0.5 V is within 0.5 of 0.9, and the
  // certified points near 0.9 stay excluded (they step from last_safe only).
  s.threshold = 0.4;
  s.max_step = 0.5;
  s.declared_step_from = 0.9;
  const GridSafetyTable t2 = EvaluateGridSafety(s);
  EXPECT_TRUE(t2.step_ok[10]);
  EXPECT_TRUE(t2.step_ok[20]);
  EXPECT_FALSE(t2.step_ok[18]) << "0.9 V is certified but 1.0 from last_safe 1.9";
  EXPECT_TRUE(t2.chance_ok[18]);
}

}  // namespace
}  // namespace safetune
