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

}  // namespace
}  // namespace safetune::policy
