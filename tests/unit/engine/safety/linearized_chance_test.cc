#include "engine/safety/linearized_chance.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "engine/milp/cbc_solver.h"

namespace safetune {
namespace {

LinearizedChanceSpec RandomSpec(int nx, int nu, std::mt19937_64* rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  LinearizedChanceSpec s;
  s.A_bar = Eigen::MatrixXd::Identity(nx, nx);
  s.sigma_A.resize(nx, nx);
  s.B_bar.resize(nx, nu);
  s.sigma_B.resize(nx, nu);
  for (Eigen::Index i = 0; i < s.sigma_A.size(); ++i) s.sigma_A.data()[i] = 0.02 * std::abs(n01(*rng));
  for (Eigen::Index i = 0; i < s.B_bar.size(); ++i) {
    s.B_bar.data()[i] = 0.5 * n01(*rng);
    s.sigma_B.data()[i] = 0.05 + 0.05 * std::abs(n01(*rng));
  }
  s.x_t.resize(nx);
  for (int d = 0; d < nx; ++d) s.x_t(d) = 0.3 * n01(*rng);
  s.x_ref = Eigen::VectorXd::Zero(nx);
  s.radius = Eigen::VectorXd::Constant(nx, 0.7);
  s.epsilon = Eigen::VectorXd::Constant(nx, 0.1);
  return s;
}

// Fraction of Monte Carlo draws of the ensemble's propagated matrices (independent Gaussians
// around Ā, B̄ with std σ_A, σ_B) for which |x_{t+T,d} − x^r_d| <= r_d.
double MonteCarloProbability(const LinearizedChanceSpec& s, const Eigen::VectorXd& U, int d,
                             int n, std::mt19937_64* rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  int inside = 0;
  for (int i = 0; i < n; ++i) {
    double x = 0.0;
    for (Eigen::Index j = 0; j < s.x_t.size(); ++j)
      x += (s.A_bar(d, j) + s.sigma_A(d, j) * n01(*rng)) * s.x_t(j);
    for (Eigen::Index j = 0; j < U.size(); ++j)
      x += (s.B_bar(d, j) + s.sigma_B(d, j) * n01(*rng)) * U(j);
    inside += std::abs(x - s.x_ref(d)) <= s.radius(d);
  }
  return static_cast<double>(inside) / n;
}

// Points on the boundary of the linearized constraint (the hardest admitted points) satisfy the
// original chance constraint, by Monte Carlo, at several ε and confidence levels.
TEST(LinearizedChance, AdmittedBoundaryPointsAreSafeByMonteCarlo) {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> n01(0.0, 1.0);
  const int nx = 3, nu = 4;
  for (double eps : {0.02, 0.1, 0.3}) {
    LinearizedChanceSpec s = RandomSpec(nx, nu, &rng);
    s.epsilon.setConstant(eps);
    for (double p : {0.505, 0.9}) {
      const double target = std::max(p, 1.0 - eps);
      for (int trial = 0; trial < 6; ++trial) {
        Eigen::VectorXd dir(nu);
        for (int j = 0; j < nu; ++j) dir(j) = n01(rng);
        // Bisection on t for Margin(t·dir) = 0, starting from an admitted t = 0 if possible.
        if (s.Margin(Eigen::VectorXd::Zero(nu), p, nullptr) < 0.0) continue;
        double lo = 0.0, hi = 1.0;
        while (s.Margin(hi * dir, p, nullptr) >= 0.0 && hi < 1e3) hi *= 2.0;
        for (int it = 0; it < 60; ++it) {
          const double mid = 0.5 * (lo + hi);
          (s.Margin(mid * dir, p, nullptr) >= 0.0 ? lo : hi) = mid;
        }
        const Eigen::VectorXd U = lo * dir;
        ASSERT_GE(s.Margin(U, p, nullptr), 0.0);
        const int n = 100000;
        for (int d = 0; d < nx; ++d) {
          const double mc = MonteCarloProbability(s, U, d, n, &rng);
          const double se = std::sqrt(target * (1 - target) / n);
          EXPECT_GE(mc, target - 4 * se) << "eps " << eps << " p " << p << " d " << d;
          EXPECT_GE(s.GaussianProbability(U, d), target - 1e-12);
        }
      }
    }
  }
}

// Through the MILP: minimise −(a·U) subject to the rows; the optimum is on the boundary, and the
// rows with the chosen level imply the chance constraint.
TEST(LinearizedChance, MilpRowsAdmitOnlySafeActions) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n01(0.0, 1.0);
  CbcMilpSolver cbc;
  for (double eps : {0.05, 0.2}) {
    LinearizedChanceSpec s = RandomSpec(3, 4, &rng);
    s.epsilon.setConstant(eps);
    s.lambda = 0.1;
    MilpModel m;
    std::vector<int> u;
    for (int j = 0; j < 4; ++j) u.push_back(m.AddVariable(-2.0, 2.0, false, "u" + std::to_string(j)));
    LinearizedChanceEncoding enc;
    AddLinearizedChanceConstraints(s, u, &m, &enc);
    for (int j = 0; j < 4; ++j) m.AddCost(u[j], -n01(rng));
    const MilpResult r = cbc.Solve(m, MilpSolver::Options{});
    ASSERT_EQ(r.model_status, MilpModelStatus::kOptimal) << r.BriefReport();
    Eigen::VectorXd U(4);
    for (int j = 0; j < 4; ++j) U(j) = r.x(u[j]);
    int level = 0;
    for (int k = 0; k < static_cast<int>(enc.level_columns.size()); ++k)
      if (r.x(enc.level_columns[k]) > 0.5) level = k;
    const double p = enc.levels[level];
    EXPECT_GE(s.Margin(U, p, nullptr), -1e-7);
    const double target = std::max(p, 1.0 - eps);
    for (int d = 0; d < 3; ++d) {
      const double mc = MonteCarloProbability(s, U, d, 100000, &rng);
      EXPECT_GE(mc, target - 4 * std::sqrt(target * (1 - target) / 1e5)) << d;
    }
  }
}

TEST(LinearizedChance, ValidatesShapes) {
  std::mt19937_64 rng(1);
  LinearizedChanceSpec s = RandomSpec(3, 4, &rng);
  std::string why;
  EXPECT_TRUE(s.IsValid(4, &why)) << why;
  EXPECT_FALSE(s.IsValid(5, &why));
  EXPECT_NE(why.find("B_bar"), std::string::npos);
  s.epsilon(1) = 0.0;
  EXPECT_FALSE(s.IsValid(4, &why));
}

}  // namespace
}  // namespace safetune
