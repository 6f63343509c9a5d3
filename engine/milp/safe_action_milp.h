// SafeActionMilp: the MILP policy's two entry points — "which setting next?" for the ADMETS grid
// (T = 0) and for a continuous T-step action sequence (aircraft) — built, solved and verified.
//
// Each call builds one MilpModel: the exact ReLU encoding of the Q-network (context Z already
// folded into the first layer's bias), the hard limits, and the chance constraints, and solves
//     maximise  λ1 (Q(U) − Q̄) + probability-of-safety term
// as "minimise the negation" (Cbc #296). Q̄ is a constant: the mean of Q over the feasible
// candidate set — exact on the grid (mean over the allowed grid points), and over a seeded sample
// of feasible sequences in the continuous case (docs/decisions/milp.md says how they are drawn).
// The grid's probability term is Σ_g b_g Φ((μ_g − threshold)/σ_g); the sequence's is
// λ Φ⁻¹(p) for the chosen confidence level p (engine/safety/linearized_chance.h).
//
// Every answer is verified before it is returned: Q is re-evaluated at U with the network's
// forward pass and must match the MILP's Q (and the objective) within verify_tolerance; every
// hard limit and chance constraint is re-checked at U. A mismatch is kSolverError (the policy
// fails closed), never a silent answer. When nothing is feasible the status is kInfeasible and
// `binding` names the constraint family that leaves no action.
//
// On the grid an optional incumbent (grid_incumbent, off by default) is the best allowed point by
// forward passes, handed to CBC as a cutoff; CBC's proof that nothing beats it then makes it the
// verified optimum. In the continuous case a good incumbent (the best of `incumbent_samples` random
// feasible actions, improved by a short pattern search) is handed to CBC as a cutoff rather than a
// MIP start, and also written into the model as the row "objective <= incumbent + tolerance"; the
// ReLU bounds are then re-tightened over that smaller region (TightenReluEncodingWithCutoff), which
// stabilises most neurons. If CBC proves nothing is better, the incumbent is optimal and is
// returned as such; on a time limit it is the feasible incumbent.
//
// Usage:
//   CbcMilpSolver cbc;
//   SafeMilpOptions opt;  opt.solver.time_limit_seconds = 1.0;
//   GridProposal p = ProposeGridSetting(q_net, spec, /*lambda1=*/1.0, cbc, opt);
//   if (p.status == ProposalStatus::kOptimal || p.status == ProposalStatus::kTimeLimit)
//   use(p.setting);
#pragma once

#include <cstdint>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/milp/milp_solver.h"
#include "engine/milp/relu_encoding.h"
#include "engine/nn/relu_network.h"
#include "engine/safety/action_limits.h"
#include "engine/safety/grid_safety.h"
#include "engine/safety/linearized_chance.h"

namespace safetune {

// The solver options SafeMilpOptions starts from: MilpSolverOptions with strong_candidates 5 and
// trust_before 1 (see SafeMilpOptions::solver).
MilpSolverOptions SafeMilpSolverDefaults();

struct SafeMilpOptions {
  // Time limit, gaps (cutoff/priorities are set internally). CBC strong-branches 5 candidates
  // per node and trusts a variable's pseudo-costs after 1 strong branch (CBC's default is 10):
  // measured 1.5x faster on the continuous models (docs/decisions/milp.md); the grid's
  // GridMilpDefaults turns strong branching off.
  MilpSolverOptions solver = SafeMilpSolverDefaults();
  bool lp_bound_tightening = true;     // LP-OBBT of the ReLU bounds (continuous case)
  bool grid_phase_rows = true;         // tie ReLU phases to the grid binaries (grid case)
  bool branch_on_grid_first = true;    // branching priority: grid binaries before ReLU binaries
  bool branch_by_layer = false;        // continuous case: level binaries, then δ layer by layer
  int incumbent_samples = 256;         // continuous case: random feasible actions tried, >= 0
  int q_bar_samples = 1024;            // continuous case: feasible draws for Q̄, >= 1
  int local_search_evaluations = 400;  // pattern search from the best draws (0 = none), >= 0
  // Optimality-based bound tightening passes over the model cut off at the incumbent
  // (TightenReluEncodingWithCutoff); 0 = none.
  int cutoff_tightening_passes = 0;
  // Continuous case: hand the incumbent to CBC as its first solution (setBestSolution) as well
  // as the cutoff, so CBC's answer is always a full MILP point (docs/decisions/milp.md).
  bool warm_start = true;
  // Continuous case: input-domain splitting. The box of U's columns is halved this many times
  // along its widest side, and each of the 2^depth sub-boxes gets its own encoding (bounds over
  // the sub-box, so fewer unstable neurons) and MILP, cut off at the best value found so far;
  // the answer is the best over the sub-boxes. 0 = one MILP over the whole box.
  int domain_split_depth = 0;
  int max_sample_draws = 20000;    // rejection-sampling budget for the two above
  std::uint64_t seed = 1;          // for the sampling (deterministic)
  double verify_tolerance = 1e-6;  // relative: |a − b| <= tol·(1 + |a|)
  // Absolute slack of the verification of a continuous answer: its hard action limits and its
  // chance rows. Callers that re-verify an answer (models/aircraft Decide) use the same value,
  // so a verified answer is never rejected by a stricter second check.
  double feasibility_tolerance = 1e-6;
  bool want_lp_text = false;  // fill Proposal::lp_text with the model in LP format
  // Grid case: hand CBC the best allowed point found by forward passes (exact enumeration of the
  // same objective) as a cutoff, so the MILP only has to prove that nothing beats it. Off (the
  // product's default, GridMilpDefaults), CBC finds the optimum itself; docs/decisions/milp.md
  // has the measured difference.
  bool grid_incumbent = false;
  bool IsValid(std::string* why) const;
};

// The meta policy's options for the ADMETS grid (docs/decisions/milp.md): no strong branching
// (CBC's default of 5 candidates, strong-branched 10 times per variable before its pseudo-costs
// are trusted, doubles the time of these tiny models) and no incumbent, so the answer is CBC's.
SafeMilpOptions GridMilpDefaults();

enum class ProposalStatus {
  kOptimal = 0,       // proven optimal and verified
  kTimeLimit = 1,     // time limit: optimality not proven; usable only when `verified`
  kInfeasible = 2,    // no action satisfies the constraints; `binding` says which family
  kInvalidInput = 3,  // the request failed validation; `message` names the field
  kSolverError = 4,   // the solver failed or its answer failed verification (fail closed)
};
std::string ToString(ProposalStatus s);
bool FromString(const std::string& s, ProposalStatus* out);

struct ProposalCommon {
  ProposalStatus status = ProposalStatus::kSolverError;
  std::string message;
  std::string binding;     // infeasible: the family; otherwise the families tight at the answer
  double q = 0.0;          // Q at the answer (forward pass)
  double q_bar = 0.0;      // the constant Q̄
  double objective = 0.0;  // λ1 (Q − Q̄) + probability term at the answer (maximised)
  double prob_term = 0.0;  // the probability-of-safety term at the answer
  MilpResult solver;       // the raw solver result (minimisation sense)
  ReluEncodingSummary encoding;
  int num_variables = 0, num_rows = 0, num_binaries = 0;
  double seconds = 0.0;  // wall clock of the whole call
  std::string lp_text;   // when requested
  // The answer passed verification (forward pass, objective, limits, chance rows). A time limit
  // can stop the solver before any feasible action is known: then the status is kTimeLimit but
  // nothing was verified, and the proposal is not usable.
  bool verified = false;
  // An answer to act on: verified, and optimal or the incumbent at a time limit.
  bool IsUsable() const {
    return verified && (status == ProposalStatus::kOptimal || status == ProposalStatus::kTimeLimit);
  }
  std::string BriefReport() const;
};

struct GridProposal : ProposalCommon {
  int grid_index = -1;     // index into spec.grid
  double setting = 0.0;    // spec.grid(grid_index)
  double prob_safe = 0.0;  // Φ((μ_g − threshold)/σ_g) at the answer
};

struct SequenceProposal : ProposalCommon {
  Eigen::VectorXd action;       // U, size T·m
  double confidence_level = 0;  // the chosen p (0 when there is no chance constraint)
  int q_bar_samples = 0;        // feasible draws Q̄ is the mean of
  int domain_boxes = 1;         // sub-boxes solved (domain_split_depth); the stats are the answer's
};

// ADMETS: the network's input at grid point g is column g of `inputs` (input_size × G): the
// setting alone, or the setting with features of the model there (the meta policy's
// [a; μ(a); σ(a); ...]). The MILP has one binary b_g per allowed grid point and input columns
// x = Σ_g b_g inputs(:, g), exact because the b_g are one-hot; the ReLU bounds are exact over the
// allowed columns. spec as in engine/safety/grid_safety.h.
GridProposal ProposeGridSetting(const ReluNetwork& q_net, const GridSafetySpec& spec,
                                const Eigen::MatrixXd& inputs, double lambda1,
                                const MilpSolver& solver, const SafeMilpOptions& options);

// The same with q_net over the setting alone (one input; inputs = spec.grid as a row).
GridProposal ProposeGridSetting(const ReluNetwork& q_net, const GridSafetySpec& spec,
                                double lambda1, const MilpSolver& solver,
                                const SafeMilpOptions& options);

// Continuous T-step sequence: q_net has limits.dimension() inputs. chance may be null (hard
// limits only; the probability term is then 0).
SequenceProposal ProposeActionSequence(const ReluNetwork& q_net, const ActionLimits& limits,
                                       const LinearizedChanceSpec* chance, double lambda1,
                                       const MilpSolver& solver, const SafeMilpOptions& options);

// The pieces of the continuous case's incumbent search, shared with the sampled baselines (the
// aircraft's uncertainty, diversity and random rules search the same feasible set with the same
// budget).
//
// The highest confidence level (index into spec.confidence_levels) at which U satisfies the
// linearized chance constraint, or −1 when none does.
int HighestFeasibleLevel(const LinearizedChanceSpec& spec, const Eigen::VectorXd& U);

struct FeasibleDraw {
  Eigen::VectorXd action;  // U, size T·m
  int level = 0;           // HighestFeasibleLevel (0 without a chance constraint)
};
// Up to `wanted` seeded draws (SampleWithinLimits: uniform per step given the previous one) that
// satisfy the linear rows and, when chance is given, some level's chance rows; at most max_draws
// attempts. Deterministic given *rng (docs/decisions/milp.md).
std::vector<FeasibleDraw> DrawFeasibleSequences(const ActionLimits& limits,
                                                const LinearizedChanceSpec* chance, int wanted,
                                                int max_draws, std::mt19937_64* rng);
// Coordinate pattern search from `start` (feasible): moves of a quarter of the box, halved when
// none improves, kept only when feasible (hard limits and some chance level) and better by
// score(U, level). At most `evaluations` candidate evaluations; *value (may be null) receives the
// best score.
FeasibleDraw PatternSearch(const std::function<double(const Eigen::VectorXd&, int)>& score,
                           const ActionLimits& limits, const LinearizedChanceSpec* chance,
                           const FeasibleDraw& start, int evaluations, double* value);

}  // namespace safetune
