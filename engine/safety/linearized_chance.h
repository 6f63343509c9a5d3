// The linearized ensemble-dynamics chance constraint (aircraft, horizon T >= 1; algorithm.md §3).
//
// The ensemble, linearized about the current state, predicts x_{t+T} ≈ Ā x_t + B̄ U, and the
// element-wise std of the members' propagated matrices gives σ_X (for Ā) and σ_U (for B̄). Under
// the Gaussian model with independent entries, x_{t+T,d} has mean m_d(U) + x^r_d, where
// m_d(U) = (Ā x_t + B̄ U − x^r)_d, and std
//     √(Σ_d' σ²_{X,dd'} x²_{d'} + Σ_j σ²_{U,dj} U_j²)  <=  Σ σ_{X,dd'}|x_{d'}| + Σ σ_{U,dj}|U_j| = s_d(U)
// (triangle inequality; linear once |U_j| <= U⁺_j + U⁻_j with U = U⁺ − U⁻, U± >= 0). With
// z = Φ⁻¹(1 − (1 − p)/2) the two rows  m_d + z s_d <= r_d  and  −m_d + z s_d <= r_d  imply
// Pr{|x_{t+T,d} − x^r_d| <= r_d} >= p (each tail gets (1 − p)/2). The bound is per dimension; no
// union bound over dimensions is taken (docs/decisions/milp.md).
//
// Confidence levels (Schrum & Gombolay 2019): one-hot binaries c_k pick a level p_k from
// confidence_levels; dimension d is then enforced at max(p_k, 1 − ε_d), so 1 − ε_d is a hard
// floor, and the objective rewards λ Φ⁻¹(p_k), letting the MILP trade information against a
// higher safety level. Each (level, dimension, sign) row carries a big-M term M(1 − c_k) with M
// from interval arithmetic over the action box.
//
// Usage:
//   LinearizedChanceSpec spec;  spec.A_bar = ...;  ...;  spec.epsilon = 0.05 * ones;
//   LinearizedChanceEncoding enc;
//   AddLinearizedChanceConstraints(spec, u_columns, &model, &enc);   // adds −λΦ⁻¹(p_k) c_k costs
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/milp/milp_model.h"

namespace safetune {

struct LinearizedChanceSpec {
  Eigen::MatrixXd A_bar;    // n_x × n_x, mean propagated state matrix Ā_T
  Eigen::MatrixXd B_bar;    // n_x × n_u (n_u = T·m, columns in the order of U), B̄_T
  Eigen::MatrixXd sigma_A;  // n_x × n_x, element-wise std of Ā_T across members, >= 0
  Eigen::MatrixXd sigma_B;  // n_x × n_u, element-wise std of B̄_T, >= 0
  Eigen::VectorXd x_t;      // n_x, current state
  Eigen::VectorXd x_ref;    // n_x, reference x^r
  Eigen::VectorXd radius;   // n_x, r_d > 0; +inf = dimension not constrained
  Eigen::VectorXd epsilon;  // n_x, ε_d in (0, 1) for constrained dimensions
  std::vector<double> confidence_levels = {0.505, 0.6, 0.7, 0.8, 0.9, 0.95};  // each in (0, 1)
  double lambda = 1.0;  // weight of the reward λ Φ⁻¹(p) in the (maximised) objective, >= 0
  bool IsValid(int n_u, std::string* why) const;

  // z_d for level p: Φ⁻¹(1 − (1 − max(p, 1 − ε_d))/2).
  double ZScore(int d, double p) const;
  // For the actual |U| (not the split): the smallest r_d − (|m_d(U)| + z s_d(U)) over the
  // constrained dimensions at level p; >= 0 iff U satisfies the linearized constraint. *worst_dim
  // (may be null) receives the dimension attaining it (−1 when none is constrained).
  double Margin(const Eigen::VectorXd& U, double p, int* worst_dim) const;
  // The exact Gaussian probability Pr{|x_{t+T,d} − x^r_d| <= r_d} (with the √ std, not its bound).
  double GaussianProbability(const Eigen::VectorXd& U, int d) const;
};

struct LinearizedChanceEncoding {
  std::vector<int> level_columns;  // one binary per level p_k (Σ = 1)
  std::vector<double> levels;      // p_k
  std::vector<int> pos_columns, neg_columns;  // U⁺, U⁻
};

// Adds U⁺, U⁻, the level binaries and rows, and the objective cost −λΦ⁻¹(p_k) on c_k.
// u_columns: the columns of U (with finite bounds). Precondition: spec.IsValid(u.size()).
void AddLinearizedChanceConstraints(const LinearizedChanceSpec& spec,
                                    const std::vector<int>& u_columns, MilpModel* model,
                                    LinearizedChanceEncoding* encoding);

}  // namespace safetune
