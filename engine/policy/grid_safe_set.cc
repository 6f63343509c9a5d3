#include "engine/policy/grid_safe_set.h"

#include <algorithm>
#include <cmath>

#include <boost/math/distributions/students_t.hpp>

#include "engine/safety/normal.h"

namespace safetune::policy {

namespace {

// σ = 0 (a noise-free model at a data point) is decided by the mean: Φ(gap / 1e-300) is 0 or 1.
constexpr double kMinStd = 1e-300;
// Grid values are sums of floating-point steps; a point exactly max_step away stays allowed.
constexpr double kStepTolerance = 1e-12;

// Monotone certification: the points certified after some proper prefix of the history (at that
// prefix's multiplier), with the hyperparameters of model.gp. Empty when that cannot apply.
std::vector<char> CertifiedOnPrefixes(const GridModel& model, const SafetyLimits& limits,
                                      const History& history) {
  std::vector<char> out;
  const int n = static_cast<int>(history.size());
  if (model.gp == nullptr || n < 2 || model.gp->input_dim() != 1) return out;
  out.assign(static_cast<std::size_t>(model.size()), 0);
  const Eigen::MatrixXd x_grid = model.grid;
  for (int k = 1; k < n; ++k) {
    Eigen::MatrixXd x(k, 1);
    Eigen::VectorXd y(k);
    for (int i = 0; i < k; ++i) {
      x(i, 0) = history[static_cast<std::size_t>(i)].setting;
      y(i) = history[static_cast<std::size_t>(i)].outcome;
    }
    gp::GaussianProcess prefix = *model.gp;
    if (!prefix.SetData(x, y).IsUsable())
      continue;  // a prefix that cannot be conditioned adds nothing
    const gp::Posterior p = prefix.Predict(x_grid);
    const double z = limits.confidence.Multiplier(limits.epsilon, k);
    for (int g = 0; g < model.size(); ++g) {
      const double sd = std::sqrt(std::max(p.latent_variance(g), 0.0));
      if (p.mean(g) - z * sd >= limits.threshold) out[static_cast<std::size_t>(g)] = 1;
    }
  }
  return out;
}

}  // namespace

bool ConfidenceOptions::IsValid(std::string* why) const {
  switch (quantile) {
    case Quantile::kGaussian:
    case Quantile::kStudentT:
    case Quantile::kGrowingBeta: break;
    default: *why = "confidence.quantile must be gaussian, student_t or growing_beta"; return false;
  }
  if (!std::isfinite(student_dof_offset)) {
    *why = "confidence.student_dof_offset must be finite";
    return false;
  }
  if (!(beta_scale > 0.0 && std::isfinite(beta_scale))) {
    *why = "confidence.beta_scale must be finite and > 0";
    return false;
  }
  return true;
}

std::string_view ToString(ConfidenceOptions::Quantile q) {
  switch (q) {
    case ConfidenceOptions::Quantile::kGaussian: return "gaussian";
    case ConfidenceOptions::Quantile::kStudentT: return "student_t";
    case ConfidenceOptions::Quantile::kGrowingBeta: return "growing_beta";
  }
  return "unknown";
}

std::optional<ConfidenceOptions::Quantile> QuantileFromString(std::string_view name) {
  for (ConfidenceOptions::Quantile q :
       {ConfidenceOptions::Quantile::kGaussian, ConfidenceOptions::Quantile::kStudentT,
        ConfidenceOptions::Quantile::kGrowingBeta}) {
    if (ToString(q) == name) return q;
  }
  return std::nullopt;
}

double ConfidenceOptions::Multiplier(double epsilon, int n) const {
  const double gaussian = NormalQuantile(1.0 - epsilon);
  switch (quantile) {
    case Quantile::kGaussian: return gaussian;
    case Quantile::kStudentT: {
      const double nu = std::max(1.0, static_cast<double>(n) + student_dof_offset);
      return boost::math::quantile(boost::math::students_t_distribution<double>(nu), 1.0 - epsilon);
    }
    case Quantile::kGrowingBeta: {
      const double t = std::max(1.0, static_cast<double>(n));
      const double beta = 2.0 * std::log(t * t * M_PI * M_PI / (6.0 * epsilon));
      return std::max(gaussian, std::sqrt(beta_scale * std::max(beta, 0.0)));
    }
  }
  return gaussian;
}

bool GridModel::IsValid(std::string* why) const {
  const Eigen::Index g = grid.size();
  if (g < 1) {
    *why = "grid must have at least one point";
    return false;
  }
  if (mean.size() != g || std.size() != g || objective_scale.size() != g) {
    *why = "mean, std and objective_scale must have one entry per grid point";
    return false;
  }
  for (Eigen::Index i = 0; i < g; ++i) {
    if (!std::isfinite(grid(i)) || !std::isfinite(mean(i)) || !std::isfinite(std(i)) ||
        !std::isfinite(objective_scale(i))) {
      *why = "grid, mean, std and objective_scale must be finite";
      return false;
    }
    if (std(i) < 0.0) {
      *why = "std must be >= 0";
      return false;
    }
    if (i > 0 && !(grid(i) > grid(i - 1))) {
      *why = "grid must be strictly increasing";
      return false;
    }
  }
  return true;
}

GridModel MakeGridModel(const gp::GaussianProcess& gp, const gp::Posterior& on_grid,
                        const Eigen::VectorXd& grid, const Eigen::VectorXd& objective_scale) {
  GridModel m;
  m.grid = grid;
  m.mean = on_grid.mean;
  m.std = on_grid.latent_variance.cwiseMax(0.0).cwiseSqrt();
  m.objective_scale = objective_scale;
  m.gp = &gp;
  return m;
}

bool SafetyLimits::IsValid(std::string* why) const {
  if (!std::isfinite(threshold)) {
    *why = "threshold must be finite";
    return false;
  }
  if (!(epsilon > 0.0 && epsilon <= 0.5)) {
    *why = "epsilon must be in (0, 0.5]";
    return false;
  }
  if (std::isnan(hard_min) || std::isnan(hard_max) || !(hard_min <= hard_max)) {
    *why = "hard_min must be <= hard_max";
    return false;
  }
  if (!(max_step > 0.0)) {
    *why = "max_step must be > 0";
    return false;
  }
  for (double a : declared_safe) {
    if (!std::isfinite(a)) {
      *why = "declared_safe settings must be finite";
      return false;
    }
  }
  if (std::isinf(declared_safe_below)) {
    *why = "declared_safe_below must be finite or NaN";
    return false;
  }
  return confidence.IsValid(why);
}

bool SafetyLimits::IsDeclaredSafe(double setting) const {
  if (!std::isnan(declared_safe_below) && setting <= declared_safe_below + kDeclaredTolerance)
    return true;
  for (double a : declared_safe)
    if (std::abs(setting - a) <= kDeclaredTolerance) return true;
  return false;
}

std::optional<double> LastSafeSetting(const History& history, double threshold) {
  for (auto it = history.rbegin(); it != history.rend(); ++it) {
    if (it->outcome >= threshold) return it->setting;
  }
  return std::nullopt;
}

SafeSet ComputeSafeSet(const GridModel& model, const SafetyLimits& limits, const History& history) {
  const int g_count = model.size();
  SafeSet s;
  s.z = limits.confidence.Multiplier(limits.epsilon, static_cast<int>(history.size()));
  s.lower = model.mean - s.z * model.std;
  const std::optional<double> anchor = LastSafeSetting(history, limits.threshold);
  if (anchor) {
    s.last_safe = *anchor;
    s.step_reference = *anchor;
    // Declared-safe points may also be reached from where the subject is now.
    s.declared_step_from = history.back().setting;
  } else if (!history.empty()) {
    // No safe observation yet: certified points have no safe setting to step from, and only the
    // declared-safe ones may be allowed, within max_step of where the subject was last stimulated.
    s.step_reference = history.back().setting;
  } else if (std::isfinite(limits.hard_min)) {
    s.step_reference = limits.hard_min;  // nothing applied yet: every subject starts there
  }
  // The shared grid form of the chance constraint and hard limits (engine/safety), so that these
  // policies and the MILP policy decide the same allowed set.
  GridSafetySpec& spec = s.spec;
  spec.grid = model.grid;
  spec.mu = model.mean;
  spec.sigma = model.std.cwiseMax(kMinStd);
  spec.threshold = limits.threshold;
  // The multiplier as the spec's ε (Φ⁻¹(1 − ε) = z), exact for the default rule.
  spec.epsilon = limits.confidence.quantile == ConfidenceOptions::Quantile::kGaussian
                     ? limits.epsilon
                     : NormalCdf(-s.z);
  if (limits.confidence.monotone) {
    spec.certified_earlier = CertifiedOnPrefixes(model, limits, history);
  }
  spec.hard_min = limits.hard_min;
  spec.hard_max = limits.hard_max;
  spec.last_safe = s.step_reference;
  spec.declared_step_from = s.declared_step_from;
  spec.max_step = limits.max_step + kStepTolerance;
  spec.certified_allowed = anchor.has_value() && limits.allow_certified;
  s.risk_budget_spent = !limits.allow_certified;
  if (!limits.declared_safe.empty() || !std::isnan(limits.declared_safe_below)) {
    spec.declared_safe.assign(static_cast<std::size_t>(g_count), 0);
    for (int g = 0; g < g_count; ++g)
      spec.declared_safe[static_cast<std::size_t>(g)] = limits.IsDeclaredSafe(model.grid(g));
  }
  s.table = EvaluateGridSafety(spec);
  s.prob_safe = s.table.prob_safe;
  s.chance_ok = s.table.chance_ok;
  s.declared = s.table.declared;
  s.hard_ok = s.table.hard_ok;
  s.step_ok = s.table.step_ok;
  s.certified_allowed = s.table.certified_allowed;
  s.allowed = s.table.allowed;
  return s;
}

std::string SafeSet::ReasonCode() const {
  if (!allowed.empty()) return "";
  if (risk_budget_spent) return "risk_budget_spent";
  if (std::isnan(last_safe)) return "no_safe_anchor";
  return table.InfeasibleFamily();
}

std::string SafeSet::Diagnose() const {
  if (!allowed.empty()) return "";
  if (risk_budget_spent) {
    return "the session's risk budget (safety.session_risk) is spent, so only declared-safe "
           "settings may be suggested; " +
           table.DeclaredDiagnosis();
  }
  if (std::isnan(last_safe)) {
    return "no observation so far had an outcome >= threshold, so the maximum step has no safe "
           "setting to start from and only declared-safe settings may be suggested; " +
           table.DeclaredDiagnosis();
  }
  return table.Diagnose();
}

std::string SafeSet::BindingConstraint(int g) const {
  const int n = static_cast<int>(chance_ok.size());
  bool hard = false, uncertifiable = false, step = false, chance = false, space = false;
  for (int nb : {g - 1, g + 1}) {
    if (nb < 0 || nb >= n) {
      space = true;
      continue;
    }
    hard = hard || !hard_ok[nb];
    uncertifiable = uncertifiable || (!declared[nb] && !certified_allowed);
    step = step || !step_ok[nb];
    chance = chance || !IsSafe(nb);
  }
  if (hard) return "hard_limit";
  // The same precedence as ReasonCode: a spent budget, then the missing anchor.
  if (uncertifiable) return risk_budget_spent ? "risk_budget_spent" : "no_safe_anchor";
  if (step) return "max_step";
  if (chance) return "chance";
  if (space) return "space";
  return "none";
}

}  // namespace safetune::policy
