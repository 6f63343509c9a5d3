// The one-hot grid form of the chance constraint (ADMETS, horizon T = 0; algorithm.md §3).
//
// The action is one setting a chosen from a grid a_1..a_G by one-hot binaries b_g. The GP
// posterior of the safety outcome at each grid point is N(μ_g, σ_g²); the subject is safe iff
// the outcome is >= threshold. Then
//   Pr(safe at a_g) >= 1 − ε   ⇔   μ_g − Φ⁻¹(1 − ε)·σ_g >= threshold        (exact at grid points)
// so the chance constraint is "b_g = 0" wherever that fails, and the probability-of-safety term
// of the objective, Σ_g b_g Φ((μ_g − threshold)/σ_g), is exactly linear in b. The clinician's
// hard limits (hard_min <= a <= hard_max, |a − a_last_safe| <= max_step) are also decided per
// grid point. EvaluateGridSafety computes all of that as a table; when no grid point survives,
// Diagnose() names the constraint family that empties the set (fail closed, with the reason).
//
// Declared-safe settings (SafeOpt's S0; docs/decisions/safety.md): grid points the clinician
// declared safe are allowed without the chance constraint — still within the hard limits and the
// step limit. The chance constraint governs every other point. A grid point is therefore allowed
// iff  (declared_g or (certified_allowed and μ_g − z σ_g >= threshold)) and hard_ok_g and
// step_ok_g, where certified_allowed (false without a safe anchor or with a spent risk budget) and
// the step window are separate rules, so a diagnosis can name the one that binds. The probability
// term of the objective keeps the model's Φ_g at declared points too: a declaration widens what is
// allowed, not what is rewarded.
//
// Usage:
//   GridSafetySpec spec;  spec.grid = ...; spec.mu = ...; spec.sigma = ...; spec.threshold = 0.5;
//   spec.epsilon = 0.05;  spec.last_safe = 1.2;  spec.max_step = 0.3;
//   GridSafetyTable t = EvaluateGridSafety(spec);
//   if (t.allowed.empty()) return t.Diagnose();
#pragma once

#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace safetune {

struct GridSafetySpec {
  Eigen::VectorXd grid;    // candidate settings a_g (units of the setting, e.g. volts), size G >= 1
  Eigen::VectorXd mu;      // posterior mean of the safety outcome at a_g, size G
  Eigen::VectorXd sigma;   // posterior std at a_g, size G, every entry > 0
  double threshold = 0.0;  // safe iff outcome >= threshold
  double epsilon = 0.05;   // allowed probability of being unsafe, in (0, 1)
  double hard_min = -std::numeric_limits<double>::infinity();
  double hard_max = std::numeric_limits<double>::infinity();
  double last_safe = std::numeric_limits<double>::quiet_NaN();  // NaN = no step limit
  double max_step = std::numeric_limits<double>::infinity();    // >= 0, used with last_safe
  // false: no chance constraint (the meta policy's "unconstrained" variant): every grid point
  // passes that family and the probability term is 1 everywhere; the hard limits still apply.
  bool chance_constraint = true;
  // Declared-safe grid points: empty (none declared) or one entry per grid point, non-zero where
  // the clinician declared a_g safe. Such a point needs no chance constraint; it still needs the
  // hard limits and the step limit.
  std::vector<char> declared_safe;
  // false: only declared-safe points may be allowed, whatever the chance constraint says at the
  // others — no observation was safe yet, so a certified point has no safe setting to step from
  // (policy::ComputeSafeSet). last_safe then bounds the declared points' step only.
  bool certified_allowed = true;
  // A second point the declared-safe points' step limit is measured from (the last applied
  // setting, where the subject is now): a declared point passes the step family when within
  // max_step of last_safe or of this one. NaN: none. Certified points only step from last_safe.
  double declared_step_from = std::numeric_limits<double>::quiet_NaN();
  // Points certified earlier (monotone confidence intervals, policy::ConfidenceOptions): empty,
  // or one entry per grid point, non-zero where the chance family holds whatever μ_g and σ_g
  // say now. Ignored without the chance constraint.
  std::vector<char> certified_earlier;
  bool IsValid(std::string* why) const;
};

struct GridSafetyTable {
  std::vector<char> chance_ok;  // μ_g − Φ⁻¹(1−ε)σ_g >= threshold, or certified_earlier (all 1
                                // without the constraint)
  std::vector<char> declared;  // declared safe (spec.declared_safe; all 0 when none declared)
  std::vector<char> hard_ok;   // hard_min <= a_g <= hard_max
  // The step window only: |a_g − last_safe| <= max_step (true when no last_safe; at declared
  // points also true within max_step of spec.declared_step_from). Whether certified points may be
  // used at all is certified_allowed, a separate rule.
  std::vector<char> step_ok;
  Eigen::VectorXd prob_safe;      // Φ((μ_g − threshold)/σ_g) (all 1 without the constraint)
  std::vector<int> allowed;       // indices with IsAllowed(g), increasing
  bool chance_constraint = true;  // spec.chance_constraint
  std::vector<double> declared_settings;  // a_g of the declared points, increasing (diagnosis)
  double step_anchor = std::numeric_limits<double>::quiet_NaN();         // spec.last_safe
  double declared_step_from = std::numeric_limits<double>::quiet_NaN();  // spec's
  double max_step = std::numeric_limits<double>::infinity();             // spec.max_step
  // spec.certified_allowed: false when only declared points may be used (no safe anchor, or a
  // spent risk budget), whatever chance_ok and step_ok say at the others.
  bool certified_allowed = true;

  // The safety family holds: declared safe, or certified by the chance constraint (the model's
  // view, whether or not certified points may be used now).
  bool IsSafe(int g) const { return declared[g] || chance_ok[g]; }
  // The safety family as this decision may use it: declared, or certified while certified points
  // are allowed.
  bool SafetyUsable(int g) const { return declared[g] || (certified_allowed && chance_ok[g]); }
  bool IsAllowed(int g) const { return SafetyUsable(g) && hard_ok[g] && step_ok[g]; }
  // How an allowed point is safe: "declared_safe" (declared, whether or not also certified),
  // "certified" (passes the chance constraint), "unconstrained" (neither: the chance constraint
  // is off).
  const char* Basis(int g) const;
  // Short code of the family that leaves no grid point ("chance", "hard_limit", "max_step",
  // "hard_limit+max_step", "chance+max_step", "chance+hard_limit", "chance+hard_limit+max_step";
  // "chance" is the safety family: a point passes it when SafetyUsable) and a
  // sentence for the clinician, which also says what excludes every declared-safe setting (or
  // that none is declared); both empty when allowed is not empty.
  std::string InfeasibleFamily() const;
  std::string Diagnose() const;
  // The part of Diagnose() about the declared-safe settings: "no setting is declared safe", or
  // which limits exclude every one of them; empty when one of them is allowed.
  std::string DeclaredDiagnosis() const;
};

// Precondition: spec.IsValid().
GridSafetyTable EvaluateGridSafety(const GridSafetySpec& spec);

}  // namespace safetune
