// Incremental GP posterior on a fixed set of points (the ADMETS amplitude grid).
//
// The posterior at m fixed points needs V = L⁻¹ K(X, X*) (n×m): O(n²m) from scratch. When the GP
// only appended observations since the last call (GaussianProcess::AddObservation, same
// hyperparameters and scaling), V gains one row per observation, computed in O(n·m), and the mean
// and variances are updated in O(m). Any full refactor of the GP (SetData, SetHyperparameters,
// Fit, a jitter fallback, or a different GP object) makes the next Update recompute from scratch.
// The cache check costs O(n).
// The result equals GaussianProcess::Predict up to floating-point rounding (tests: 1e-12).
//
// Usage:
//   GridPredictor grid(amplitudes /*m×d*/);
//   const Posterior& p = grid.Update(gp);    // reference valid until the next Update
//   gp.AddObservation(x, y);
//   const Posterior& q = grid.Update(gp);    // O(n·m)
#pragma once

#include <cstdint>

#include <Eigen/Core>

#include "engine/gp/gaussian_process.h"

namespace safetune::gp {

class GridPredictor {
 public:
  // points is m×d (rows are points), copied. The GP passed to Update must have d == points.cols().
  explicit GridPredictor(const Eigen::MatrixXd& points);

  int num_points() const { return static_cast<int>(points_.cols()); }
  // Brings the posterior up to date with gp and returns it (raw units). Does not allocate when
  // only observations were appended and the capacity suffices.
  const Posterior& Update(const GaussianProcess& gp);

 private:
  Eigen::MatrixXd points_;                   // d×m raw
  Eigen::MatrixXd points_work_;              // d×m under the GP's scaling
  Eigen::MatrixXd vt_;                       // m × capacity: column i is row i of V
  Eigen::VectorXd mean_work_, latent_work_;  // m, working units
  Eigen::MatrixXd r2_row_, k_row_;           // 1×m scratch
  // Cache key: the GP's address and factor revision, plus the factor's diagonal and β for the
  // cached rows (so that another object assigned into the same address is never mistaken for it).
  const GaussianProcess* source_ = nullptr;  // identity only; not owned
  std::uint64_t revision_ = 0;
  int n_ = 0;
  Eigen::VectorXd cached_pivots_, cached_beta_;  // capacity; the first n_ entries are valid
  Posterior posterior_;
};

}  // namespace safetune::gp
