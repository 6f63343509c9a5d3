// Policy: the one interface through which every acquisition rule proposes the next setting.
//
// Propose(history, model, safety, options) -> Proposal. The model is the surrogate's posterior on
// the setting grid (grid_safe_set.h), the safety limits are the session's, and the proposal carries
// everything that explains the choice: the setting, the predicted outcome mean and std and the
// probability of safety there, the acquisition value, the constraint that binds, and a status.
// When nothing is allowed the status is kNoSafeSetting with a reason code and a sentence: a policy
// fails closed and never falls back to a random or unsafe setting.
//
// Every policy here is stateless and const: Propose is a pure function of its arguments (random
// choices draw from ProposeOptions::seed), so the same history gives the same proposal after a
// restart, and one Policy object may serve many threads at once.
//
// Usage:
//   std::unique_ptr<Policy> p = MakeBaselinePolicy("bao");
//   Proposal next = p->Propose(history, model, limits, ProposeOptions{.seed = 7});
//   if (!next.IsUsable()) { report(next.reason, next.message); }
//   apply(next.setting);
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "engine/policy/grid_safe_set.h"

namespace safetune::policy {

// Wire-stable: new values are only appended.
enum class ProposalStatus {
  kOk = 0,
  kNoSafeSetting = 1,  // the allowed set is empty; reason and message say why
  kInvalidInput = 2,   // the model, limits or options failed validation; message names the field
  kSolverError = 3,    // the MILP solver failed or its answer failed verification (fail closed)
};
std::string_view ToString(ProposalStatus s);
std::optional<ProposalStatus> ProposalStatusFromString(std::string_view name);

// Provenance of a MILP decision (set by the meta policy only): the objective's parts at the
// answer, what the solver reported, the model's size, and (when ProposeOptions::want_lp_text) the
// model in LP format.
struct MilpDetails {
  double lambda1 = 0.0;         // weight of the information term
  double q = 0.0;               // Q(a, Z) at the answer (forward pass)
  double q_bar = 0.0;           // the constant Q̄: mean of Q over the allowed grid points
  double objective = 0.0;       // λ1 (q − q_bar) + prob_term (maximised)
  double prob_term = 0.0;       // Φ((μ_g − threshold)/σ_g) at the answer
  std::string solver_status;    // "optimal" or "time_limit" when usable; the failure otherwise
  double mip_gap = 0.0;         // relative gap reported by the solver
  double solver_seconds = 0.0;  // wall clock of the solver call
  long nodes = 0;               // branch-and-bound nodes
  int variables = 0, rows = 0, binaries = 0;
  std::string lp_text;  // empty unless requested
};

struct Proposal {
  ProposalStatus status = ProposalStatus::kInvalidInput;
  std::string reason;   // kNoSafeSetting: SafeSet::ReasonCode(); kInvalidInput: "invalid_input"
  std::string message;  // for a person; empty when kOk
  std::string policy;   // the proposing policy's name

  // Valid when status == kOk.
  int grid_index = -1;
  double setting = 0.0;           // the grid value a_g
  double predicted_mean = 0.0;    // μ_g of the safety outcome
  double predicted_std = 0.0;     // latent σ_g
  double probability_safe = 0.0;  // Φ((μ_g − threshold)/σ_g)
  // Why the setting is allowed: "declared_safe" (the clinician declared it safe; whether or not
  // the chance constraint also holds there, see `certified`), "certified" (the chance constraint
  // holds), or "unconstrained" (meta's variant without the chance constraint, neither).
  std::string safety_basis;
  bool certified = false;           // μ_g − Φ⁻¹(1 − ε)σ_g >= threshold at the setting
  double acquisition = 0.0;         // the value the policy maximized (policy-specific units)
  std::string binding_constraint;   // SafeSet::BindingConstraint(grid_index)
  int safe_set_size = 0;            // allowed grid points (also set for kNoSafeSetting: 0)
  std::optional<MilpDetails> milp;  // set by the meta policy only

  bool IsUsable() const { return status == ProposalStatus::kOk; }
  std::string BriefReport() const;
};

struct ProposeOptions {
  std::uint64_t seed = 0;     // seeds std::mt19937_64 for policies that randomize (random)
  bool want_lp_text = false;  // meta: fill Proposal::milp->lp_text with the MILP in LP format
  bool IsValid(std::string* why) const;
};

// Marks *p kOk at allowed grid point g and fills its explanation (setting, predicted mean and
// std, probability of safety and binding constraint from `safe`, the acquisition value): the one
// place every grid rule's accepted answer is written. Precondition: safe.IsAllowed(g).
void AcceptGridPoint(const GridModel& model, const SafeSet& safe, int g, double acquisition,
                     Proposal* p);

class Policy {
 public:
  virtual ~Policy() = default;
  virtual std::string_view name() const = 0;
  // Validates its inputs (kInvalidInput on failure), computes the safe set, and proposes.
  virtual Proposal Propose(const History& history, const GridModel& model,
                           const SafetyLimits& limits, const ProposeOptions& options) const = 0;
};

// Base for the rules that pick one allowed grid point: validation, the safe set, the fail-closed
// path and the proposal's explanation are shared; a rule only scores the allowed points.
class GridPolicy : public Policy {
 public:
  Proposal Propose(const History& history, const GridModel& model, const SafetyLimits& limits,
                   const ProposeOptions& options) const final;

  struct Choice {
    int grid_index = -1;  // must be in safe.allowed
    double acquisition = 0.0;
  };

 protected:
  // Precondition: !safe.allowed.empty(); the inputs are valid.
  virtual Choice Choose(const History& history, const GridModel& model, const SafeSet& safe,
                        const SafetyLimits& limits, const ProposeOptions& options) const = 0;
  // Whether Choose needs model.gp (checked before Choose is called).
  virtual bool NeedsGp() const { return false; }
};

// "random", "uncertainty", "diversity", "bao", "safeopt" with default options; nullptr for any
// other name.
std::unique_ptr<Policy> MakeBaselinePolicy(std::string_view name);
// The names MakeBaselinePolicy accepts, in a fixed order.
const std::vector<std::string_view>& BaselinePolicyNames();

}  // namespace safetune::policy
