// A per-session risk budget: how much of a total probability δ of an unsafe suggestion the next
// suggestion may spend (the paper's "97 % likelihood that seizures will not occur" is δ = 0.03
// over a session, not a per-decision ε).
//
// Every suggestion the chance constraint certifies at level ε_t is unsafe with probability at
// most ε_t under the model, so by the union bound the session's certified suggestions are all
// safe with probability at least 1 − Σ ε_t. The budget keeps Σ ε_t <= δ:
//   ε_t = min(ε, (δ − spent) / max(1, M − t))
// with M the planned number of suggestions, t the number already made (counted suggestions) and
// spent the sum of ε over those of them that were certified. Declared-safe suggestions spend
// nothing (their safety is the clinician's declaration, not the model's chance constraint, so
// they add no term to the union bound); what they leave unspent is spread over the remaining
// planned steps. If every suggestion is certified this is exactly Bonferroni, ε_t = δ/M; after
// M suggestions (or once δ is spent) nothing is left and only declared-safe settings remain
// (docs/decisions/safety.md, "The risk budget").
//
// Usage:
//   RiskBudget b;  b.session_risk = 0.03;  b.planned_steps = 15;  b.epsilon = 0.05;
//   RiskStep s = NextRiskStep(b, /*spent=*/0.004, /*suggestions=*/2);
//   if (s.exhausted) { only declared-safe settings } else { certify at s.epsilon }
#pragma once

#include <string>

namespace safetune {

struct RiskBudget {
  double session_risk = 0.03;  // δ, in (0, 0.5]
  int planned_steps = 15;      // M >= 1
  double epsilon = 0.05;       // the per-decision cap, in (0, 0.5]
  bool IsValid(std::string* why) const;
};

struct RiskStep {
  double epsilon = 0.0;    // ε_t for the next certified suggestion (0 when exhausted)
  double spent = 0.0;      // before this suggestion
  double left = 0.0;       // δ − spent, >= 0
  bool exhausted = false;  // nothing (more than 1e-12) left: no certified suggestion
};

// Preconditions: budget.IsValid(), spent >= 0, suggestions >= 0.
RiskStep NextRiskStep(const RiskBudget& budget, double spent, int suggestions);

}  // namespace safetune
