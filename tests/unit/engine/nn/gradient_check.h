// Central finite-difference gradient checks shared by the engine/nn and engine/acquisition tests.
#pragma once

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>

#include <gtest/gtest.h>
#include <Eigen/Core>

namespace safetune::nn::testing {

// Numerical gradient of f at x by central differences with step h·max(1, |x_i|).
inline Eigen::VectorXd NumericalGradient(const std::function<double(const Eigen::VectorXd&)>& f,
                                         const Eigen::VectorXd& x, double h = 1e-6) {
  Eigen::VectorXd g(x.size());
  Eigen::VectorXd xp = x;
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    const double step = h * std::max(1.0, std::abs(x(i)));
    xp(i) = x(i) + step;
    const double fp = f(xp);
    xp(i) = x(i) - step;
    const double fm = f(xp);
    xp(i) = x(i);
    g(i) = (fp - fm) / (2.0 * step);
  }
  return g;
}

// Relative error between an analytic and a numerical gradient: every entry must satisfy
// |a_i − n_i| <= tol · max(|a_i|, |n_i|, floor), with floor = 1e-3 · max(1e-3, ‖a‖_∞) so that
// entries that are (near) zero are compared on the gradient's own scale.
inline ::testing::AssertionResult GradientsMatch(const Eigen::VectorXd& analytic,
                                                 const Eigen::VectorXd& numerical,
                                                 double tol = 1e-6) {
  if (analytic.size() != numerical.size())
    return ::testing::AssertionFailure()
           << "size mismatch " << analytic.size() << " vs " << numerical.size();
  if (!analytic.allFinite()) return ::testing::AssertionFailure() << "analytic not finite";
  const double floor = 1e-3 * std::max(1e-3, analytic.cwiseAbs().maxCoeff());
  double worst = 0.0;
  Eigen::Index worst_i = 0;
  for (Eigen::Index i = 0; i < analytic.size(); ++i) {
    const double denom = std::max({std::abs(analytic(i)), std::abs(numerical(i)), floor});
    const double rel = std::abs(analytic(i) - numerical(i)) / denom;
    if (rel > worst) {
      worst = rel;
      worst_i = i;
    }
  }
  if (worst <= tol) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure()
         << "worst relative error " << worst << " at entry " << worst_i << ": analytic "
         << analytic(worst_i) << " vs numerical " << numerical(worst_i);
}

}  // namespace safetune::nn::testing
