#include "engine/safety/risk_budget.h"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace safetune {

namespace {
// Below this the budget is spent: the chance quantile would certify nothing anyway.
constexpr double kExhausted = 1e-12;
}  // namespace

bool RiskBudget::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(session_risk > 0.0 && session_risk <= 0.5)) return fail("session_risk must be in (0, 0.5]");
  if (planned_steps < 1) return fail("planned_steps must be >= 1");
  if (!(epsilon > 0.0 && epsilon <= 0.5)) return fail("epsilon must be in (0, 0.5]");
  return true;
}

RiskStep NextRiskStep(const RiskBudget& budget, double spent, int suggestions) {
  assert(budget.IsValid(nullptr) && spent >= 0.0 && suggestions >= 0);
  RiskStep s;
  s.spent = spent;
  s.left = std::max(0.0, budget.session_risk - spent);
  const int remaining = std::max(1, budget.planned_steps - suggestions);
  s.epsilon = std::min(budget.epsilon, s.left / static_cast<double>(remaining));
  s.exhausted = !(s.epsilon > kExhausted);
  if (s.exhausted) s.epsilon = 0.0;
  return s;
}

}  // namespace safetune
