#include "engine/gp/grid_predictor.h"

#include <algorithm>
#include <cassert>

namespace safetune::gp {

GridPredictor::GridPredictor(const Eigen::MatrixXd& points) : points_(points.transpose()) {
  const Eigen::Index m = points_.cols();
  points_work_.resize(points_.rows(), m);
  mean_work_.resize(m);
  latent_work_.resize(m);
  r2_row_.resize(1, m);
  k_row_.resize(1, m);
  posterior_.mean.resize(m);
  posterior_.latent_variance.resize(m);
  posterior_.predictive_variance.resize(m);
}

const Posterior& GridPredictor::Update(const GaussianProcess& gp) {
  assert(gp.input_dim() == points_.rows());
  const Eigen::Index m = points_.cols();
  const DataScaling& s = gp.scaling_;
  bool same = source_ == &gp && revision_ == gp.revision_ && gp.n_ >= n_;
  if (same && n_ > 0) {
    same = cached_pivots_.head(n_) == gp.chol_.diagonal().head(n_) &&
           cached_beta_.head(n_) == gp.beta_.head(n_);
  }
  if (!same) {
    source_ = &gp;
    revision_ = gp.revision_;
    n_ = 0;
    points_work_ =
        (points_.array().colwise() - s.input_shift.array()).colwise() / s.input_scale.array();
    mean_work_.setConstant(gp.mean_work_);
    latent_work_.setConstant(gp.signal_var_work_);
  }
  if (vt_.cols() < gp.n_) {
    const Eigen::Index capacity = std::max<Eigen::Index>(gp.capacity_, 2 * vt_.cols());
    vt_.conservativeResize(m, capacity);
    cached_pivots_.conservativeResize(capacity);
    cached_beta_.conservativeResize(capacity);
  }
  for (int i = n_; i < gp.n_; ++i) {
    ScaledSquaredDistances(gp.x_work_.col(i), points_work_, gp.inv_length_scales_work_, r2_row_);
    EvaluateKernel(gp.options_.kernel, gp.signal_var_work_, r2_row_, k_row_, nullptr);
    // Row i of V = L⁻¹ K*: (k_i − Σ_{j<i} L_ij v_j) / L_ii.
    Eigen::Block<Eigen::MatrixXd, Eigen::Dynamic, 1, true> v = vt_.col(i);
    v = k_row_.transpose();
    if (i > 0) v.noalias() -= vt_.leftCols(i) * gp.chol_.row(i).head(i).transpose();
    v /= gp.chol_(i, i);
    mean_work_ += gp.beta_[i] * v;
    latent_work_ -= v.cwiseAbs2();
    cached_pivots_[i] = gp.chol_(i, i);
    cached_beta_[i] = gp.beta_[i];
  }
  n_ = gp.n_;
  const double s_y = s.output_scale;
  const double s_y2 = s_y * s_y;
  posterior_.mean.array() = s.output_shift + s_y * mean_work_.array();
  posterior_.latent_variance.array() = latent_work_.array().max(0.0) * s_y2;
  posterior_.predictive_variance.array() =
      posterior_.latent_variance.array() + s_y2 * gp.noise_var_work_;
  return posterior_;
}

}  // namespace safetune::gp
