// What every grid policy sees: the history, the surrogate's posterior on the setting grid, the
// safety limits, and the safe set they imply.
//
// A policy chooses one setting a_g from a fixed, increasing 1-D grid (ADMETS: amplitudes in volts,
// 0.05 V apart). The surrogate (a GP fitted to the history) gives, at every grid point, the
// posterior mean μ_g and latent std σ_g of the safety outcome f (ADMETS: DS); the objective the
// optimizing policies chase is objective_scale_g · f(a_g) (ADMETS: DA = a·DS, so the scale is the
// grid itself), which keeps this folder free of any model type. A grid point is allowed when
//   safety:      declared safe by the clinician (SafetyLimits::declared_safe, declared_safe_below:
//                SafeOpt's S0), or certified by the chance constraint
//                μ_g − Φ⁻¹(1 − ε)·σ_g >= threshold       (Pr(f(a_g) >= threshold) >= 1 − ε)
//   hard limit:  hard_min <= a_g <= hard_max
//   max step:    |a_g − a_ref| <= max_step, a_ref = the last history setting whose observed
//                outcome was >= threshold (the anchor). A declared-safe point may also be within
//                max_step of the last applied setting (history.back(): where the subject is
//                now). Before any observation was safe there is no anchor: then only
//                declared-safe points may be allowed, within max_step of the last applied
//                setting (of hard_min when the history is empty, where every subject starts) —
//                docs/decisions/safety.md, "The max-step anchor".
// and the allowed set is the same for every policy (and for the MILP, which is handed
// SafeSet::spec), so that they differ only in how they pick inside it. Repeating a declared-safe
// setting is a legitimate, informative choice. When the set is empty the policy fails closed
// (SafeSet::Diagnose gives the reason, including what excludes every declared-safe setting).
//
// Usage:
//   GridModel model = MakeGridModel(gp, grid_predictor.Update(gp), grid, /*objective_scale=*/grid);
//   SafeSet safe = ComputeSafeSet(model, limits, history);
//   if (safe.allowed.empty()) return safe.Diagnose();
#pragma once

#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "engine/gp/gaussian_process.h"
#include "engine/safety/grid_safety.h"

namespace safetune::policy {

// One applied setting and the safety outcome measured there.
struct Observation {
  double setting = 0.0;
  double outcome = 0.0;
};
// Observations in the order they were made.
using History = std::vector<Observation>;

// The surrogate on the grid. Vectors all have G >= 1 entries.
struct GridModel {
  Eigen::VectorXd grid;             // settings a_g, strictly increasing, finite
  Eigen::VectorXd mean;             // posterior mean μ_g of the safety outcome
  Eigen::VectorXd std;              // latent posterior std σ_g (no observation noise), >= 0
  Eigen::VectorXd objective_scale;  // objective(a_g) = objective_scale_g · f(a_g)
  // The GP the posterior came from, for policies that condition on hypothetical observations
  // (safeopt's expanders). Not owned; must outlive the GridModel; may be null for the others.
  const gp::GaussianProcess* gp = nullptr;

  int size() const { return static_cast<int>(grid.size()); }
  // Posterior mean and std of the objective at g.
  double ObjectiveMean(int g) const { return objective_scale(g) * mean(g); }
  double ObjectiveStd(int g) const { return std::abs(objective_scale(g)) * std(g); }
  bool IsValid(std::string* why) const;
};

// Builds a GridModel from a GP and its posterior on `grid` (GridPredictor::Update or
// GaussianProcess::Predict); σ_g = sqrt(max(latent_variance, 0)). Keeps a pointer to gp.
GridModel MakeGridModel(const gp::GaussianProcess& gp, const gp::Posterior& on_grid,
                        const Eigen::VectorXd& grid, const Eigen::VectorXd& objective_scale);

// How the chance constraint's multiplier z is chosen, and whether certification is monotone
// (docs/decisions/safety.md, "Per-subject calibration"). n = the history's size (observations,
// seeds included). Every rule is applied in ComputeSafeSet, so every policy, the MILP (through
// SafeSet::spec) and the error metric's safe set see the same certified set.
struct ConfidenceOptions {
  enum class Quantile {
    kGaussian = 0,  // z = Φ⁻¹(1 − ε): the posterior's own probability (the default)
    kStudentT = 1,  // z = t_ν⁻¹(1 − ε), ν = n + student_dof_offset (at least 1): fatter
                    // tails while the data are few, → Φ⁻¹(1 − ε) as n grows
    kGrowingBeta = 2,  // SafeOpt-style z_n = max(Φ⁻¹(1 − ε), sqrt(beta_scale · 2 log(n²π²/(6ε)))):
                       // BaO's β_t with δ = ε, growing with n (a union bound over decisions)
  };
  Quantile quantile = Quantile::kGaussian;
  double student_dof_offset = 0.0;  // finite
  double beta_scale = 1.0;          // > 0, finite
  // Monotone confidence intervals (Sui et al. 2015: C_n = C_{n−1} ∩ Q_n) on the safety lower
  // bound: a point certified after any prefix of the history (at that prefix's z) stays
  // certified. The prefix posteriors are recomputed from GridModel::gp with its current
  // hyperparameters; without a gp (or with one observation) this is the plain rule.
  bool monotone = false;
  bool IsValid(std::string* why) const;
  // z for a history of n observations at per-decision risk ε in (0, 0.5].
  double Multiplier(double epsilon, int n) const;
};
// "gaussian", "student_t", "growing_beta" (the wire names of safety.confidence.rule).
std::string_view ToString(ConfidenceOptions::Quantile q);
std::optional<ConfidenceOptions::Quantile> QuantileFromString(std::string_view name);

// The session's safety specification in the units of the setting and the outcome.
struct SafetyLimits {
  double threshold = 0.0;  // safe iff outcome >= threshold
  double epsilon = 0.05;   // allowed probability of an unsafe outcome, in (0, 0.5]
  double hard_min = -std::numeric_limits<double>::infinity();
  double hard_max = std::numeric_limits<double>::infinity();
  double max_step = std::numeric_limits<double>::infinity();  // > 0, from the last safe setting
  // Declared-safe settings (SafeOpt's S0): a grid point within kDeclaredTolerance of one of
  // these, or at most declared_safe_below (NaN: no such bound), is allowed without the chance
  // constraint, still within the hard limits and the step limit. Finite; may lie off the grid
  // (then it declares nothing) or outside the hard limits (then it is excluded by them).
  std::vector<double> declared_safe;
  double declared_safe_below = std::numeric_limits<double>::quiet_NaN();
  // false: no point may be certified by the chance constraint (the session's risk budget is
  // spent, engine/safety/risk_budget.h); only declared-safe settings remain.
  bool allow_certified = true;
  ConfidenceOptions confidence;  // how ε becomes the multiplier z (default: Φ⁻¹(1 − ε))
  bool IsValid(std::string* why) const;
  // Whether a_g is declared safe.
  bool IsDeclaredSafe(double setting) const;
};

// How close a grid point must be to a declared setting to be that setting (volts for ADMETS):
// grid values are sums of floating-point steps.
inline constexpr double kDeclaredTolerance = 1e-9;

// The last history setting whose observed outcome was >= threshold; nullopt when none was.
std::optional<double> LastSafeSetting(const History& history, double threshold);

// Per grid point: which constraint families hold, and the allowed set.
struct SafeSet {
  double z = 0.0;  // ConfidenceOptions::Multiplier (Φ⁻¹(1 − ε) by default)
  double last_safe = std::numeric_limits<double>::quiet_NaN();  // NaN: no safe observation
  // Where the step limit is measured from: last_safe; without one, the last applied setting
  // (declared-safe points only), or hard_min for an empty history (NaN when that is infinite).
  double step_reference = std::numeric_limits<double>::quiet_NaN();
  // With an anchor: the last applied setting, from which declared-safe points may also be
  // reached (GridSafetySpec::declared_step_from). NaN otherwise.
  double declared_step_from = std::numeric_limits<double>::quiet_NaN();
  Eigen::VectorXd lower;        // μ_g − z·σ_g
  Eigen::VectorXd prob_safe;    // Φ((μ_g − threshold)/σ_g) (0 or 1 where σ_g = 0)
  std::vector<char> chance_ok;  // certified by the chance constraint (now, or on a prefix
                                // of the history when ConfidenceOptions::monotone)
  std::vector<char> declared;   // declared safe (SafetyLimits)
  std::vector<char> hard_ok;
  std::vector<char> step_ok;       // within the max-step window (GridSafetyTable::step_ok)
  std::vector<int> allowed;        // indices with IsAllowed, increasing
  bool risk_budget_spent = false;  // !SafetyLimits::allow_certified
  // Certified points may be used: a safe anchor exists and the risk budget is not spent. When
  // false only declared points are allowed, whatever chance_ok and step_ok say at the others.
  bool certified_allowed = true;
  GridSafetySpec spec;    // what was evaluated (the MILP is handed the same)
  GridSafetyTable table;  // engine/safety's table of spec

  // The model-safe set (declared or certified), whether or not certified points may be used now:
  // what the error metric, LAL and the posterior route call safe.
  bool IsSafe(int g) const { return declared[g] || chance_ok[g]; }
  bool IsAllowed(int g) const {
    return (declared[g] || (certified_allowed && chance_ok[g])) && hard_ok[g] && step_ok[g];
  }
  // "declared_safe", "certified" or "unconstrained" (GridSafetyTable::Basis).
  const char* Basis(int g) const { return table.Basis(g); }
  // When allowed is empty: a short code, "risk_budget_spent", "no_safe_anchor" or
  // GridSafetyTable::InfeasibleFamily()
  // (the smallest combination of "chance", "hard_limit", "max_step" that leaves nothing, e.g.
  // "hard_limit+max_step"), and a sentence for the clinician that also says what excludes every
  // declared-safe setting (or that none is declared). Empty strings otherwise.
  std::string ReasonCode() const;
  std::string Diagnose() const;
  // The constraint that stops the policy from going one grid step further from g: the rules
  // failing at the neighbours g−1 and g+1, in this order of precedence (the rules that exclude a
  // neighbour whatever the model says first):
  //   "hard_limit"         outside hard_min..hard_max;
  //   "risk_budget_spent"  not declared, and the risk budget allows no certified point;
  //   "no_safe_anchor"     not declared, and no observation was safe yet, so a certified point
  //                        has no safe setting to step from;
  //   "max_step"           outside the step window (from the last safe setting, or for declared
  //                        points also from the last applied one);
  //   "chance"             neither certified nor declared safe;
  //   "space" at the end of the grid, "none" when both neighbours are allowed.
  std::string BindingConstraint(int g) const;
};

// Preconditions: model.IsValid(), limits.IsValid().
SafeSet ComputeSafeSet(const GridModel& model, const SafetyLimits& limits, const History& history);

}  // namespace safetune::policy
