// The log marginal likelihood of GP regression and its analytic gradient.
//
//   log p(y | θ) = −½ rᵀ K_y⁻¹ r − ½ log|K_y| − (n/2) log 2π,   r = y − m,  K_y = K + (σ_n² + j) I
//   ∂/∂m         = 1ᵀ α,                                         α = K_y⁻¹ r
//   ∂/∂θ_i       = ½ tr((ααᵀ − K_y⁻¹) ∂K_y/∂θ_i)                for the log-parameters
// with θ laid out as in hyperparameters.h. The jitter j comes from the ladder (safe_cholesky.h) and
// is treated as a constant: it is a numerical rescue, not a model parameter. This is the inner loop
// of the MAP fit, so it owns preallocated n×n workspaces and does not allocate per call; it is
// therefore not safe to call concurrently on one object.
//
// Usage:
//   MarginalLikelihood lml(KernelType::kSquaredExponential, x /*d×n*/, y, JitterOptions{});
//   double value; Eigen::VectorXd grad(lml.num_parameters());
//   if (!lml.Evaluate(theta.data(), &value, grad.data())) { ... }  // past the jitter ladder
#pragma once

#include <vector>

#include <Eigen/Core>

#include "engine/gp/kernel.h"
#include "engine/gp/safe_cholesky.h"

namespace safetune::gp {

class MarginalLikelihood {
 public:
  // x is d×n (points are columns), y has n entries; both are copied. Precondition: d >= 1,
  // x.cols() == y.size(), jitter.IsValid().
  MarginalLikelihood(KernelType kernel, const Eigen::MatrixXd& x, const Eigen::VectorXd& y,
                     const JitterOptions& jitter);

  int input_dim() const { return static_cast<int>(x_.rows()); }
  int num_observations() const { return static_cast<int>(y_.size()); }
  int num_parameters() const { return input_dim() + 3; }

  // theta has num_parameters() entries; gradient (may be null) receives ∂ log p / ∂θ.
  // Returns false when K_y cannot be factored within the ladder or the value is not finite.
  bool Evaluate(const double* theta, double* value, double* gradient);

  // Jitter used by the last successful Evaluate.
  double last_jitter() const { return last_jitter_; }

 private:
  KernelType kernel_;
  JitterOptions jitter_options_;
  Eigen::MatrixXd x_;
  Eigen::VectorXd y_;
  std::vector<Eigen::MatrixXd> squared_differences_;  // per dimension, unscaled, n×n
  // Workspaces, n×n or n.
  Eigen::MatrixXd r2_, k_, factor_, l_, w_;
  Eigen::VectorXd resid_, alpha_, inv_length_scales_;
  double last_jitter_ = 0.0;
};

}  // namespace safetune::gp
