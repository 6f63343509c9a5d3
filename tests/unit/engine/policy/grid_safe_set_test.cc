#include "engine/policy/grid_safe_set.h"

#include <cmath>

#include <gtest/gtest.h>

#include "engine/safety/normal.h"

namespace safetune::policy {
namespace {

// A hand-made model on the grid 0, 0.5, …, 4.
GridModel LinearModel(double intercept, double slope, double sd) {
  GridModel m;
  const int n = 9;
  m.grid = Eigen::VectorXd::LinSpaced(n, 0.0, 4.0);
  m.mean = intercept + slope * m.grid.array();
  m.std = Eigen::VectorXd::Constant(n, sd);
  m.objective_scale = m.grid;
  return m;
}

TEST(GridSafeSetTest, ChanceHardAndStepLimits) {
  const GridModel m = LinearModel(0.5, -0.25, 0.1);  // μ − 1.645·0.1 >= 0 ⇔ a <= 1.34
  SafetyLimits l;
  l.hard_max = 3.0;
  l.max_step = 0.6;
  const History h = {{0.0, 0.4}, {1.0, -0.1}, {0.5, 0.3}};  // last safe: 0.5
  const SafeSet s = ComputeSafeSet(m, l, h);
  EXPECT_DOUBLE_EQ(s.last_safe, 0.5);
  EXPECT_NEAR(s.z, NormalQuantile(0.95), 1e-15);
  EXPECT_EQ(s.allowed, (std::vector<int>{0, 1, 2}));  // 0, 0.5, 1.0 (1.5 fails chance)
  EXPECT_FALSE(s.chance_ok[3]);
  EXPECT_TRUE(s.hard_ok[6]);
  EXPECT_FALSE(s.hard_ok[7]);
  EXPECT_FALSE(s.step_ok[3]);
  EXPECT_NEAR(s.prob_safe(0), NormalCdf(5.0), 1e-15);
  EXPECT_EQ(s.BindingConstraint(2), "max_step");  // 1.5 is both unsafe and too far: step wins
  EXPECT_EQ(s.BindingConstraint(0), "space");
  EXPECT_EQ(s.BindingConstraint(1), "none");
  EXPECT_TRUE(s.ReasonCode().empty());
  EXPECT_TRUE(s.Diagnose().empty());
}

TEST(GridSafeSetTest, EmptySetsNameTheirReason) {
  SafetyLimits l;
  l.max_step = 1.0;
  // No safe observation to step from.
  SafeSet s = ComputeSafeSet(LinearModel(0.5, 0.0, 0.1), l, {{0.0, -0.2}});
  EXPECT_TRUE(s.allowed.empty());
  EXPECT_EQ(s.ReasonCode(), "no_safe_anchor");
  EXPECT_FALSE(s.Diagnose().empty());
  // The model is unsure everywhere.
  s = ComputeSafeSet(LinearModel(0.1, 0.0, 0.5), l, {{0.0, 0.2}});
  EXPECT_EQ(s.ReasonCode(), "chance");
  EXPECT_NE(s.Diagnose().find("chance"), std::string::npos);
  // Hard maximum below the step window around the last safe setting.
  l.hard_max = 1.0;
  s = ComputeSafeSet(LinearModel(0.5, 0.0, 0.1), l, {{3.0, 0.2}});
  EXPECT_EQ(s.ReasonCode(), "hard_limit+max_step");
  // Hard window entirely outside the grid.
  l.hard_min = 5.0;
  l.hard_max = 6.0;
  s = ComputeSafeSet(LinearModel(0.5, 0.0, 0.1), l, {{3.0, 0.2}});
  EXPECT_EQ(s.ReasonCode(), "hard_limit");
}

TEST(GridSafeSetTest, ZeroStdIsDecidedByTheMean) {
  GridModel m = LinearModel(0.5, -0.25, 0.0);
  const SafeSet s = ComputeSafeSet(m, SafetyLimits{}, {{0.0, 0.5}});
  EXPECT_EQ(s.prob_safe(0), 1.0);
  EXPECT_EQ(s.prob_safe(8), 0.0);  // μ(4) = −0.5
  EXPECT_TRUE(s.chance_ok[3]);     // μ(1.5) = 0.125
  EXPECT_FALSE(s.chance_ok[4]);    // μ(2) = 0 exactly: σ is floored at 1e-300, so not allowed
  EXPECT_FALSE(s.chance_ok[5]);
}

TEST(GridSafeSetTest, ValidationNamesTheField) {
  std::string why;
  GridModel m = LinearModel(0.5, 0.0, 0.1);
  EXPECT_TRUE(m.IsValid(&why));
  m.std(3) = -1.0;
  EXPECT_FALSE(m.IsValid(&why));
  EXPECT_NE(why.find("std"), std::string::npos);
  m = LinearModel(0.5, 0.0, 0.1);
  m.grid(4) = m.grid(3);
  EXPECT_FALSE(m.IsValid(&why));
  EXPECT_NE(why.find("increasing"), std::string::npos);
  SafetyLimits l;
  l.epsilon = 0.0;
  EXPECT_FALSE(l.IsValid(&why));
  EXPECT_NE(why.find("epsilon"), std::string::npos);
  l = SafetyLimits{};
  l.max_step = 0.0;
  EXPECT_FALSE(l.IsValid(&why));
  EXPECT_NE(why.find("max_step"), std::string::npos);
}

TEST(GridSafeSetTest, LastSafeSettingIsTheLatestSafeObservation) {
  EXPECT_FALSE(LastSafeSetting({}, 0.0).has_value());
  EXPECT_FALSE(LastSafeSetting({{1.0, -0.1}}, 0.0).has_value());
  EXPECT_EQ(*LastSafeSetting({{1.0, 0.1}, {2.0, 0.0}, {3.0, -0.2}}, 0.0), 2.0);
}

// Declared-safe settings (SafeOpt's S0) are allowed without the chance constraint, within the
// hard limits and max_step of the anchor; without a safe anchor they are the only candidates,
// within max_step of the last applied setting (of hard_min on an empty history).
TEST(GridSafeSetTest, DeclaredSafeSettingsAreAllowedWithinTheLimits) {
  const GridModel m = LinearModel(0.1, 0.0, 0.5);  // nothing is certified
  SafetyLimits l;
  l.hard_min = 0.0;
  l.hard_max = 3.0;
  l.max_step = 1.0;
  SafeSet s = ComputeSafeSet(m, l, {{0.0, 0.2}});
  EXPECT_EQ(s.ReasonCode(), "chance");
  EXPECT_NE(s.Diagnose().find("no setting is declared safe"), std::string::npos) << s.Diagnose();
  l.declared_safe = {0.0, 0.5 + 1e-12, 1.0, 3.5};  // 3.5 is beyond hard_max
  s = ComputeSafeSet(m, l, {{0.0, 0.2}});
  EXPECT_EQ(s.allowed, (std::vector<int>{0, 1, 2}));
  EXPECT_STREQ(s.Basis(1), "declared_safe");
  EXPECT_TRUE(s.declared[7]);
  EXPECT_FALSE(s.hard_ok[7]);
  EXPECT_EQ(s.spec.declared_safe.size(), 9u);
  // max_step from the anchor (2.5) leaves none of them: the reason names it.
  s = ComputeSafeSet(m, l, {{0.0, 0.2}, {2.5, 0.3}});
  EXPECT_TRUE(s.allowed.empty());
  EXPECT_EQ(s.ReasonCode(), "chance+hard_limit+max_step");  // 3.5 is near, but above hard_max
  EXPECT_NE(s.Diagnose().find("every declared-safe setting inside the hard limits (0, 0.5, 1) is "
                              "farther than max_step (1"),
            std::string::npos)
      << s.Diagnose();
  // Declared points may also be reached from where the subject is now (the last applied
  // setting), not only from the anchor: the bench's dead end on ARN055 (docs/decisions/safety.md).
  s = ComputeSafeSet(m, l, {{1.0, 1.0}, {2.0, 0.16}, {2.0, -0.51}, {1.5, -0.37}});
  EXPECT_EQ(s.last_safe, 2.0);
  EXPECT_EQ(s.declared_step_from, 1.5);
  EXPECT_EQ(s.allowed, (std::vector<int>{1, 2}));  // 0.5 and 1.0, within 1 V of 1.5; 0 is not
  EXPECT_FALSE(s.step_ok[0]);
  s = ComputeSafeSet(m, l, {{1.0, 1.0}, {2.5, 0.16}, {3.0, -0.51}});
  EXPECT_TRUE(s.allowed.empty());
  EXPECT_NE(s.Diagnose().find("from both the last safe setting 2.5 and the last applied setting 3"),
            std::string::npos)
      << s.Diagnose();
  // safe_below declares every grid point up to it.
  l.declared_safe.clear();
  l.declared_safe_below = 1.0;
  s = ComputeSafeSet(m, l, {{1.5, 0.2}});
  EXPECT_EQ(s.allowed, (std::vector<int>{1, 2}));  // 0.5 and 1.0: 0 is farther than 1 from 1.5
  // No safe anchor: declared points only, within max_step of the last applied setting.
  s = ComputeSafeSet(m, l, {{0.0, -0.2}, {0.5, -0.1}});
  EXPECT_TRUE(std::isnan(s.last_safe));
  EXPECT_EQ(s.step_reference, 0.5);
  EXPECT_EQ(s.allowed, (std::vector<int>{0, 1, 2}));
  // Empty history: from hard_min, where every subject starts.
  s = ComputeSafeSet(m, l, {});
  EXPECT_EQ(s.step_reference, 0.0);
  EXPECT_EQ(s.allowed, (std::vector<int>{0, 1, 2}));
  // Nothing declared reachable without an anchor: no_safe_anchor, and the sentence says why.
  s = ComputeSafeSet(m, l, {{3.0, -0.4}});
  EXPECT_TRUE(s.allowed.empty());
  EXPECT_EQ(s.ReasonCode(), "no_safe_anchor");
  EXPECT_NE(s.Diagnose().find("farther than max_step"), std::string::npos) << s.Diagnose();
}

TEST(GridSafeSetTest, CertifiedPointsStillNeedASafeAnchor) {
  const GridModel m = LinearModel(0.9, 0.0, 0.1);  // everything is certified
  SafetyLimits l;
  l.hard_min = 0.0;
  l.max_step = 4.0;
  l.declared_safe = {0.5};
  const SafeSet s = ComputeSafeSet(m, l, {{1.0, -0.3}});
  EXPECT_EQ(s.allowed, (std::vector<int>{1}));
  EXPECT_TRUE(s.chance_ok[4]);
  EXPECT_FALSE(s.IsAllowed(4));
  SafetyLimits bad = l;
  bad.declared_safe = {std::nan("")};
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("declared_safe"), std::string::npos);
}

// A spent risk budget leaves only the declared-safe settings, and says so when none is reachable.
TEST(GridSafeSetTest, ASpentRiskBudgetLeavesOnlyDeclaredSettings) {
  const GridModel m = LinearModel(0.9, 0.0, 0.1);  // everything is certified
  SafetyLimits l;
  l.hard_min = 0.0;
  l.max_step = 1.0;
  l.declared_safe = {0.5};
  l.allow_certified = false;
  SafeSet s = ComputeSafeSet(m, l, {{1.0, 0.4}});
  EXPECT_EQ(s.allowed, (std::vector<int>{1}));
  EXPECT_TRUE(s.chance_ok[2]);
  l.declared_safe.clear();
  s = ComputeSafeSet(m, l, {{1.0, 0.4}});
  EXPECT_TRUE(s.allowed.empty());
  EXPECT_EQ(s.ReasonCode(), "risk_budget_spent");
  EXPECT_NE(s.Diagnose().find("risk budget"), std::string::npos) << s.Diagnose();
}

}  // namespace
}  // namespace safetune::policy
