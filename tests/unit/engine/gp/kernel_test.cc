#include "engine/gp/kernel.h"

#include <cmath>

#include <gtest/gtest.h>

namespace safetune::gp {
namespace {

constexpr KernelType kAllKernels[] = {KernelType::kSquaredExponential, KernelType::kMatern32,
                                      KernelType::kMatern52};

double KernelAt(KernelType type, double sf2, double r2) {
  Eigen::MatrixXd r(1, 1);
  r(0, 0) = r2;
  Eigen::MatrixXd k(1, 1);
  EvaluateKernel(type, sf2, r, k, nullptr);
  return k(0, 0);
}

TEST(Kernel, MatchesClosedForms) {
  const double sf2 = 0.7;
  const double r = 1.3;
  EXPECT_NEAR(KernelAt(KernelType::kSquaredExponential, sf2, r * r), sf2 * std::exp(-0.5 * r * r),
              1e-15);
  EXPECT_NEAR(KernelAt(KernelType::kMatern32, sf2, r * r),
              sf2 * (1 + std::sqrt(3.0) * r) * std::exp(-std::sqrt(3.0) * r), 1e-15);
  EXPECT_NEAR(KernelAt(KernelType::kMatern52, sf2, r * r),
              sf2 * (1 + std::sqrt(5.0) * r + 5.0 * r * r / 3.0) * std::exp(-std::sqrt(5.0) * r),
              1e-15);
  for (KernelType t : kAllKernels) EXPECT_EQ(KernelAt(t, sf2, 0.0), sf2) << ToString(t);
}

TEST(Kernel, NamesRoundTrip) {
  for (KernelType t : kAllKernels) EXPECT_EQ(KernelTypeFromString(ToString(t)), t);
  EXPECT_FALSE(KernelTypeFromString("rbf"));
}

TEST(Kernel, DistancesAreArdAndNonNegativeForNearDuplicates) {
  Eigen::MatrixXd a(2, 2);
  a << 1.0, 1.0 + 1e-9,  //
      -2.0, -2.0;
  Eigen::MatrixXd b(2, 1);
  b << 0.0, 0.0;
  Eigen::Vector2d inv_ls(2.0, 0.5);
  Eigen::MatrixXd out(2, 1);
  ScaledSquaredDistances(a, b, inv_ls, out);
  EXPECT_NEAR(out(0, 0), 4.0 + 1.0, 1e-14);
  Eigen::MatrixXd self(2, 2);
  ScaledSquaredDistances(a, a, inv_ls, self);
  EXPECT_EQ(self(0, 0), 0.0);
  EXPECT_GT(self(0, 1), 0.0);
  EXPECT_NEAR(self(0, 1), 4e-18, 1e-22);
}

// ∂k/∂log ℓ_j = factor ∘ D_j, checked by central differences in log ℓ for d = 2.
TEST(Kernel, LengthScaleFactorMatchesFiniteDifferences) {
  Eigen::MatrixXd x(2, 4);
  x << 0.0, 0.3, -1.2, 2.0,  //
      1.0, 0.1, 0.5, -0.7;
  const Eigen::Vector2d log_ls(std::log(0.8), std::log(1.7));
  const double sf2 = 1.4;
  auto kernel = [&](const Eigen::Vector2d& ll, KernelType t) {
    Eigen::MatrixXd r2(4, 4);
    ScaledSquaredDistances(x, x, (-ll.array()).exp().matrix(), r2);
    Eigen::MatrixXd k(4, 4);
    EvaluateKernel(t, sf2, r2, k, nullptr);
    return k;
  };
  for (KernelType t : kAllKernels) {
    Eigen::MatrixXd r2(4, 4);
    ScaledSquaredDistances(x, x, (-log_ls.array()).exp().matrix(), r2);
    Eigen::MatrixXd k(4, 4);
    Eigen::MatrixXd factor;
    EvaluateKernel(t, sf2, r2, k, &factor);
    for (int j = 0; j < 2; ++j) {
      Eigen::Vector2d plus = log_ls, minus = log_ls;
      const double h = 1e-6;
      plus[j] += h;
      minus[j] -= h;
      const Eigen::MatrixXd fd = (kernel(plus, t) - kernel(minus, t)) / (2 * h);
      Eigen::MatrixXd dj(4, 4);
      for (int a = 0; a < 4; ++a) {
        for (int b = 0; b < 4; ++b) {
          const double t2 = (x(j, a) - x(j, b)) / std::exp(log_ls[j]);
          dj(a, b) = t2 * t2;
        }
      }
      const Eigen::MatrixXd analytic = factor.cwiseProduct(dj);
      EXPECT_LT((fd - analytic).cwiseAbs().maxCoeff(), 1e-8) << ToString(t) << " dim " << j;
    }
  }
}

}  // namespace
}  // namespace safetune::gp
