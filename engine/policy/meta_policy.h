// MetaPolicy: the meta-learned acquisition rule of the paper — the MILP over the Q-network.
//
// At each decision the policy encodes the history into the context Z with the trained
// AcquisitionNetwork's LSTM encoder, folds Z into the Q-network (a ReLU network over the
// candidate's inputs U_g: the setting, and with query_size 3 or 5 the posterior there — see
// MetaQueryInputs), and solves with CBC
//     maximise  λ1 (Q(a, Z) − Q̄) + Σ_g b_g Φ((μ_g − threshold)/σ_g)
//     over the grid points a_g the safe set allows (one-hot b_g),
// the exact MILP of algorithm.md §3 (engine/milp/safe_action_milp.h). The allowed set is the one
// every baseline uses (ComputeSafeSet: chance constraint, hard limits, maximum step from the last
// safe setting, declared-safe settings); the "unconstrained" variant drops only the chance
// family (and with it the probability term, which is then the constant 1). When nothing is allowed
// the answer is kNoSafeSetting with the reason — never a fallback; a solver failure or an answer
// that fails the MILP's verification is kSolverError (not usable), never replaced by another rule.
//
// The history enters the encoder as one step vector per observation, built by MetaHistorySteps —
// the ONE function used both here and by meta-training (models/admets/admets_training.h), so the
// network sees at decision time exactly what it was trained on:
//   step t = [setting_t; outcome_t; μ(setting_t); σ(setting_t)]
// with μ, σ the CURRENT model's posterior mean and latent std at the setting (linear
// interpolation between grid points, clamped at the grid's ends). The current model is the only
// one a stateless policy has; it tells the LSTM how well each past observation is explained now.
//
// Training evaluates the same objective by exact enumeration over the grid (ArgmaxMetaObjective),
// provably the MILP's optimum; a test checks the two agree.
//
// Usage:
//   std::shared_ptr<const acquisition::AcquisitionNetwork> net = ...;  // from acquisition.json
//   MetaPolicy meta(net, MetaPolicy::Options{.lambda1 = 1.0});
//   Proposal p = meta.Propose(history, model, limits, ProposeOptions{.want_lp_text = true});
//   if (p.IsUsable()) apply(p.setting);  // p.milp holds the MILP's provenance
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/acquisition/acquisition_network.h"
#include "engine/milp/cbc_solver.h"
#include "engine/milp/safe_action_milp.h"
#include "engine/policy/policy.h"
#include "engine/safety/grid_safety.h"

namespace safetune::policy {

// The encoder's input for `history` on `model`: 4 × T (T = history.size()), column t =
// [setting; outcome; model mean; model std] at history[t].setting (see the header essay).
// Preconditions: model.IsValid(), finite history.
Eigen::MatrixXd MetaHistorySteps(const History& history, const GridModel& model);

// The chance/limit table the meta policy decides over: SafeSet::spec of
// ComputeSafeSet(model, limits, history) — declared-safe settings, chance constraint, hard limits
// and step limit exactly as every baseline sees them (without a safe anchor only declared-safe
// points can be allowed) — handed to the MILP. With `unconstrained` it has no chance constraint
// (GridSafetySpec::chance_constraint = false: every grid point passes that family and the
// probability term is 1 everywhere).
// *safe (may not be null) receives ComputeSafeSet(model, limits, history).
// Preconditions: model.IsValid(), limits.IsValid().
GridSafetySpec MetaDecisionSpec(const History& history, const GridModel& model,
                                const SafetyLimits& limits, bool unconstrained, SafeSet* safe);

// The Q-network's candidate input U at every grid point (query_size × G), the ONE function used
// by training and decision, chosen by the network's query_size:
//   1: [a_g]                                   (the setting alone)
//   3: [a_g; μ_g; σ_g]                         (with the current posterior of the outcome there)
//   5: [a_g; μ_g; σ_g; a_g μ_g; a_g σ_g]       (and of the objective a · outcome)
// μ, σ: model.mean and model.std at grid point g. In the MILP these columns enter as
// Σ_g b_g U_g, linear in the one-hot binaries, so the encoding stays exact.
bool IsMetaQuerySize(int query_size);
// Precondition: IsMetaQuerySize(query_size), model.IsValid().
Eigen::MatrixXd MetaQueryInputs(const GridModel& model, int query_size);

// Q(U_g, z) for every column of `inputs` (query_size × G), by one batched forward pass. size G.
Eigen::VectorXd QOnGrid(const acquisition::AcquisitionNetwork& net,
                        const Eigen::Ref<const Eigen::VectorXd>& z,
                        const Eigen::Ref<const Eigen::MatrixXd>& inputs);

// The objective λ1 (Q − Q̄) + Φ maximised by exact enumeration over table.allowed.
struct MetaChoice {
  int grid_index = -1;  // -1 when nothing is allowed
  double q = 0.0, q_bar = 0.0, prob_term = 0.0, objective = 0.0;
};
// q_on_grid: Q at every grid point; ties take the lowest index. Q̄ = mean of Q over allowed.
MetaChoice ArgmaxMetaObjective(const Eigen::VectorXd& q_on_grid, const GridSafetyTable& table,
                               double lambda1);

class MetaPolicy final : public Policy {
 public:
  struct Options {
    double lambda1 = 1.0;        // weight of the information term, finite and >= 0
    bool unconstrained = false;  // drop the chance constraint (hard limits and max step only)
    SafeMilpOptions milp = GridMilpDefaults();  // time limit, gaps, verification, incumbent
    // Decide by exact enumeration of the same objective over the allowed grid instead of CBC
    // (meta-training's validation: the same optimum, without the solver's cost). Proposal::milp
    // is then absent. The product (replay, bench, suggestions) uses the MILP.
    bool enumerate = false;
    bool IsValid(std::string* why) const;
  };

  // Preconditions: net is not null, its architecture has action_size = outcome_size = 1 and
  // IsMetaQuerySize(query_size), options.IsValid().
  MetaPolicy(std::shared_ptr<const acquisition::AcquisitionNetwork> net, const Options& options);

  std::string_view name() const override { return "meta"; }
  Proposal Propose(const History& history, const GridModel& model, const SafetyLimits& limits,
                   const ProposeOptions& options) const override;

  const Options& options() const { return options_; }
  const acquisition::AcquisitionNetwork& network() const { return *net_; }

 private:
  std::shared_ptr<const acquisition::AcquisitionNetwork> net_;
  Options options_;
  CbcMilpSolver solver_;
};

}  // namespace safetune::policy
