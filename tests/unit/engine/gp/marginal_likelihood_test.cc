#include "engine/gp/marginal_likelihood.h"

#include <cmath>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "engine/gp/hyperparameters.h"
#include "tests/unit/engine/gp/test_util.h"

namespace safetune::gp {
namespace {

constexpr KernelType kAllKernels[] = {KernelType::kSquaredExponential, KernelType::kMatern32,
                                      KernelType::kMatern52};

TEST(MarginalLikelihood, OnePointIsAGaussianDensity) {
  Eigen::MatrixXd x(1, 1);
  x << 0.4;
  Eigen::VectorXd y(1);
  y << 0.9;
  const Hyperparameters h = testing::MakeHyper(0.2, 1.5, 0.6, 0.3);
  for (KernelType t : kAllKernels) {
    MarginalLikelihood lml(t, x, y, JitterOptions{});
    double value = 0.0;
    ASSERT_TRUE(lml.Evaluate(h.ToLogVector().data(), &value, nullptr));
    const double var = 0.36 + 0.09;
    const double expected = -0.5 * (0.7 * 0.7) / var - 0.5 * std::log(2 * std::numbers::pi * var);
    EXPECT_NEAR(value, expected, 1e-14) << ToString(t);
  }
}

TEST(MarginalLikelihood, TwoPointsMatchExplicitInverse) {
  Eigen::MatrixXd x(1, 2);
  x << 0.0, 1.0;
  Eigen::VectorXd y(2);
  y << 0.5, -0.25;
  const Hyperparameters h = testing::MakeHyper(0.1, 0.8, 1.2, 0.4);
  MarginalLikelihood lml(KernelType::kSquaredExponential, x, y, JitterOptions{});
  double value = 0.0;
  ASSERT_TRUE(lml.Evaluate(h.ToLogVector().data(), &value, nullptr));
  const double a = 1.44 + 0.16;
  const double b = 1.44 * std::exp(-0.5 / 0.64);
  const double det = a * a - b * b;
  const double r0 = 0.4, r1 = -0.35;
  const double quad = (a * r0 * r0 - 2 * b * r0 * r1 + a * r1 * r1) / det;
  const double expected = -0.5 * quad - 0.5 * std::log(det) - std::log(2 * std::numbers::pi);
  EXPECT_NEAR(value, expected, 1e-14);
}

// Central-difference check of the analytic gradient, every kernel, d = 1 and d = 3.
TEST(MarginalLikelihood, GradientMatchesFiniteDifferences) {
  for (int d : {1, 3}) {
    const int n = 12;
    const Eigen::MatrixXd x = testing::UniformInputs(n, d, -2.0, 2.0, 11 + d);
    std::mt19937_64 rng(5 + d);
    std::normal_distribution<double> normal(0.0, 1.0);
    Eigen::VectorXd y(n);
    for (int i = 0; i < n; ++i) y[i] = std::sin(x(i, 0)) + 0.3 * normal(rng);
    for (KernelType t : kAllKernels) {
      MarginalLikelihood lml(t, x.transpose(), y, JitterOptions{});
      Eigen::VectorXd theta(d + 3);
      theta[0] = 0.3;
      for (int k = 0; k < d; ++k) theta[1 + k] = std::log(0.6 + 0.4 * k);
      theta[d + 1] = std::log(0.9);
      theta[d + 2] = std::log(0.25);
      double value = 0.0;
      Eigen::VectorXd grad(d + 3);
      ASSERT_TRUE(lml.Evaluate(theta.data(), &value, grad.data()));
      ASSERT_EQ(lml.last_jitter(), 0.0);
      for (int i = 0; i < d + 3; ++i) {
        const double h = 1e-5;
        Eigen::VectorXd plus = theta, minus = theta;
        plus[i] += h;
        minus[i] -= h;
        double fp = 0.0, fm = 0.0;
        ASSERT_TRUE(lml.Evaluate(plus.data(), &fp, nullptr));
        ASSERT_TRUE(lml.Evaluate(minus.data(), &fm, nullptr));
        const double fd = (fp - fm) / (2 * h);
        EXPECT_NEAR(grad[i], fd, 1e-6 * std::max(1.0, std::abs(fd)))
            << ToString(t) << " d=" << d << " parameter " << i;
      }
    }
  }
}

TEST(MarginalLikelihood, NoDataIsZeroWithZeroGradient) {
  MarginalLikelihood lml(KernelType::kMatern52, Eigen::MatrixXd(1, 0), Eigen::VectorXd(0),
                         JitterOptions{});
  const Eigen::VectorXd theta = testing::MakeHyper(0, 1, 1, 0.1).ToLogVector();
  double value = 1.0;
  Eigen::VectorXd grad = Eigen::VectorXd::Ones(4);
  ASSERT_TRUE(lml.Evaluate(theta.data(), &value, grad.data()));
  EXPECT_EQ(value, 0.0);
  EXPECT_EQ(grad, Eigen::VectorXd::Zero(4));
}

TEST(HyperPrior, SafeOptValuesAndGradient) {
  const HyperPrior p = SafeOptAdmetsPrior();
  ASSERT_TRUE(p.mean && p.log_length_scale && p.log_signal_std && p.log_noise_std);
  EXPECT_EQ(p.mean->mean, 0.157);
  EXPECT_EQ(p.log_length_scale->variance, 0.0075);
  EXPECT_NEAR(std::exp(p.log_length_scale->mean), 1.80, 0.01);
  EXPECT_NEAR(std::exp(p.log_signal_std->mean), 0.325, 0.001);
  EXPECT_NEAR(std::exp(p.log_noise_std->mean), 0.33, 0.001);
  Eigen::VectorXd theta(4);
  theta << 0.3, 0.4, -1.0, -1.3;
  Eigen::VectorXd grad = Eigen::VectorXd::Zero(4);
  p.LogDensity(theta, grad.data());
  for (int i = 0; i < 4; ++i) {
    const double h = 1e-6;
    Eigen::VectorXd plus = theta, minus = theta;
    plus[i] += h;
    minus[i] -= h;
    const double fd = (p.LogDensity(plus, nullptr) - p.LogDensity(minus, nullptr)) / (2 * h);
    EXPECT_NEAR(grad[i], fd, 1e-5 * std::max(1.0, std::abs(fd))) << i;
  }
  HyperPrior flat;
  EXPECT_EQ(flat.LogDensity(theta, nullptr), 0.0);
}

}  // namespace
}  // namespace safetune::gp
