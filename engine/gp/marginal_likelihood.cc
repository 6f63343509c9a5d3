#include "engine/gp/marginal_likelihood.h"

#include <cassert>
#include <cmath>
#include <numbers>

#include "engine/gp/hyperparameters.h"

namespace safetune::gp {

MarginalLikelihood::MarginalLikelihood(KernelType kernel, const Eigen::MatrixXd& x,
                                       const Eigen::VectorXd& y, const JitterOptions& jitter)
    : kernel_(kernel), jitter_options_(jitter), x_(x), y_(y) {
  assert(x.rows() >= 1 && x.cols() == y.size());
  const Eigen::Index d = x.rows();
  const Eigen::Index n = x.cols();
  squared_differences_.resize(static_cast<std::size_t>(d));
  for (Eigen::Index k = 0; k < d; ++k) {
    Eigen::MatrixXd& s = squared_differences_[static_cast<std::size_t>(k)];
    s.resize(n, n);
    for (Eigen::Index j = 0; j < n; ++j) {
      for (Eigen::Index i = 0; i < n; ++i) {
        const double t = x(k, i) - x(k, j);
        s(i, j) = t * t;
      }
    }
  }
  r2_.resize(n, n);
  k_.resize(n, n);
  factor_.resize(n, n);
  l_.resize(n, n);
  w_.resize(n, n);
  resid_.resize(n);
  alpha_.resize(n);
  inv_length_scales_.resize(d);
}

bool MarginalLikelihood::Evaluate(const double* theta, double* value, double* gradient) {
  const int d = input_dim();
  const Eigen::Index n = y_.size();
  const double mean = theta[MeanIndex()];
  for (int k = 0; k < d; ++k) inv_length_scales_[k] = std::exp(-theta[LogLengthScaleIndex(k)]);
  const double sf2 = std::exp(2.0 * theta[LogSignalStdIndex(d)]);
  const double sn2 = std::exp(2.0 * theta[LogNoiseStdIndex(d)]);
  if (!std::isfinite(sf2) || !std::isfinite(sn2) || !inv_length_scales_.allFinite()) return false;

  const double log_2pi = std::log(2.0 * std::numbers::pi);
  if (n == 0) {
    *value = 0.0;
    if (gradient) Eigen::Map<Eigen::VectorXd>(gradient, num_parameters()).setZero();
    last_jitter_ = 0.0;
    return true;
  }

  r2_.noalias() = squared_differences_[0] * (inv_length_scales_[0] * inv_length_scales_[0]);
  for (int k = 1; k < d; ++k) {
    r2_.noalias() += squared_differences_[static_cast<std::size_t>(k)] *
                     (inv_length_scales_[k] * inv_length_scales_[k]);
  }
  EvaluateKernel(kernel_, sf2, r2_, k_, gradient ? &factor_ : nullptr);

  // Factor K + σ_n² I; k_'s diagonal is exactly σ_f² for every kernel (g(0) = 1), so it is reset
  // after use instead of keeping a second n×n copy.
  k_.diagonal().array() += sn2;
  const CholeskyResult chol = SafeCholesky(k_, jitter_options_, l_);
  k_.diagonal().setConstant(sf2);
  if (!chol.ok) return false;
  last_jitter_ = chol.jitter;

  const Eigen::TriangularView<Eigen::MatrixXd, Eigen::Lower> l = l_.triangularView<Eigen::Lower>();
  resid_ = y_.array() - mean;
  alpha_ = resid_;
  l.solveInPlace(alpha_);  // alpha_ = β = L⁻¹ r
  const double quad = alpha_.squaredNorm();
  const double log_det_half = l_.diagonal().array().log().sum();
  *value = -0.5 * quad - log_det_half - 0.5 * static_cast<double>(n) * log_2pi;
  if (!std::isfinite(*value)) return false;
  if (!gradient) return true;

  l_.transpose().triangularView<Eigen::Upper>().solveInPlace(alpha_);  // alpha_ = α = K_y⁻¹ r
  // w_ = ααᵀ − K_y⁻¹.
  w_.setIdentity();
  l.solveInPlace(w_);
  l_.transpose().triangularView<Eigen::Upper>().solveInPlace(w_);
  w_ = alpha_ * alpha_.transpose() - w_;

  Eigen::Map<Eigen::VectorXd> g(gradient, num_parameters());
  g[MeanIndex()] = alpha_.sum();
  for (int k = 0; k < d; ++k) {
    const double s = inv_length_scales_[k] * inv_length_scales_[k];
    g[LogLengthScaleIndex(k)] =
        0.5 * s *
        (w_.array() * factor_.array() * squared_differences_[static_cast<std::size_t>(k)].array())
            .sum();
  }
  g[LogSignalStdIndex(d)] = (w_.array() * k_.array()).sum();
  g[LogNoiseStdIndex(d)] = sn2 * w_.trace();
  return g.allFinite();
}

}  // namespace safetune::gp
