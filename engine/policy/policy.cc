#include "engine/policy/policy.h"

#include <cassert>
#include <cstdio>

#include "engine/policy/baselines.h"

namespace safetune::policy {

std::string_view ToString(ProposalStatus s) {
  switch (s) {
    case ProposalStatus::kOk: return "ok";
    case ProposalStatus::kNoSafeSetting: return "no_safe_setting";
    case ProposalStatus::kInvalidInput: return "invalid_input";
    case ProposalStatus::kSolverError: return "solver_error";
  }
  return "unknown";
}

std::optional<ProposalStatus> ProposalStatusFromString(std::string_view name) {
  for (ProposalStatus s : {ProposalStatus::kOk, ProposalStatus::kNoSafeSetting,
                           ProposalStatus::kInvalidInput, ProposalStatus::kSolverError}) {
    if (ToString(s) == name) return s;
  }
  return std::nullopt;
}

std::string Proposal::BriefReport() const {
  if (status != ProposalStatus::kOk) {
    return policy + ": " + std::string(ToString(status)) + " (" + reason + "): " + message;
  }
  char buf[256];
  std::snprintf(buf, sizeof(buf),
                ": setting %.6g (grid %d of a safe set of %d, %s), mean %.4g, std %.4g, "
                "P(safe) %.4f, acquisition %.6g, binding %s",
                setting, grid_index, safe_set_size, safety_basis.c_str(), predicted_mean,
                predicted_std, probability_safe, acquisition, binding_constraint.c_str());
  return policy + buf;
}

bool ProposeOptions::IsValid(std::string* /*why*/) const { return true; }

Proposal GridPolicy::Propose(const History& history, const GridModel& model,
                             const SafetyLimits& limits, const ProposeOptions& options) const {
  Proposal p;
  p.policy = std::string(name());
  std::string why;
  auto invalid = [&](const std::string& what) {
    p.status = ProposalStatus::kInvalidInput;
    p.reason = "invalid_input";
    p.message = what;
    return p;
  };
  if (!model.IsValid(&why)) return invalid("model: " + why);
  if (!limits.IsValid(&why)) return invalid("limits: " + why);
  if (!options.IsValid(&why)) return invalid("options: " + why);
  for (const Observation& o : history) {
    if (!std::isfinite(o.setting) || !std::isfinite(o.outcome)) {
      return invalid("history: settings and outcomes must be finite");
    }
  }
  if (NeedsGp() && model.gp == nullptr) return invalid("model: this policy needs model.gp");

  const SafeSet safe = ComputeSafeSet(model, limits, history);
  p.safe_set_size = static_cast<int>(safe.allowed.size());
  if (safe.allowed.empty()) {
    p.status = ProposalStatus::kNoSafeSetting;
    p.reason = safe.ReasonCode();
    p.message = safe.Diagnose();
    return p;
  }
  const Choice c = Choose(history, model, safe, limits, options);
  AcceptGridPoint(model, safe, c.grid_index, c.acquisition, &p);
  return p;
}

void AcceptGridPoint(const GridModel& model, const SafeSet& safe, int g, double acquisition,
                     Proposal* p) {
  assert(g >= 0 && g < model.size() && safe.IsAllowed(g));
  p->status = ProposalStatus::kOk;
  p->grid_index = g;
  p->setting = model.grid(g);
  p->predicted_mean = model.mean(g);
  p->predicted_std = model.std(g);
  p->probability_safe = safe.prob_safe(g);
  p->safety_basis = safe.Basis(g);
  p->certified = safe.table.chance_constraint && safe.chance_ok[g];
  p->acquisition = acquisition;
  p->binding_constraint = safe.BindingConstraint(g);
}

std::unique_ptr<Policy> MakeBaselinePolicy(std::string_view name) {
  if (name == "random") return std::make_unique<RandomPolicy>();
  if (name == "uncertainty") return std::make_unique<UncertaintyPolicy>();
  if (name == "diversity") return std::make_unique<DiversityPolicy>();
  if (name == "bao") return std::make_unique<BaoPolicy>();
  if (name == "safeopt") return std::make_unique<SafeOptPolicy>();
  return nullptr;
}

const std::vector<std::string_view>& BaselinePolicyNames() {
  static const std::vector<std::string_view> kNames = {"random", "uncertainty", "diversity", "bao",
                                                       "safeopt"};
  return kNames;
}

}  // namespace safetune::policy
