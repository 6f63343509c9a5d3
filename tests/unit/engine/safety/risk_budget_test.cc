#include "engine/safety/risk_budget.h"

#include <gtest/gtest.h>

namespace safetune {
namespace {

// All suggestions certified: exactly Bonferroni, δ/M each, and Σ ε_t = δ after M.
TEST(RiskBudget, AllCertifiedIsBonferroni) {
  RiskBudget b;
  b.session_risk = 0.03;
  b.planned_steps = 15;
  b.epsilon = 0.05;
  double spent = 0.0;
  for (int t = 0; t < 15; ++t) {
    const RiskStep s = NextRiskStep(b, spent, t);
    ASSERT_FALSE(s.exhausted);
    EXPECT_NEAR(s.epsilon, 0.002, 1e-15) << t;
    EXPECT_NEAR(s.left, 0.03 - spent, 1e-15);
    spent += s.epsilon;
  }
  EXPECT_NEAR(spent, 0.03, 1e-12);
  const RiskStep after = NextRiskStep(b, spent, 15);
  EXPECT_TRUE(after.exhausted);
  EXPECT_EQ(after.epsilon, 0.0);
}

// Declared-safe suggestions spend nothing; what they leave is spread over the remaining steps,
// and the sum over certified suggestions never exceeds δ, however long the session runs.
TEST(RiskBudget, DeclaredSuggestionsLeaveTheBudgetForLaterAndTheSumStaysBelowDelta) {
  RiskBudget b;
  b.session_risk = 0.03;
  b.planned_steps = 10;
  b.epsilon = 0.05;
  double spent = 0.0;
  for (int t = 0; t < 40; ++t) {
    const RiskStep s = NextRiskStep(b, spent, t);
    const bool declared = t < 5 || t % 3 == 0;
    if (t == 5) {
      EXPECT_NEAR(s.epsilon, 0.006, 1e-15) << "5 unspent steps: 0.03 over the 5 left";
    }
    if (!declared) spent += s.epsilon;
    EXPECT_LE(spent, 0.03 + 1e-15) << t;
  }
  // Past the planned steps the first certified suggestion may spend what is left; then nothing.
  EXPECT_NEAR(spent, 0.03, 1e-12);
  EXPECT_TRUE(NextRiskStep(b, spent, 40).exhausted);
}

TEST(RiskBudget, CappedByThePerDecisionEpsilonAndValidated) {
  RiskBudget b;
  b.session_risk = 0.5;
  b.planned_steps = 2;
  b.epsilon = 0.05;
  EXPECT_EQ(NextRiskStep(b, 0.0, 0).epsilon, 0.05);
  std::string why;
  EXPECT_TRUE(b.IsValid(&why));
  b.planned_steps = 0;
  EXPECT_FALSE(b.IsValid(&why));
  EXPECT_NE(why.find("planned_steps"), std::string::npos);
  b.planned_steps = 2;
  b.session_risk = 0.0;
  EXPECT_FALSE(b.IsValid(&why));
  EXPECT_NE(why.find("session_risk"), std::string::npos);
}

}  // namespace
}  // namespace safetune
