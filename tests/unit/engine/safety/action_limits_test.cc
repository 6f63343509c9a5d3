#include "engine/safety/action_limits.h"

#include <random>

#include <gtest/gtest.h>

namespace safetune {
namespace {

ActionLimits Limits() {
  ActionLimits l;
  l.steps = 3;
  l.lower = Eigen::Vector2d(-1.0, 0.0);
  l.upper = Eigen::Vector2d(1.0, 2.0);
  l.max_rate = Eigen::Vector2d(0.3, std::numeric_limits<double>::infinity());
  l.previous = Eigen::Vector2d(0.5, 1.0);
  l.last_safe = Eigen::Vector2d(0.4, 1.0);
  l.max_step = Eigen::Vector2d(0.6, 0.5);
  return l;
}

TEST(ActionLimits, ValidatesFields) {
  ActionLimits l = Limits();
  std::string why;
  EXPECT_TRUE(l.IsValid(&why)) << why;
  l.max_step.resize(0);
  EXPECT_FALSE(l.IsValid(&why));
  EXPECT_NE(why.find("max_step"), std::string::npos);
}

TEST(ActionLimits, SamplesSatisfyEveryLimitAndViolationsAreNamed) {
  const ActionLimits l = Limits();
  std::mt19937_64 rng(3);
  Eigen::VectorXd U;
  for (int i = 0; i < 1000; ++i) {
    ASSERT_TRUE(SampleWithinLimits(l, &rng, &U));
    EXPECT_LE(ActionLimitsViolation(l, U, nullptr), 0.0);
  }
  std::string which;
  U(2) = U(0) + 0.31;  // rate between step 0 and 1 of control 0 (also within max step?)
  U(2) = std::min(U(2), 1.0);
  if (std::abs(U(2) - U(0)) > 0.3) {
    EXPECT_GT(ActionLimitsViolation(l, U, &which), 0.0);
  }
  Eigen::VectorXd V = Eigen::VectorXd::Constant(6, 0.4);
  V(1) = V(3) = V(5) = 1.0;
  EXPECT_LE(ActionLimitsViolation(l, V, nullptr), 1e-15);
  V(5) = 1.6;  // beyond last_safe + max_step = 1.5, inside the box
  EXPECT_NEAR(ActionLimitsViolation(l, V, &which), 0.1, 1e-12);
  EXPECT_EQ(which, "max_step");
}

TEST(ActionLimits, ModelColumnsCarryBoxAndStep) {
  const ActionLimits l = Limits();
  MilpModel m;
  std::vector<int> cols;
  ASSERT_TRUE(AddActionVariables(l, &m, &cols));
  ASSERT_EQ(cols.size(), 6u);
  EXPECT_DOUBLE_EQ(m.variable(cols[0]).lower, 0.2);   // previous − rate
  EXPECT_DOUBLE_EQ(m.variable(cols[0]).upper, 0.8);   // previous + rate
  EXPECT_DOUBLE_EQ(m.variable(cols[2]).lower, -0.2);  // last_safe − max_step
  EXPECT_DOUBLE_EQ(m.variable(cols[3]).upper, 1.5);
  std::string why;
  EXPECT_TRUE(m.IsValid(&why)) << why;
}

}  // namespace
}  // namespace safetune
