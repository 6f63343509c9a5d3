// CbcMilpSolver: the MilpSolver backend on COIN-OR CBC 2.10.8 (Debian's coinor-libcbc-dev).
//
// It drives CbcModel::branchAndBound on an OsiClpSolverInterface directly. It deliberately does
// NOT use Cbc_solve (C API) or CbcMain1: in Debian's build (no -DCBC_THREAD_SAFE) both parse
// their options through process-global state and give wrong answers when two threads solve at
// once (measured in the shared MILP notes, §3.5). The bare CbcModel path has no global state, so
// concurrent Solve calls on different models need no lock; tests/unit/engine/milp checks that
// under ThreadSanitizer.
//
// Configuration (measured to be the fastest for ReLU models of our size, and avoiding the
// cut-accuracy bugs of 2.10.x): no Cgl cut generators, no heuristics, no preprocessing, so the
// column indices stay those of the MilpModel. Wall-clock time limit. Output fully silenced.
//
// Usage:
//   CbcMilpSolver solver;
//   MilpResult r = solver.Solve(model, MilpSolver::Options{});
#pragma once

#include <string>

#include "engine/milp/milp_solver.h"

namespace safetune {

class CbcMilpSolver final : public MilpSolver {
 public:
  std::string name() const override { return "cbc"; }
  MilpResult Solve(const MilpModel& model, const Options& options) const override;
};

}  // namespace safetune
