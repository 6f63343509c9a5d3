#include "engine/milp/cbc_solver.h"

#include "engine/milp/osi_load.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <vector>

#include <CbcModel.hpp>
#include <CoinMessageHandler.hpp>
#include <CoinPackedMatrix.hpp>
#include <OsiClpSolverInterface.hpp>

namespace safetune {

std::string ToString(MilpCallStatus s) {
  switch (s) {
    case MilpCallStatus::kOk: return "ok";
    case MilpCallStatus::kInvalidInput: return "invalid_input";
    case MilpCallStatus::kSolverError: return "solver_error";
  }
  return "unknown";
}

bool FromString(const std::string& s, MilpCallStatus* out) {
  for (MilpCallStatus v :
       {MilpCallStatus::kOk, MilpCallStatus::kInvalidInput, MilpCallStatus::kSolverError}) {
    if (ToString(v) == s) {
      *out = v;
      return true;
    }
  }
  return false;
}

std::string ToString(MilpModelStatus s) {
  switch (s) {
    case MilpModelStatus::kNotSolved: return "not_solved";
    case MilpModelStatus::kOptimal: return "optimal";
    case MilpModelStatus::kFeasible: return "feasible";
    case MilpModelStatus::kInfeasible: return "infeasible";
    case MilpModelStatus::kTimeLimit: return "time_limit";
    case MilpModelStatus::kError: return "error";
  }
  return "unknown";
}

bool FromString(const std::string& s, MilpModelStatus* out) {
  for (MilpModelStatus v :
       {MilpModelStatus::kNotSolved, MilpModelStatus::kOptimal, MilpModelStatus::kFeasible,
        MilpModelStatus::kInfeasible, MilpModelStatus::kTimeLimit, MilpModelStatus::kError}) {
    if (ToString(v) == s) {
      *out = v;
      return true;
    }
  }
  return false;
}

std::string MilpResult::BriefReport() const {
  char buf[256];
  std::snprintf(buf, sizeof buf, "%s/%s obj=%.9g bound=%.9g gap=%.2e nodes=%ld %.1f ms",
                ToString(call_status).c_str(), ToString(model_status).c_str(), objective,
                dual_bound, gap, nodes, seconds * 1e3);
  std::string s = buf;
  if (!message.empty()) s += " (" + message + ")";
  return s;
}

bool MilpSolverOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* msg) {
    if (why) *why = msg;
    return false;
  };
  if (!(time_limit_seconds > 0.0) || !std::isfinite(time_limit_seconds))
    return fail("time_limit_seconds must be finite and > 0");
  if (!(relative_gap >= 0.0)) return fail("relative_gap must be >= 0");
  if (!(absolute_gap >= 0.0)) return fail("absolute_gap must be >= 0");
  if (threads < 1) return fail("threads must be >= 1");
  if (std::isinf(cutoff)) return fail("cutoff must be finite or NaN");
  return true;
}

MilpResult CbcMilpSolver::Solve(const MilpModel& model, const Options& options) const {
  const auto start = std::chrono::steady_clock::now();
  auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  MilpResult result;
  std::string why;
  if (!model.IsValid(&why) || !options.IsValid(&why)) {
    result.call_status = MilpCallStatus::kInvalidInput;
    result.message = why;
    return result;
  }
  if (!options.priorities.empty() &&
      static_cast<int>(options.priorities.size()) != model.num_variables()) {
    result.call_status = MilpCallStatus::kInvalidInput;
    result.message = "priorities must have one entry per variable";
    return result;
  }
  const int n = model.num_variables();
  if (options.initial_solution.size() != 0) {
    std::string where;
    if (options.initial_solution.size() != n ||
        model.MaxViolation(options.initial_solution, &where) > 1e-6) {
      result.call_status = MilpCallStatus::kInvalidInput;
      result.message = options.initial_solution.size() != n
                           ? "initial_solution must have one entry per variable"
                           : "initial_solution violates " + where;
      return result;
    }
  }
  OsiClpSolverInterface lp;
  internal::LoadIntoOsi(model, /*mark_integers=*/true, /*zero_objective=*/false, &lp);
  // Always minimise: Cbc #296 breaks incumbents and cutoffs on maximisation models.

  CbcModel cbc(lp);  // clones lp
  cbc.setLogLevel(0);
  cbc.messageHandler()->setLogLevel(0);
  cbc.solver()->messageHandler()->setLogLevel(0);
  cbc.setUseElapsedTime(true);
  cbc.setMaximumSeconds(options.time_limit_seconds);
  cbc.setAllowableGap(options.absolute_gap);
  // CBC's default cutoff increment (1e-5) prunes every solution that improves on the incumbent
  // by less than that, so "optimal" could be 1e-5 off; use the requested absolute gap instead.
  cbc.setDblParam(CbcModel::CbcCutoffIncrement, std::max(options.absolute_gap, 1e-12));
  cbc.setAllowableFractionGap(options.relative_gap);
  cbc.setAllowablePercentageGap(options.relative_gap * 100.0);
  if (options.strong_candidates >= 0) cbc.setNumberStrong(options.strong_candidates);
  if (options.trust_before >= 0) cbc.setNumberBeforeTrust(options.trust_before);
  if (options.threads > 1) cbc.setNumberThreads(options.threads);
  if (!std::isnan(options.cutoff)) cbc.setCutoff(options.cutoff - model.objective_offset());
  if (!options.priorities.empty()) {
    cbc.findIntegers(true);
    std::vector<int> prio;
    for (int j = 0; j < n; ++j)
      if (model.variable(j).is_integer) prio.push_back(options.priorities[j]);
    if (!prio.empty()) cbc.passInPriorities(prio.data(), false);
  }

  cbc.initialSolve();
  if (cbc.solver()->isProvenPrimalInfeasible()) {
    result.model_status = MilpModelStatus::kInfeasible;
    result.message = "LP relaxation infeasible";
    result.seconds = elapsed();
    return result;
  }
  if (!cbc.solver()->isProvenOptimal()) {
    result.call_status = MilpCallStatus::kSolverError;
    result.model_status = MilpModelStatus::kError;
    result.message = cbc.solver()->isProvenDualInfeasible() ? "LP relaxation unbounded"
                                                            : "LP relaxation not solved";
    result.seconds = elapsed();
    return result;
  }
  if (options.initial_solution.size() != 0)
    cbc.setBestSolution(options.initial_solution.data(), n,
                        model.Objective(options.initial_solution) - model.objective_offset(),
                        /*check=*/false);
  cbc.branchAndBound();

  result.nodes = cbc.getNodeCount();
  const double* best = cbc.bestSolution();
  if (best != nullptr) {
    result.has_solution = true;
    result.x = Eigen::Map<const Eigen::VectorXd>(best, n);
    result.objective = model.Objective(result.x);
    std::string where;
    const double violation = model.MaxViolation(result.x, &where);
    if (violation > 1e-6) {
      result.call_status = MilpCallStatus::kSolverError;
      result.model_status = MilpModelStatus::kError;
      result.message = "CBC solution violates " + where + " by " + std::to_string(violation);
      result.seconds = elapsed();
      return result;
    }
  }
  result.dual_bound = cbc.getBestPossibleObjValue() + model.objective_offset();
  if (cbc.isProvenOptimal() && best != nullptr) {
    result.model_status = MilpModelStatus::kOptimal;
    result.dual_bound = std::min(result.dual_bound, result.objective);
  } else if (cbc.isProvenInfeasible() || (cbc.isProvenOptimal() && best == nullptr)) {
    result.model_status = MilpModelStatus::kInfeasible;
    result.message =
        std::isnan(options.cutoff) ? "proven infeasible" : "no solution below the cutoff";
  } else if (cbc.isSecondsLimitReached()) {
    result.model_status = MilpModelStatus::kTimeLimit;
    result.message = best ? "time limit; incumbent not proven optimal"
                          : "time limit before any solution was found";
  } else if (best != nullptr) {
    result.model_status = MilpModelStatus::kFeasible;
    result.message = "stopped before proving optimality (status " + std::to_string(cbc.status()) +
                     "/" + std::to_string(cbc.secondaryStatus()) + ")";
  } else {
    result.call_status = MilpCallStatus::kSolverError;
    result.model_status = MilpModelStatus::kError;
    result.message = "CBC stopped without a solution (status " + std::to_string(cbc.status()) +
                     "/" + std::to_string(cbc.secondaryStatus()) + ")";
  }
  if (result.has_solution) {
    result.gap = std::max(0.0, result.objective - result.dual_bound) /
                 std::max(1.0, std::abs(result.objective));
  }
  result.seconds = elapsed();
  return result;
}

}  // namespace safetune
