// The linearized ensemble-dynamics chance constraint (aircraft, horizon T >= 1; algorithm.md §3).
//
// The ensemble, linearized about the current state and propagated T steps
// (engine/ensemble/linearized_dynamics.h), predicts x_{t+T} ≈ Ā x_t + B̄ U + c̄, and the
// element-wise std of the members' propagated matrices gives σ_X (for Ā), σ_U (for B̄) and σ_c
// (for the affine term c̄). Under the Gaussian model with independent entries, x_{t+T,d} has mean
// m_d(U) + x^r_d, where m_d(U) = (Ā x_t + B̄ U + c̄ − x^r)_d, and std
//     √(Σ_d' σ²_{X,dd'} x²_{d'} + Σ_j σ²_{U,dj} U_j² + σ²_{c,d})
//         <=  Σ σ_{X,dd'}|x_{d'}| + Σ σ_{U,dj}|U_j| + σ_{c,d}  =  s_d(U)
// (triangle inequality; linear once |U_j| <= U⁺_j + U⁻_j with U = U⁺ − U⁻, U± >= 0). c̄ and σ_c
// may be left empty (= 0): the form without an affine term. With u_center = U0 the spread is
// centred there: since x_t is fixed, member k's prediction is d_k + B_k (U − U0) with d_k its
// prediction at U0, and std_k of it is <= std_k(d_k) + Σ σ_U |U − U0| (the std is a seminorm).
// Pass σ_X = 0 and σ_c = std_k(d_k) for that form (ensemble::MemberPredictionStd).
//
// Two shapes of the safe region (`norm`):
//  - kBox (per dimension): with z = Φ⁻¹(1 − (1 − p)/2) the two rows m_d + z s_d <= r_d and
//    −m_d + z s_d <= r_d imply Pr{|x_{t+T,d} − x^r_d| <= r_d} >= p (each tail gets (1 − p)/2).
//    The bound is per dimension; no union bound over dimensions is taken.
//  - kL1 (the paper's sphere of safety, Eq. 1: ‖x_{t+T} − x^r‖₁ weighted by 1/r_d <= 1): one row
//        Σ_d (|m_d(U)| + z_d s_d(U)) / r_d <= 1,   |m_d| <= t_d  via  ±m_d <= t_d,
//    over the D constrained dimensions. With probability >= 1 − α_d the deviation of x_{t+T,d}
//    from its mean is within z_d s_d when z_d = Φ⁻¹(1 − α_d/2); by the union bound all D hold
//    together with probability >= 1 − Σ α_d, and then the weighted L1 distance is at most the
//    left side. At level p each dimension gets α_d = min((1 − p)/D, ε_d), so the joint return
//    probability is >= max(p, 1 − Σ_d ε_d): pass ε_d = ε/D for a joint risk ε. The epigraph
//    variables t_d make the |m_d| exact (no binaries): the rows admit U iff the inequality holds.
//
// Confidence levels (Schrum & Gombolay 2019): one-hot binaries c_k pick a level p_k from
// confidence_levels; each dimension is enforced at the stricter of p_k and its ε_d, so ε_d is a
// hard floor, and the objective rewards λ Φ⁻¹(p_k), letting the MILP trade information against a
// higher safety level. Each level's row(s) carry a big-M term M(1 − c_k) with M from interval
// arithmetic over the action box.
//
// Usage:
//   LinearizedChanceSpec spec;  spec.A_bar = ...;  ...;  spec.epsilon = 0.05 * ones;
//   spec.norm = SafeRegionNorm::kL1;  spec.epsilon.setConstant(0.05 / 9);   // joint ε = 0.05
//   LinearizedChanceEncoding enc;
//   AddLinearizedChanceConstraints(spec, u_columns, &model, &enc);   // adds −λΦ⁻¹(p_k) c_k costs
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/milp/milp_model.h"

namespace safetune {

// Values are only appended (stored by name in JSON and logs).
enum class SafeRegionNorm {
  kBox = 0,  // per-dimension |x_d − x^r_d| <= r_d, each at its own probability
  kL1 = 1,   // Σ_d |x_d − x^r_d| / r_d <= 1 jointly, union bound over the dimensions
};
const char* ToString(SafeRegionNorm norm);
bool FromString(const std::string& text, SafeRegionNorm* norm);

struct LinearizedChanceSpec {
  Eigen::MatrixXd A_bar;    // n_x × n_x, mean propagated state matrix Ā_T
  Eigen::MatrixXd B_bar;    // n_x × n_u (n_u = T·m, columns in the order of U), B̄_T
  Eigen::MatrixXd sigma_A;  // n_x × n_x, element-wise std of Ā_T across members, >= 0
  Eigen::MatrixXd sigma_B;  // n_x × n_u, element-wise std of B̄_T, >= 0
  Eigen::VectorXd c_bar;    // n_x affine term c̄_T, or empty (= 0)
  Eigen::VectorXd sigma_c;  // n_x element-wise std of c̄_T across members (>= 0), or empty (= 0)
  // n_u or empty (= 0): the spread's centre U0. The bound becomes s_d(U) = Σσ_X|x| + σ_c,d +
  // Σ σ_U,dj |U_j − U0_j|, valid when σ_c is the members' spread at U0 (the mean is unchanged).
  // A linearization about U0 then pays for the distance from U0 only, not from 0.
  Eigen::VectorXd u_center;
  Eigen::VectorXd x_t;      // n_x, current state
  Eigen::VectorXd x_ref;    // n_x, reference x^r
  Eigen::VectorXd radius;   // n_x, r_d > 0; +inf = dimension not constrained
  Eigen::VectorXd epsilon;  // n_x, ε_d in (0, 1) for constrained dimensions
  std::vector<double> confidence_levels = {0.505, 0.6, 0.7, 0.8, 0.9, 0.95};  // each in (0, 1)
  double lambda = 1.0;  // weight of the reward λ Φ⁻¹(p) in the (maximised) objective, >= 0
  SafeRegionNorm norm = SafeRegionNorm::kBox;
  bool IsValid(int n_u, std::string* why) const;

  int num_constrained() const;  // D: dimensions with a finite radius
  // z_d for level p. kBox: Φ⁻¹(1 − (1 − max(p, 1 − ε_d))/2). kL1: Φ⁻¹(1 − α_d/2) with
  // α_d = min((1 − p)/D, ε_d) (the union bound's share of dimension d).
  double ZScore(int d, double p) const;
  // The predicted mean deviation m(U) = Ā x_t + B̄ U + c̄ − x^r and the bound s(U) on its std.
  Eigen::VectorXd MeanDeviation(const Eigen::VectorXd& U) const;
  Eigen::VectorXd SpreadBound(const Eigen::VectorXd& U) const;
  // For the actual |U| (not the split), >= 0 iff U satisfies the linearized constraint at level
  // p. kBox: the smallest r_d − (|m_d(U)| + z s_d(U)) over the constrained dimensions, and
  // *worst_dim (may be null) the dimension attaining it (−1 when none is constrained). kL1:
  // 1 − Σ_d (|m_d| + z_d s_d)/r_d (a fraction of the sphere), and *worst_dim the dimension with
  // the largest term.
  double Margin(const Eigen::VectorXd& U, double p, int* worst_dim) const;
  // The same from a precomputed mean deviation, spread bound and the column of z_d at the level
  // (for checking many levels of one U: ZScore is the expensive part).
  double MarginFrom(const Eigen::VectorXd& mean, const Eigen::VectorXd& spread,
                    const Eigen::VectorXd& z, int* worst_dim) const;
  // z_d for every dimension (rows) and confidence level (columns).
  Eigen::MatrixXd ZScores() const;
  // The exact Gaussian probability Pr{|x_{t+T,d} − x^r_d| <= r_d} (with the √ std, not its bound).
  double GaussianProbability(const Eigen::VectorXd& U, int d) const;
};

struct LinearizedChanceEncoding {
  std::vector<int> level_columns;             // one binary per level p_k (Σ = 1)
  std::vector<double> levels;                 // p_k
  std::vector<int> pos_columns, neg_columns;  // U⁺, U⁻ with U − U0 = U⁺ − U⁻
  std::vector<int> abs_columns;  // kL1: t_d >= |m_d| per state dimension (−1 if unconstrained)
};

// Adds U⁺, U⁻, the level binaries and rows, and the objective cost −λΦ⁻¹(p_k) on c_k.
// u_columns: the columns of U (with finite bounds). Precondition: spec.IsValid(u.size()).
void AddLinearizedChanceConstraints(const LinearizedChanceSpec& spec,
                                    const std::vector<int>& u_columns, MilpModel* model,
                                    LinearizedChanceEncoding* encoding);

}  // namespace safetune
