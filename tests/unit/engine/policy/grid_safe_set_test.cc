#include "engine/policy/grid_safe_set.h"

#include <cmath>

#include <gtest/gtest.h>

#include "engine/policy/policy.h"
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

// binding_constraint names the rule that really excludes the next grid point: the max-step window
// from the last safe setting, the missing safe anchor, the spent risk budget, or the chance
// constraint. On the old main the anchor and budget rules were folded into step_ok, so the last
// two read "max_step" although 1.5 V lies well inside the window.
TEST(GridSafeSetTest, BindingConstraintNamesTheTrueReason) {
  const GridModel certified = LinearModel(0.9, 0.0, 0.1);  // every point is certified
  SafetyLimits l;
  l.hard_min = 0.0;
  l.max_step = 1.0;
  l.declared_safe = {0.0, 0.5, 1.0};
  // Anchor 1.0: 2.5 V (index 5) is certified but 1.5 from it, outside the window.
  SafeSet s = ComputeSafeSet(certified, l, {{1.0, 0.4}});
  EXPECT_EQ(s.allowed, (std::vector<int>{0, 1, 2, 3, 4}));
  EXPECT_FALSE(s.step_ok[5]);
  EXPECT_EQ(s.BindingConstraint(4), "max_step");
  EXPECT_EQ(s.BindingConstraint(3), "none");
  // No safe anchor: 1.5 V (index 3) is certified and within max_step of the last applied 1.0,
  // excluded only because a certified point needs a safe observation to step from.
  s = ComputeSafeSet(certified, l, {{1.0, -0.3}});
  EXPECT_EQ(s.allowed, (std::vector<int>{0, 1, 2}));
  EXPECT_TRUE(s.chance_ok[3]);
  EXPECT_TRUE(s.step_ok[3]);
  EXPECT_FALSE(s.IsAllowed(3));
  EXPECT_EQ(s.BindingConstraint(2), "no_safe_anchor");
  // The spent risk budget: the same point, now with a safe anchor.
  l.allow_certified = false;
  s = ComputeSafeSet(certified, l, {{1.0, 0.4}});
  EXPECT_EQ(s.allowed, (std::vector<int>{0, 1, 2}));
  EXPECT_TRUE(s.step_ok[3]);
  EXPECT_EQ(s.BindingConstraint(2), "risk_budget_spent");
  // Both: the budget is named, as SafeSet::ReasonCode does.
  s = ComputeSafeSet(certified, l, {{1.0, -0.3}});
  EXPECT_EQ(s.BindingConstraint(2), "risk_budget_spent");
  // The chance constraint: 1.5 V is inside the window, anchored, budget left, but not certified.
  l.allow_certified = true;
  s = ComputeSafeSet(LinearModel(0.5, -0.25, 0.1), l, {{1.0, 0.2}});  // certified up to 1.34
  EXPECT_EQ(s.allowed, (std::vector<int>{0, 1, 2}));
  EXPECT_TRUE(s.step_ok[3]);
  EXPECT_EQ(s.BindingConstraint(2), "chance");
  // The hard limit comes first.
  l.hard_max = 1.0;
  s = ComputeSafeSet(certified, l, {{1.0, -0.3}});
  EXPECT_EQ(s.BindingConstraint(2), "hard_limit");
}

// The proposal's provenance carries the same reason (AcceptGridPoint).
TEST(GridSafeSetTest, ProposalReportsTheTrueBindingConstraint) {
  const GridModel certified = LinearModel(0.9, 0.0, 0.1);
  SafetyLimits l;
  l.hard_min = 0.0;
  l.max_step = 1.0;
  l.declared_safe = {0.0, 0.5, 1.0};
  const SafeSet s = ComputeSafeSet(certified, l, {{1.0, -0.3}});
  Proposal p;
  AcceptGridPoint(certified, s, 2, 0.0, &p);
  EXPECT_EQ(p.binding_constraint, "no_safe_anchor");
  EXPECT_EQ(p.safety_basis, "declared_safe");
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

TEST(GridSafeSetTest, ConfidenceMultipliers) {
  ConfidenceOptions c;
  EXPECT_NEAR(c.Multiplier(0.05, 3), NormalQuantile(0.95), 1e-15);
  c.quantile = ConfidenceOptions::Quantile::kStudentT;
  // t quantiles: t_3(0.95) = 2.353363, t_10(0.95) = 1.812461; ν is floored at 1 (t_1 = 6.313752).
  EXPECT_NEAR(c.Multiplier(0.05, 3), 2.353363, 1e-6);
  EXPECT_NEAR(c.Multiplier(0.05, 10), 1.812461, 1e-6);
  c.student_dof_offset = -5.0;
  EXPECT_NEAR(c.Multiplier(0.05, 3), 6.313752, 1e-6);
  c = ConfidenceOptions{};
  c.quantile = ConfidenceOptions::Quantile::kGrowingBeta;
  // sqrt(2 log(n²π²/(6ε))): n = 3, ε = 0.05 → sqrt(2 log(296.09)) = 3.3727.
  EXPECT_NEAR(c.Multiplier(0.05, 3), std::sqrt(2.0 * std::log(9.0 * M_PI * M_PI / 0.3)), 1e-12);
  EXPECT_GT(c.Multiplier(0.05, 10), c.Multiplier(0.05, 3));  // grows with n
  c.beta_scale = 0.01;                                       // never below the Gaussian quantile
  EXPECT_NEAR(c.Multiplier(0.05, 3), NormalQuantile(0.95), 1e-15);
  std::string why;
  c.beta_scale = 0.0;
  EXPECT_FALSE(c.IsValid(&why));
  EXPECT_NE(why.find("beta_scale"), std::string::npos);
  SafetyLimits l;
  l.confidence = c;
  EXPECT_FALSE(l.IsValid(&why));
  c = ConfidenceOptions{};
  c.student_dof_offset = std::nan("");
  EXPECT_FALSE(c.IsValid(&why));
}

TEST(GridSafeSetTest, AWiderQuantileCertifiesLessAndTheSpecAgrees) {
  const GridModel m = LinearModel(0.5, -0.25, 0.1);  // μ − z·0.1 >= 0 ⇔ a <= 2 − 0.4 z
  SafetyLimits l;
  const History h = {{0.0, 0.4}, {0.5, 0.3}, {1.0, 0.2}};
  const SafeSet plain = ComputeSafeSet(m, l, h);  // z 1.645: a <= 1.34
  EXPECT_EQ(plain.allowed, (std::vector<int>{0, 1, 2}));
  l.confidence.quantile = ConfidenceOptions::Quantile::kGrowingBeta;  // z 3.37: a <= 0.65
  const SafeSet wide = ComputeSafeSet(m, l, h);
  EXPECT_NEAR(wide.z, l.confidence.Multiplier(0.05, 3), 1e-15);
  EXPECT_EQ(wide.allowed, (std::vector<int>{0, 1}));
  // The table the MILP is handed decides with the same z.
  EXPECT_NEAR(NormalQuantile(1.0 - wide.spec.epsilon), wide.z, 1e-9);
  EXPECT_EQ(EvaluateGridSafety(wide.spec).allowed, wide.allowed);
  // A declared point stays allowed whatever the quantile.
  l.declared_safe = {1.0};
  EXPECT_EQ(ComputeSafeSet(m, l, h).allowed, (std::vector<int>{0, 1, 2}));
}

TEST(GridSafeSetTest, MonotoneCertificationKeepsWhatAPrefixCertified) {
  gp::GaussianProcess::Options go;
  gp::Hyperparameters hp;
  hp.mean = 0.0;
  hp.length_scales = Eigen::VectorXd::Constant(1, 1.0);
  hp.signal_std = 0.5;
  hp.noise_std = 0.1;
  go.initial = hp;
  gp::GaussianProcess gp(go);
  // Good readings at 0–1 V, then a bad one at 1 V: 1.5 V was certified before the last reading.
  const History h = {{0.0, 0.6}, {0.5, 0.6}, {1.0, 0.6}, {1.0, -0.6}};
  const Eigen::VectorXd grid = Eigen::VectorXd::LinSpaced(9, 0.0, 4.0);
  auto model_after = [&](int k) {
    Eigen::MatrixXd x(k, 1);
    Eigen::VectorXd y(k);
    for (int i = 0; i < k; ++i) {
      x(i, 0) = h[static_cast<std::size_t>(i)].setting;
      y(i) = h[static_cast<std::size_t>(i)].outcome;
    }
    EXPECT_TRUE(gp.SetData(x, y).IsUsable());
    return MakeGridModel(gp, gp.Predict(grid), grid, grid);
  };
  SafetyLimits l;
  const SafeSet before = ComputeSafeSet(model_after(3), l, {h.begin(), h.begin() + 3});
  ASSERT_TRUE(before.chance_ok[3]);  // 1.5 V certified after the three good readings
  const GridModel now = model_after(4);
  const SafeSet plain = ComputeSafeSet(now, l, h);
  ASSERT_FALSE(plain.chance_ok[3]);  // not after the bad one
  l.confidence.monotone = true;
  const SafeSet mono = ComputeSafeSet(now, l, h);
  for (int g = 0; g < now.size(); ++g) {
    EXPECT_GE(mono.chance_ok[g], plain.chance_ok[g]) << g;
    EXPECT_GE(mono.chance_ok[g], before.chance_ok[g]) << g;
  }
  EXPECT_TRUE(mono.chance_ok[3]);
  EXPECT_EQ(EvaluateGridSafety(mono.spec).chance_ok, mono.chance_ok);  // the MILP's table agrees
  // Without a GP there is nothing to recompute: the plain rule.
  GridModel no_gp = now;
  no_gp.gp = nullptr;
  EXPECT_EQ(ComputeSafeSet(no_gp, l, h).chance_ok, plain.chance_ok);
}

}  // namespace
}  // namespace safetune::policy
