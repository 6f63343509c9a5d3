#include "engine/safety/grid_safety.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdio>

#include "engine/safety/normal.h"

namespace safetune {

bool GridSafetySpec::IsValid(std::string* why) const {
  auto fail = [&](const char* msg) {
    if (why) *why = msg;
    return false;
  };
  if (grid.size() < 1) return fail("grid must have at least one point");
  if (mu.size() != grid.size()) return fail("mu must have one entry per grid point");
  if (sigma.size() != grid.size()) return fail("sigma must have one entry per grid point");
  if (!grid.allFinite() || !mu.allFinite() || !sigma.allFinite())
    return fail("grid, mu and sigma must be finite");
  if (!(sigma.minCoeff() > 0.0)) return fail("sigma must be > 0 everywhere");
  if (!std::isfinite(threshold)) return fail("threshold must be finite");
  if (!(epsilon > 0.0 && epsilon < 1.0)) return fail("epsilon must be in (0, 1)");
  if (std::isnan(hard_min) || std::isnan(hard_max) || hard_min > hard_max)
    return fail("hard_min must be <= hard_max");
  if (!(max_step >= 0.0)) return fail("max_step must be >= 0");
  if (std::isinf(last_safe)) return fail("last_safe must be finite or NaN");
  if (std::isinf(declared_step_from)) return fail("declared_step_from must be finite or NaN");
  if (!declared_safe.empty() && declared_safe.size() != static_cast<std::size_t>(grid.size()))
    return fail("declared_safe must be empty or have one entry per grid point");
  if (!certified_earlier.empty() &&
      certified_earlier.size() != static_cast<std::size_t>(grid.size()))
    return fail("certified_earlier must be empty or have one entry per grid point");
  return true;
}

GridSafetyTable EvaluateGridSafety(const GridSafetySpec& spec) {
  assert(spec.IsValid(nullptr));
  const int G = static_cast<int>(spec.grid.size());
  GridSafetyTable t;
  t.chance_ok.assign(G, 0);
  t.declared.assign(G, 0);
  t.hard_ok.assign(G, 0);
  t.step_ok.assign(G, 0);
  t.prob_safe.resize(G);
  t.chance_constraint = spec.chance_constraint;
  t.step_anchor = spec.last_safe;
  t.declared_step_from = spec.declared_step_from;
  t.max_step = spec.max_step;
  t.certified_allowed = spec.certified_allowed;
  auto within = [&](double a, double from) {
    return !std::isnan(from) && std::abs(a - from) <= spec.max_step;
  };
  const double z = NormalQuantile(1.0 - spec.epsilon);
  for (int g = 0; g < G; ++g) {
    const double a = spec.grid(g);
    if (spec.chance_constraint) {
      t.prob_safe(g) = NormalCdf((spec.mu(g) - spec.threshold) / spec.sigma(g));
      t.chance_ok[g] = spec.mu(g) - z * spec.sigma(g) >= spec.threshold ||
                       (!spec.certified_earlier.empty() && spec.certified_earlier[g] != 0);
    } else {
      t.prob_safe(g) = 1.0;
      t.chance_ok[g] = 1;
    }
    t.declared[g] = !spec.declared_safe.empty() && spec.declared_safe[g] != 0;
    if (t.declared[g]) t.declared_settings.push_back(a);
    t.hard_ok[g] = a >= spec.hard_min && a <= spec.hard_max;
    t.step_ok[g] = std::isnan(spec.last_safe) || within(a, spec.last_safe) ||
                   (t.declared[g] && within(a, spec.declared_step_from));
    if (t.IsAllowed(g)) t.allowed.push_back(g);
  }
  return t;
}

const char* GridSafetyTable::Basis(int g) const {
  if (declared[g]) return "declared_safe";
  return chance_constraint ? "certified" : "unconstrained";
}

namespace {

bool Any(const GridSafetyTable& t, bool chance, bool hard, bool step) {
  for (std::size_t g = 0; g < t.chance_ok.size(); ++g)
    if ((!chance || t.SafetyUsable(static_cast<int>(g))) && (!hard || t.hard_ok[g]) &&
        (!step || t.step_ok[g]))
      return true;
  return false;
}

std::string Volts(const std::vector<double>& v) {
  std::string out;
  const std::size_t shown = std::min<std::size_t>(v.size(), 6);
  for (std::size_t i = 0; i < shown; ++i) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%s%.6g", i == 0 ? "" : ", ", v[i]);
    out += buf;
  }
  if (v.size() > shown) out += ", ... (" + std::to_string(v.size()) + " in all)";
  return out;
}

}  // namespace

std::string GridSafetyTable::InfeasibleFamily() const {
  if (!allowed.empty()) return "";
  // Smallest combination of families that already leaves nothing.
  if (!Any(*this, true, false, false)) return "chance";
  if (!Any(*this, false, true, false)) return "hard_limit";
  if (!Any(*this, false, false, true)) return "max_step";
  if (!Any(*this, false, true, true)) return "hard_limit+max_step";
  if (!Any(*this, true, false, true)) return "chance+max_step";
  if (!Any(*this, true, true, false)) return "chance+hard_limit";
  return "chance+hard_limit+max_step";
}

std::string GridSafetyTable::DeclaredDiagnosis() const {
  if (declared_settings.empty()) {
    return "no setting is declared safe (safety.safe_settings is empty and safety.safe_below is "
           "null)";
  }
  std::vector<double> inside;  // declared and inside the hard limits
  std::size_t k = 0;           // index of g among the declared points
  for (std::size_t g = 0; g < declared.size(); ++g) {
    if (!declared[g]) continue;
    const double a = declared_settings[k++];
    if (!hard_ok[g]) continue;
    if (step_ok[g]) return "";  // allowed
    inside.push_back(a);
  }
  // step_anchor is finite here: without one, step_ok holds at every declared point.
  if (inside.empty())
    return "the hard limits exclude every declared-safe setting (" + Volts(declared_settings) + ")";
  char buf[200];
  if (std::isnan(declared_step_from) || declared_step_from == step_anchor) {
    std::snprintf(buf, sizeof buf, "farther than max_step (%.6g) from %.6g", max_step, step_anchor);
  } else {
    std::snprintf(buf, sizeof buf,
                  "farther than max_step (%.6g) from both the last safe setting %.6g and the last "
                  "applied setting %.6g",
                  max_step, step_anchor, declared_step_from);
  }
  return "every declared-safe setting inside the hard limits (" + Volts(inside) + ") is " + buf;
}

std::string GridSafetyTable::Diagnose() const {
  const std::string f = InfeasibleFamily();
  if (f.empty()) return "";
  const std::string declared_part = "; " + DeclaredDiagnosis();
  if (f == "chance") {
    int best = 0;
    for (int g = 1; g < prob_safe.size(); ++g)
      if (prob_safe(g) > prob_safe(best)) best = g;
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  "no grid point satisfies the chance constraint (highest probability of safety "
                  "%.4g at grid index %d)",
                  prob_safe(best), best);
    return buf + declared_part;
  }
  if (f == "hard_limit") return "no grid point lies within the hard limits";
  if (f == "max_step")
    return "no grid point lies within max_step of the last safe setting" + declared_part;
  if (f == "hard_limit+max_step")
    return "no grid point lies both within the hard limits and within max_step of the last safe "
           "setting" +
           declared_part;
  if (f == "chance+max_step")
    return "no grid point satisfies the chance constraint within max_step of the last safe "
           "setting" +
           declared_part;
  if (f == "chance+hard_limit")
    return "no grid point satisfies the chance constraint within the hard limits" + declared_part;
  return "no grid point satisfies the chance constraint within the hard limits and within "
         "max_step of the last safe setting" +
         declared_part;
}

}  // namespace safetune
