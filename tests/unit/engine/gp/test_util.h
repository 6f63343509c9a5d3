// Helpers shared by the GP tests: seeded data sets and draws from a known GP.
#pragma once

#include <cstdint>
#include <random>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "engine/gp/hyperparameters.h"
#include "engine/gp/kernel.h"

namespace safetune::gp::testing {

// n×d inputs uniform on [lo, hi]^d.
inline Eigen::MatrixXd UniformInputs(int n, int d, double lo, double hi, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(lo, hi);
  Eigen::MatrixXd x(n, d);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < d; ++k) x(i, k) = u(rng);
  }
  return x;
}

// Kernel matrix K(a, b) for rows-as-points inputs, with the given hyperparameters.
inline Eigen::MatrixXd KernelMatrix(KernelType type, const Hyperparameters& h,
                                    const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  const Eigen::VectorXd inv_ls = h.length_scales.cwiseInverse();
  Eigen::MatrixXd r2(a.rows(), b.rows());
  ScaledSquaredDistances(a.transpose(), b.transpose(), inv_ls, r2);
  Eigen::MatrixXd k(a.rows(), b.rows());
  EvaluateKernel(type, h.signal_std * h.signal_std, r2, k, nullptr);
  return k;
}

// y = m + f(x) + ε with f drawn from the GP prior.
inline Eigen::VectorXd DrawFromGp(KernelType type, const Hyperparameters& h,
                                  const Eigen::MatrixXd& x, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  const Eigen::Index n = x.rows();
  Eigen::MatrixXd k = KernelMatrix(type, h, x, x);
  k.diagonal().array() += h.noise_std * h.noise_std + 1e-10;
  const Eigen::LLT<Eigen::MatrixXd> llt(k);
  Eigen::VectorXd z(n);
  for (Eigen::Index i = 0; i < n; ++i) z[i] = normal(rng);
  Eigen::VectorXd y = llt.matrixL() * z;
  y.array() += h.mean;
  return y;
}

inline Hyperparameters MakeHyper(double mean, double length_scale, double signal, double noise,
                                 int d = 1) {
  Hyperparameters h;
  h.mean = mean;
  h.length_scales = Eigen::VectorXd::Constant(d, length_scale);
  h.signal_std = signal;
  h.noise_std = noise;
  return h;
}

}  // namespace safetune::gp::testing
