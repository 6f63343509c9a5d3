// MilpSolver: the interface every MILP backend implements, with its Options and Result.
//
// The encoding code (ReLU network, chance constraints, hard limits) only writes a MilpModel; a
// backend turns it into the solver's own data, solves it and reports back in solver-neutral
// terms. Like HiGHS, the result keeps the CALL status (did the backend run at all) apart from the
// MODEL status (what was proved about the model). A backend must be safe to call from several
// threads at once, each call with its own model (the server's worker pool does that).
//
// Usage:
//   CbcMilpSolver cbc;
//   MilpSolver::Options options;
//   options.time_limit_seconds = 0.5;
//   MilpResult r = cbc.Solve(model, options);
//   if (r.HasSolution()) use(r.x);    // r.model_status says whether it is proven optimal
#pragma once

#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/milp/milp_model.h"

namespace safetune {

enum class MilpCallStatus {
  kOk = 0,            // the backend ran; see MilpModelStatus
  kInvalidInput = 1,  // the model or options failed validation (message says which field)
  kSolverError = 2,   // the backend failed, or its answer failed verification
};
std::string ToString(MilpCallStatus s);
bool FromString(const std::string& s, MilpCallStatus* out);

enum class MilpModelStatus {
  kNotSolved = 0,
  kOptimal = 1,     // proven optimal within the gap tolerances
  kFeasible = 2,    // a feasible solution, optimality not proven (stopped for another reason)
  kInfeasible = 3,  // proven infeasible
  kTimeLimit = 4,   // stopped by the wall-clock limit; x holds the incumbent if HasSolution()
  kError = 5,       // numerical trouble or an unusable answer
};
std::string ToString(MilpModelStatus s);
bool FromString(const std::string& s, MilpModelStatus* out);

struct MilpResult {
  MilpCallStatus call_status = MilpCallStatus::kOk;
  MilpModelStatus model_status = MilpModelStatus::kNotSolved;
  std::string message;
  bool has_solution = false;
  Eigen::VectorXd x;        // size num_variables() when has_solution
  double objective = 0.0;   // at x, including the offset (minimisation sense)
  double dual_bound = 0.0;  // proven lower bound on the optimum (minimisation sense)
  double gap = 0.0;         // (objective − dual_bound) / max(1, |objective|)
  long nodes = 0;           // branch-and-bound nodes
  double seconds = 0.0;     // wall clock of the Solve call
  bool HasSolution() const { return call_status == MilpCallStatus::kOk && has_solution; }
  bool IsUsable() const { return HasSolution(); }
  std::string BriefReport() const;
};

struct MilpSolverOptions {
  double time_limit_seconds = 10.0;  // wall clock, > 0
  double relative_gap = 0.0;         // stop when (incumbent − bound)/|incumbent| <= this, >= 0
  double absolute_gap = 1e-9;        // stop when incumbent − bound <= this, >= 0
  int threads = 1;                   // solver-internal threads (1: parallelise across calls)
  // Optional cutoff: only solutions with objective < cutoff are of interest (e.g. the value of a
  // known feasible point plus a tolerance). NaN = none. If the model has no solution below the
  // cutoff the backend reports kInfeasible; callers holding the point that gave the cutoff know
  // better (see SafeActionMilp).
  double cutoff = std::numeric_limits<double>::quiet_NaN();
  // Optional warm start: a feasible point (size num_variables()) handed to CBC as its first
  // incumbent (CbcModel::setBestSolution; safe because the model minimises, Cbc #296). CBC then
  // prunes with its value and returns it as the optimum when nothing beats it. Empty = none. An
  // infeasible point is rejected by the backend as kInvalidInput.
  Eigen::VectorXd initial_solution;
  // Optional branching priorities, one per variable (smaller = branch first); empty = none.
  std::vector<int> priorities;
  // CBC strong branching: candidates evaluated per node (CbcModel::setNumberStrong) and how many
  // times a variable is strong-branched before its pseudo-costs are trusted
  // (setNumberBeforeTrust). −1 keeps CBC's defaults (5 and 10).
  int strong_candidates = -1;
  int trust_before = -1;
  bool IsValid(std::string* why) const;
};

class MilpSolver {
 public:
  using Options = MilpSolverOptions;
  virtual ~MilpSolver() = default;
  virtual std::string name() const = 0;
  // Thread-safe; never throws for a bad model (returns kInvalidInput).
  virtual MilpResult Solve(const MilpModel& model, const Options& options) const = 0;
};

}  // namespace safetune
