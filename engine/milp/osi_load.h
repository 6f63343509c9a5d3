// Internal helper (not a public engine interface): loads a MilpModel into an
// OsiClpSolverInterface as an LP or MILP, minimisation, silenced. Shared by the CBC backend and
// the LP-based bound tightening so both see exactly the same data.
#pragma once

#include <algorithm>
#include <vector>

#include <CoinFinite.hpp>
#include <CoinPackedMatrix.hpp>
#include <OsiClpSolverInterface.hpp>

#include "engine/milp/milp_model.h"

namespace safetune::internal {

inline double ToCoinBound(double v) {
  if (v >= kMilpInfinity) return COIN_DBL_MAX;
  if (v <= -kMilpInfinity) return -COIN_DBL_MAX;
  return v;
}

// Loads *model into *solver (which must be freshly constructed). With zero_objective the costs
// are all zero (callers set their own objective).
inline void LoadIntoOsi(const MilpModel& model, bool mark_integers, bool zero_objective,
                        OsiClpSolverInterface* solver) {
  const int n = model.num_variables();
  const int m = model.num_rows();
  std::vector<int> starts(1, 0), index, lengths(m);
  std::vector<double> value, row_lo(m), row_hi(m);
  for (int i = 0; i < m; ++i) {
    const MilpRow& r = model.row(i);
    index.insert(index.end(), r.index.begin(), r.index.end());
    value.insert(value.end(), r.value.begin(), r.value.end());
    starts.push_back(static_cast<int>(index.size()));
    lengths[i] = starts[i + 1] - starts[i];
    row_lo[i] = ToCoinBound(r.lower);
    row_hi[i] = ToCoinBound(r.upper);
  }
  std::vector<double> col_lo(n), col_hi(n), cost(n, 0.0);
  for (int j = 0; j < n; ++j) {
    col_lo[j] = ToCoinBound(model.variable(j).lower);
    col_hi[j] = ToCoinBound(model.variable(j).upper);
    if (!zero_objective) cost[j] = model.variable(j).cost;
  }
  CoinPackedMatrix matrix(/*colordered=*/false, n, m, static_cast<int>(index.size()), value.data(),
                          index.data(), starts.data(), lengths.data());
  solver->messageHandler()->setLogLevel(0);
  solver->loadProblem(matrix, col_lo.data(), col_hi.data(), cost.data(), row_lo.data(),
                      row_hi.data());
  if (mark_integers) {
    for (int j = 0; j < n; ++j)
      if (model.variable(j).is_integer) solver->setInteger(j);
  }
  solver->setObjSense(1.0);
  // The ReLU models are well scaled (inputs in a box, |coefficients| = O(1..10)); Clp's
  // per-solve scaling pass was a measurable share of the time on these tiny LPs.
  solver->getModelPtr()->scaling(0);
}

}  // namespace safetune::internal
