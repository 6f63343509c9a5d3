// Hard limits on a continuous T-step action sequence U = (u_0, …, u_{T−1}), u_s ∈ R^m.
//
// These are the clinician's / operator's limits, enforced as hard constraints in the MILP:
//   box:        lower_i <= u_{s,i} <= upper_i
//   rate:       |u_{s,i} − u_{s−1,i}| <= max_rate_i     (u_{−1} = previous, when given)
//   max step:   |u_{s,i} − last_safe_i| <= max_step_i   (every step, when last_safe is given)
//   linear:     A U <= c                                 (optional extra rows over the sequence)
// AddActionVariables creates the T·m columns of U (box ∩ max-step as column bounds, rates and A
// as rows), in the order u_{0,0..m−1}, u_{1,0..m−1}, … which is also the order of the network's
// input and of the B̄ columns in the dynamics form.
//
// Usage:
//   ActionLimits lim;  lim.steps = 2;  lim.lower = -Eigen::VectorXd::Ones(4);  lim.upper = ...;
//   std::vector<int> u;  AddActionVariables(lim, &model, &u);
#pragma once

#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/milp/milp_model.h"

namespace safetune {

struct ActionLimits {
  int steps = 1;              // T >= 1
  Eigen::VectorXd lower;      // size m, finite
  Eigen::VectorXd upper;      // size m, finite, >= lower
  Eigen::VectorXd max_rate;   // size m (entries >= 0, +inf = none) or empty = no rate limit
  Eigen::VectorXd previous;   // size m or empty: the action applied before u_0 (for its rate)
  Eigen::VectorXd last_safe;  // size m or empty: the last setting known to be safe
  Eigen::VectorXd max_step;   // size m (entries >= 0) when last_safe is given
  Eigen::MatrixXd A;          // rows × (T·m) or empty
  Eigen::VectorXd c;          // size rows
  int num_controls() const { return static_cast<int>(lower.size()); }
  int dimension() const { return steps * num_controls(); }
  bool IsValid(std::string* why) const;
};

// Adds the columns of U (names u<s>_<i>) and the rate / linear rows. Precondition: IsValid().
// Returns false (and adds nothing) when a column's box ∩ max-step interval is empty.
bool AddActionVariables(const ActionLimits& limits, MilpModel* model, std::vector<int>* columns);

// Largest violation of any hard limit at U (0 when all hold); *which names it (may be null).
double ActionLimitsViolation(const ActionLimits& limits, const Eigen::VectorXd& U,
                             std::string* which);

// A random U satisfying box, rate and max-step limits (not A): each u_s uniform on its interval
// given u_{s−1}. Returns false when some interval is empty. Deterministic given *rng.
bool SampleWithinLimits(const ActionLimits& limits, std::mt19937_64* rng, Eigen::VectorXd* U);

}  // namespace safetune
