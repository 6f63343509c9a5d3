#include "engine/policy/grid_safe_set.h"

#include <cmath>

#include "engine/policy/normal_quantile.h"

namespace safetune::policy {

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
  return true;
}

std::optional<double> LastSafeSetting(const History& history, double threshold) {
  for (auto it = history.rbegin(); it != history.rend(); ++it) {
    if (it->outcome >= threshold) return it->setting;
  }
  return std::nullopt;
}

SafeSet ComputeSafeSet(const GridModel& model, const SafetyLimits& limits,
                       const History& history) {
  const int g_count = model.size();
  SafeSet s;
  s.z = StandardNormalQuantile(1.0 - limits.epsilon);
  const std::optional<double> anchor = LastSafeSetting(history, limits.threshold);
  if (anchor) s.last_safe = *anchor;
  s.lower = model.mean - s.z * model.std;
  s.prob_safe.resize(g_count);
  s.chance_ok.assign(g_count, 0);
  s.hard_ok.assign(g_count, 0);
  s.step_ok.assign(g_count, 0);
  for (int g = 0; g < g_count; ++g) {
    const double a = model.grid(g);
    const double sd = model.std(g);
    const double gap = model.mean(g) - limits.threshold;
    s.prob_safe(g) = sd > 0.0 ? StandardNormalCdf(gap / sd) : (gap >= 0.0 ? 1.0 : 0.0);
    s.chance_ok[g] = s.lower(g) >= limits.threshold;
    s.hard_ok[g] = a >= limits.hard_min && a <= limits.hard_max;
    s.step_ok[g] = anchor.has_value() && std::abs(a - *anchor) <= limits.max_step + 1e-12;
    if (s.IsAllowed(g)) s.allowed.push_back(g);
  }
  return s;
}

std::string SafeSet::ReasonCode() const {
  if (!allowed.empty()) return "";
  if (std::isnan(last_safe)) return "no_safe_anchor";
  // A family "explains" the empty set on its own when no grid point passes it.
  auto none_pass = [](const std::vector<char>& ok) {
    for (char c : ok) {
      if (c) return false;
    }
    return true;
  };
  std::string code;
  auto add = [&code](const char* name) { code += (code.empty() ? "" : "+") + std::string(name); };
  if (none_pass(chance_ok)) add("chance");
  if (none_pass(hard_ok)) add("hard_limit");
  if (none_pass(step_ok)) add("max_step");
  if (!code.empty()) return code;
  // Every family passes somewhere, but never all at once: name the families that fail somewhere.
  bool chance = false, hard = false, step = false;
  for (std::size_t g = 0; g < chance_ok.size(); ++g) {
    chance = chance || !chance_ok[g];
    hard = hard || !hard_ok[g];
    step = step || !step_ok[g];
  }
  if (chance) add("chance");
  if (hard) add("hard_limit");
  if (step) add("max_step");
  return code;
}

std::string SafeSet::Diagnose() const {
  const std::string code = ReasonCode();
  if (code.empty()) return "";
  if (code == "no_safe_anchor") {
    return "no observation so far had an outcome >= threshold, so the maximum step has no safe "
           "setting to start from; apply a known-safe seed setting first";
  }
  if (code == "chance") {
    return "no grid setting meets the chance constraint Pr(outcome >= threshold) >= 1 - epsilon "
           "under the current model";
  }
  if (code == "hard_limit") return "no grid setting lies inside [hard_min, hard_max]";
  if (code == "max_step") {
    return "no grid setting lies within max_step of the last safe setting";
  }
  return "no grid setting meets all constraints at once (" + code +
         "): each candidate fails at least one of them";
}

std::string SafeSet::BindingConstraint(int g) const {
  const int n = static_cast<int>(chance_ok.size());
  bool hard = false, step = false, chance = false, space = false;
  for (int nb : {g - 1, g + 1}) {
    if (nb < 0 || nb >= n) {
      space = true;
      continue;
    }
    hard = hard || !hard_ok[nb];
    step = step || !step_ok[nb];
    chance = chance || !chance_ok[nb];
  }
  if (hard) return "hard_limit";
  if (step) return "max_step";
  if (chance) return "chance";
  if (space) return "space";
  return "none";
}

}  // namespace safetune::policy
