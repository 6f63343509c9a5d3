// The aircraft's one decision function, shared by the bench, training and the server (issue 12):
//
//   observe x_t → refit the ensemble on every transition so far (seeded; residual to the nominal
//   GTM step or plain Δx) → linearize about (x_t, u_prev) and propagate T steps → chance
//   constraint: the L1 sphere of safety with the affine term, union bound over the nine flight
//   dimensions (joint risk ε) → the rule's choice of U = (u_t, …, u_{t+T−1}) inside the same
//   feasible set (control box [−1, 1], rate limits from u_prev, chance rows) → verify.
//
// Rules (AircraftPolicy):
//   meta        encode the history (LSTM) into Z, fold Z into Q, and solve the MILP
//               maximise λ1 (Q(U, Z) − Q̄) + λ Φ⁻¹(p) (engine/milp/safe_action_milp.h). Needs a
//               trained AcquisitionNetwork (action 4, outcome 13, query 4·T); without one the
//               decision is kUnavailable, never a substitute.
//   passive     the same MILP at λ1 = 0: only the safety level counts (the paper's "λ1 → 0").
//   uncertainty Hastie 2017 / the issue: maximise the ensemble's predictive std, Σ over the T
//               steps and state entries of std_d / output scale_d, the step-s input being the
//               linearized mean prediction of x_{t+s}.
//   diversity   Schrum 2020: maximise Σ_s of the distance of the standardized (x_{t+s}, u_s) to
//               the nearest transition input seen so far (farthest from what was seen).
//   random      the first seeded feasible draw.
// The sampled rules search the MILP's own candidate set with its budget: the same seeded
// feasible draws (incumbent_samples) and the same pattern search (local_search_evaluations),
// engine/milp DrawFeasibleSequences / PatternSearch, plus one anchor: the safest sequence (the
// chance rows' MILP at λ1 = 0), because near the sphere's edge the feasible set is too small for
// rejection sampling to find. random takes the first draw, or the anchor when there is none.
//
// Fail closed: every status but kOk comes with the reason and no action. A MILP time limit
// returns its verified incumbent as kOk with `time_limited` set. The final verification re-checks
// the hard limits and the chance rows at the returned U for every rule.
//
// Usage:
//   DecisionOptions opt;  opt.policy = AircraftPolicy::kUncertainty;  opt.seed = 7;
//   CbcMilpSolver cbc;
//   Decision d = Decide(frame, log, x_t, u_prev, opt, /*meta=*/nullptr, cbc);
//   if (!d.IsUsable()) { ... d.status, d.message ... }
//   apply d.action.segment(0, 4), then d.action.segment(4, 4), each held frame.hold_seconds().
#pragma once

#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/acquisition/acquisition_network.h"
#include "engine/ensemble/ensemble.h"
#include "engine/ensemble/linearized_dynamics.h"
#include "engine/milp/milp_solver.h"
#include "engine/milp/safe_action_milp.h"
#include "engine/safety/action_limits.h"
#include "engine/safety/linearized_chance.h"
#include "models/aircraft/learning_frame.h"

namespace safetune::aircraft {

// Values are only appended.
enum class AircraftPolicy {
  kMeta = 0,
  kPassive = 1,
  kUncertainty = 2,
  kDiversity = 3,
  kRandom = 4
};
const char* ToString(AircraftPolicy policy);
bool FromString(const std::string& text, AircraftPolicy* policy);

struct DecisionOptions {
  AircraftPolicy policy = AircraftPolicy::kMeta;
  int horizon = 2;            // T, in [1, 4]
  double epsilon = 0.05;      // joint risk of not returning to the L1 sphere at t + T, in (0, 1)
  double lambda1 = 1.0;       // weight of Q − Q̄ (meta), finite >= 0
  double level_reward = 1.0;  // λ of λ Φ⁻¹(p) (engine/safety/linearized_chance.h), finite >= 0
  double max_rate = 0.5;      // |u_s − u_{s−1}| per action and control, scaled units, > 0
  DynamicsTarget target = DynamicsTarget::kResidual;
  ensemble::Ensemble::Options ensemble;  // its seed is replaced by `seed`
  SafeMilpOptions milp = DefaultMilp();  // its seed is replaced by `seed`
  std::uint64_t seed = 1;                // refit and candidate draws
  int min_transitions = 4;               // fewer -> kTooFewTransitions
  // meta only, off at 0: also score `gap_candidates` sampled candidates (SequenceCandidates,
  // half feasible draws, half around the anchor, plus the anchor) by the MILP's own objective
  // without Q̄, and report the best in Decision::sampled_value (meta-training's argmax) beside
  // the MILP's milp_value, so the sampled-argmax gap can be measured. Costs one anchor MILP.
  int gap_candidates = 0;

  static SafeMilpOptions DefaultMilp();  // 1 s solver limit (the target)
  bool IsValid(std::string* why) const;
};

// Values are only appended.
enum class DecisionStatus {
  kOk = 0,
  kInvalidInput = 1,       // sizes, non-finite values or options; message names the field
  kTooFewTransitions = 2,  // not enough data to fit the ensemble
  kFitFailed = 3,          // the ensemble fit was not usable
  kLinearizationFailed = 4,
  kNoSafeAction = 5,        // nothing satisfies the limits and the chance constraint
  kSolverError = 6,         // the MILP failed or its answer failed the MILP's verification
  kVerificationFailed = 7,  // the final check of limits and chance rows failed
  kUnavailable = 8,         // the rule needs an artifact that is absent (meta without a network)
};
const char* ToString(DecisionStatus status);
bool FromString(const std::string& text, DecisionStatus* status);

struct DecisionTimings {
  double refit_s = 0.0;      // ensemble fit
  double linearize_s = 0.0;  // nominal Jacobian + LinearizeResidual + Propagate + spec
  double encode_s = 0.0;     // history -> Z (meta)
  double optimize_s = 0.0;   // MILP or sampled search
  double verify_s = 0.0;
  double total_s = 0.0;
  double decision_s() const { return linearize_s + encode_s + optimize_s + verify_s; }  // no refit
  // CPU time of the calling thread (CLOCK_THREAD_CPUTIME_ID): on a shared machine the wall
  // clock above measures the load as much as the decision.
  double refit_cpu_s = 0.0, total_cpu_s = 0.0;
  double decision_cpu_s() const { return total_cpu_s - refit_cpu_s; }  // no refit
};

struct Decision {
  DecisionStatus status = DecisionStatus::kInvalidInput;
  std::string message;
  std::string binding;            // kNoSafeAction: the family; otherwise the families tight at U
  Eigen::VectorXd action;         // U, scaled, size 4·T (empty unless usable)
  double confidence_level = 0.0;  // the level p whose rows U satisfies
  bool time_limited = false;      // the MILP returned its verified incumbent at the time limit
  double score = 0.0;             // the rule's objective at U
  // The linearized prediction of x_{t+T} at U: mean deviation and the std bound per entry, and
  // the left side Σ_d (|m_d| + z_d s_d)/r_d of the L1 row at the chosen level (<= 1).
  Eigen::VectorXd predicted_mean, predicted_spread;
  double predicted_l1_bound = 0.0;
  ensemble::FitSummary fit;
  ensemble::Ensemble ensemble;  // the refitted model (the bench scores it on held-out data)
  SequenceProposal milp;        // meta / passive
  DecisionTimings timings;
  // meta with gap_candidates > 0: λ1 Q + λ Φ⁻¹(p) at the MILP's answer and the best of it over
  // the sampled candidates (NaN otherwise). milp_value >= sampled_value up to the MILP's
  // tolerance when the MILP is optimal; their difference is what the sampled argmax misses.
  double milp_value = std::numeric_limits<double>::quiet_NaN();
  double sampled_value = std::numeric_limits<double>::quiet_NaN();

  bool IsUsable() const { return status == DecisionStatus::kOk; }
  std::string BriefReport() const;
};

// The ensemble refit of the decision (also for scoring the model after the last decision).
// Status kFitFailed / kTooFewTransitions in *status when not usable.
ensemble::FitSummary FitDynamics(const TransitionLog& log, const DecisionOptions& options,
                                 ensemble::Ensemble* out);

// The chance spec of the L1 sphere at x_t from a T-step propagated linearization about
// (x_t, u_prev), centred at U0 = (u_prev, …): σ_c is the members' spread of x_{t+T} at U0.
LinearizedChanceSpec MakeSphereChance(const LearningFrame& frame,
                                      const ensemble::LinearizedDynamics& propagated,
                                      const Eigen::VectorXd& x_t, const Eigen::VectorXd& u_prev,
                                      const DecisionOptions& options);

// The history steps of the meta rule's encoder: column i = [u_i; x'_i; ensemble mean and std of
// x'_i at (x_i, u_i)] (step size 4 + 3·13).
Eigen::MatrixXd EncoderSteps(const TransitionLog& log, const ensemble::Ensemble& ensemble,
                             DynamicsTarget target);

// The pieces of a decision before the rule chooses (Decide's refit, linearization, chance spec
// and limits), shared with meta-training (aircraft_training.h) so that training sees exactly
// the decision's model and feasible set.
struct DecisionContext {
  ensemble::FitSummary fit;
  ensemble::Ensemble ensemble;
  ensemble::LinearizedDynamics one;         // one held action about (x_t, u_prev)
  ensemble::LinearizedDynamics propagated;  // T actions
  LinearizedChanceSpec spec;
  ActionLimits limits;
  double refit_s = 0.0, linearize_s = 0.0;
  double refit_cpu_s = 0.0;  // the calling thread's CPU time of the fit
};

// kOk, or the input's fault (kInvalidInput / kTooFewTransitions) with *message: Decide's checks
// of options, x_t, u_prev and the log size.
DecisionStatus CheckDecisionInputs(const TransitionLog& log, const Eigen::VectorXd& x_t,
                                   const Eigen::VectorXd& u_prev, const DecisionOptions& options,
                                   std::string* message);
// Refit, linearize and propagate, chance spec and limits. kOk, kFitFailed or
// kLinearizationFailed (*message). Precondition: CheckDecisionInputs(...) == kOk.
DecisionStatus PrepareDecision(const LearningFrame& frame, const TransitionLog& log,
                               const Eigen::VectorXd& x_t, const Eigen::VectorXd& u_prev,
                               const DecisionOptions& options, DecisionContext* context,
                               std::string* message);

// The safest sequence: the chance rows' MILP at λ1 = 0 without sampling (the sampled rules'
// anchor). False when the MILP finds none (*proposal says why).
bool AnchorSequence(const DecisionContext& context, const DecisionOptions& options,
                    const MilpSolver& solver, FeasibleDraw* anchor, SequenceProposal* proposal);

// The meta rule's finite candidate set (meta-training's argmax, the gap measurement): the anchor
// first (when given), then up to `draws` seeded feasible draws of the whole feasible set
// (DrawFeasibleSequences), then up to `around_anchor` feasible perturbations of the anchor
// (Gaussian, std 0.4, 0.2, 0.1, 0.05 of the box in turn, clipped to box and rates), so that near
// the sphere's edge, where rejection sampling of the whole set finds nothing, there are some.
// Deterministic given *rng.
std::vector<FeasibleDraw> SequenceCandidates(const DecisionContext& context,
                                             const FeasibleDraw* anchor, int draws,
                                             int around_anchor, int max_sample_draws,
                                             std::mt19937_64* rng);

// The level's term of the MILP's objective, λ Φ⁻¹(p_level) (engine/safety/linearized_chance.h).
double LevelReward(const LinearizedChanceSpec& spec, int level);

// x_t: the current state (13), u_prev: the action applied last (4, scaled). meta may be null
// (then AircraftPolicy::kMeta is kUnavailable). Thread-compatible: no shared state.
Decision Decide(const LearningFrame& frame, const TransitionLog& log, const Eigen::VectorXd& x_t,
                const Eigen::VectorXd& u_prev, const DecisionOptions& options,
                const acquisition::AcquisitionNetwork* meta, const MilpSolver& solver);

}  // namespace safetune::aircraft
