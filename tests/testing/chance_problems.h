// Shared test problems and checkers for the chance constraints (tests of engine/safety and
// engine/milp): a random linearized chance specification and the Monte-Carlo estimate of the
// probability that the constraint holds, against which the linearization is checked.
//
//   std::mt19937_64 rng(11);
//   const LinearizedChanceSpec s = fixtures::MakeChanceSpec(3, 4, &rng);
//   const double p = fixtures::MonteCarloChanceProbability(s, U, /*d=*/0, 100000, &rng);
#pragma once

#include <cmath>
#include <random>

#include <Eigen/Core>

#include "engine/safety/linearized_chance.h"

namespace safetune::fixtures {

// nx states, nu controls: Ā = I, σ_A ~ 0.02 |N(0, 1)|, B̄ ~ 0.5 N(0, 1),
// σ_B ~ 0.05 + 0.05 |N(0, 1)|, x_t ~ 0.3 N(0, 1), x_ref = 0, radius 0.7 and ε = 0.1 per state.
inline LinearizedChanceSpec MakeChanceSpec(int nx, int nu, std::mt19937_64* rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  LinearizedChanceSpec s;
  s.A_bar = Eigen::MatrixXd::Identity(nx, nx);
  s.sigma_A.resize(nx, nx);
  s.B_bar.resize(nx, nu);
  s.sigma_B.resize(nx, nu);
  for (Eigen::Index i = 0; i < s.sigma_A.size(); ++i)
    s.sigma_A.data()[i] = 0.02 * std::abs(n01(*rng));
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

// Fraction of `n` Monte Carlo draws of the ensemble's propagated matrices (independent
// Gaussians around Ā, B̄ with std σ_A, σ_B) for which |x_{t+T,d} − x^r_d| <= r_d under U.
inline double MonteCarloChanceProbability(const LinearizedChanceSpec& s, const Eigen::VectorXd& U,
                                          int d, int n, std::mt19937_64* rng) {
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

}  // namespace safetune::fixtures
