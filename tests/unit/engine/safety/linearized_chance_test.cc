#include "engine/safety/linearized_chance.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

#include "engine/ensemble/ensemble.h"
#include "engine/ensemble/linearized_dynamics.h"
#include "engine/milp/cbc_solver.h"
#include "engine/milp/safe_action_milp.h"
#include "engine/safety/normal.h"
#include "tests/testing/chance_problems.h"

namespace safetune {
namespace {

using fixtures::MonteCarloChanceProbability;

LinearizedChanceSpec RandomSpec(int nx, int nu, std::mt19937_64* rng) {
  return fixtures::MakeChanceSpec(nx, nu, rng);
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
          const double mc = MonteCarloChanceProbability(s, U, d, n, &rng);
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
    for (int j = 0; j < 4; ++j)
      u.push_back(m.AddVariable(-2.0, 2.0, false, "u" + std::to_string(j)));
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
      const double mc = MonteCarloChanceProbability(s, U, d, 100000, &rng);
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

// ------------------------------------------------------------------------------------------------
// L1 sphere of safety with the affine term (SafeRegionNorm::kL1)

// (Built with += : GCC 12 warns falsely (-Wrestrict) on "literal" + std::to_string.)
std::string ColumnName(int j) {
  std::string name = "u";
  name += std::to_string(j);
  return name;
}

LinearizedChanceSpec RandomL1Spec(int nx, int nu, double eps, std::mt19937_64* rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  LinearizedChanceSpec s = RandomSpec(nx, nu, rng);
  s.norm = SafeRegionNorm::kL1;
  s.c_bar.resize(nx);
  s.sigma_c.resize(nx);
  for (int d = 0; d < nx; ++d) {
    s.c_bar(d) = 0.1 * n01(*rng);
    s.sigma_c(d) = 0.02 * std::abs(n01(*rng));
  }
  s.u_center.resize(nu);  // the spread centred away from 0
  for (int j = 0; j < nu; ++j) s.u_center(j) = 0.5 * n01(*rng);
  s.radius = Eigen::VectorXd::Constant(nx, 1.5);
  s.radius(nx - 1) = std::numeric_limits<double>::infinity();  // one unconstrained dimension
  s.epsilon = Eigen::VectorXd::Constant(nx, eps / (nx - 1));
  return s;
}

// The predicate the rows must encode, written out directly (no shared code with Margin).
bool L1Admits(const LinearizedChanceSpec& s, const Eigen::VectorXd& U, double p, double* slack) {
  const int D = s.num_constrained();
  double total = 0.0;
  for (Eigen::Index d = 0; d < s.x_t.size(); ++d) {
    if (std::isinf(s.radius(d))) continue;
    double m = s.c_bar(d) - s.x_ref(d), sd = s.sigma_c(d);
    for (Eigen::Index j = 0; j < s.x_t.size(); ++j) {
      m += s.A_bar(d, j) * s.x_t(j);
      sd += s.sigma_A(d, j) * std::abs(s.x_t(j));
    }
    for (Eigen::Index j = 0; j < U.size(); ++j) {
      m += s.B_bar(d, j) * U(j);
      sd += s.sigma_B(d, j) * std::abs(U(j) - s.u_center(j));
    }
    const double alpha = std::min((1.0 - p) / D, s.epsilon(d));
    total += (std::abs(m) + NormalQuantile(1.0 - alpha / 2.0) * sd) / s.radius(d);
  }
  *slack = 1.0 - total;
  return total <= 1.0;
}

// Brute force: with U and the level fixed, the MILP is feasible exactly when the L1 predicate
// holds, on random small instances and on points drawn across the box (both sides of the
// boundary); and the MILP's optimum of a linear objective matches a fine grid's.
TEST(LinearizedChanceL1, RowsAdmitExactlyThePredicateByBruteForce) {
  std::mt19937_64 rng(23);
  std::uniform_real_distribution<double> box(-2.0, 2.0);
  CbcMilpSolver cbc;
  int admitted = 0, rejected = 0;
  for (int inst = 0; inst < 6; ++inst) {
    const int nx = 3, nu = 2;
    LinearizedChanceSpec s = RandomL1Spec(nx, nu, 0.1, &rng);
    ASSERT_TRUE(s.IsValid(nu, nullptr));
    for (int trial = 0; trial < 25; ++trial) {
      Eigen::VectorXd U(nu);
      for (int j = 0; j < nu; ++j) U(j) = box(rng);
      const int k = trial % static_cast<int>(s.confidence_levels.size());
      const double p = s.confidence_levels[k];
      double slack = 0.0;
      const bool want = L1Admits(s, U, p, &slack);
      if (std::abs(slack) < 1e-6) continue;  // too close to call
      EXPECT_NEAR(s.Margin(U, p, nullptr), slack, 1e-9);
      MilpModel m;
      std::vector<int> u;
      for (int j = 0; j < nu; ++j) u.push_back(m.AddVariable(-2.0, 2.0, false, ColumnName(j)));
      LinearizedChanceEncoding enc;
      AddLinearizedChanceConstraints(s, u, &m, &enc);
      for (int j = 0; j < nu; ++j)
        m.mutable_variable(u[j]).lower = m.mutable_variable(u[j]).upper = U(j);
      for (int c = 0; c < static_cast<int>(enc.level_columns.size()); ++c)
        m.mutable_variable(enc.level_columns[c]).lower =
            m.mutable_variable(enc.level_columns[c]).upper = c == k ? 1.0 : 0.0;
      const MilpResult r = cbc.Solve(m, MilpSolver::Options{});
      ASSERT_EQ(r.call_status, MilpCallStatus::kOk) << r.BriefReport();
      EXPECT_EQ(r.model_status == MilpModelStatus::kOptimal, want)
          << "instance " << inst << " U " << U.transpose() << " p " << p << " slack " << slack;
      (want ? admitted : rejected)++;
    }
    // Optimization: maximise a·U over the rows (level free, λ = 0) against a 401² grid.
    s.lambda = 0.0;
    Eigen::VectorXd a(nu);
    for (int j = 0; j < nu; ++j) a(j) = box(rng);
    MilpModel m;
    std::vector<int> u;
    for (int j = 0; j < nu; ++j) u.push_back(m.AddVariable(-2.0, 2.0, false, ColumnName(j)));
    LinearizedChanceEncoding enc;
    AddLinearizedChanceConstraints(s, u, &m, &enc);
    for (int j = 0; j < nu; ++j) m.AddCost(u[j], -a(j));
    const MilpResult r = cbc.Solve(m, MilpSolver::Options{});
    double grid_best = -std::numeric_limits<double>::infinity();
    const double weakest =
        *std::min_element(s.confidence_levels.begin(), s.confidence_levels.end());
    for (int i = 0; i <= 400; ++i) {
      for (int j = 0; j <= 400; ++j) {
        Eigen::VectorXd V(2);
        V << -2.0 + 0.01 * i, -2.0 + 0.01 * j;
        double slack;
        if (L1Admits(s, V, weakest, &slack)) grid_best = std::max(grid_best, a.dot(V));
      }
    }
    if (std::isinf(grid_best)) {
      EXPECT_EQ(r.model_status, MilpModelStatus::kInfeasible) << inst;
      continue;
    }
    ASSERT_EQ(r.model_status, MilpModelStatus::kOptimal) << r.BriefReport();
    const double milp_best = -r.objective;
    EXPECT_GE(milp_best, grid_best - 1e-7) << inst;  // grid ⊂ feasible
    EXPECT_LE(milp_best, grid_best + 0.01 * a.cwiseAbs().sum() + 1e-7) << inst;  // grid spacing
  }
  EXPECT_GT(admitted, 10);
  EXPECT_GT(rejected, 10);
}

// The union bound: the joint probability that the weighted L1 distance is <= 1, by Monte Carlo
// over Gaussian draws of every entry (Ā, B̄, c̄), is >= 1 − Σ ε_d at boundary points.
TEST(LinearizedChanceL1, BoundaryPointsReturnJointlyByMonteCarlo) {
  std::mt19937_64 rng(31);
  std::normal_distribution<double> n01(0.0, 1.0);
  const int nx = 4, nu = 3;
  for (double eps : {0.05, 0.2}) {
    LinearizedChanceSpec s = RandomL1Spec(nx, nu, eps, &rng);
    s.radius.head(nx - 1).setConstant(2.5);
    const double p = 0.505;  // the weakest level: ε is the floor
    if (s.Margin(Eigen::VectorXd::Zero(nu), p, nullptr) < 0.0) continue;
    for (int trial = 0; trial < 4; ++trial) {
      Eigen::VectorXd dir(nu);
      for (int j = 0; j < nu; ++j) dir(j) = n01(rng);
      double lo = 0.0, hi = 1.0;
      while (s.Margin(hi * dir, p, nullptr) >= 0.0 && hi < 1e3) hi *= 2.0;
      for (int it = 0; it < 60; ++it) {
        const double mid = 0.5 * (lo + hi);
        (s.Margin(mid * dir, p, nullptr) >= 0.0 ? lo : hi) = mid;
      }
      const Eigen::VectorXd U = lo * dir;
      const int n = 50000;
      int inside = 0;
      for (int i = 0; i < n; ++i) {
        double dist = 0.0;
        for (int d = 0; d < nx - 1; ++d) {
          double x = s.c_bar(d) + s.sigma_c(d) * n01(rng);
          for (int j = 0; j < nx; ++j) x += (s.A_bar(d, j) + s.sigma_A(d, j) * n01(rng)) * s.x_t(j);
          for (int j = 0; j < nu; ++j)
            x += s.B_bar(d, j) * U(j) + s.sigma_B(d, j) * n01(rng) * (U(j) - s.u_center(j));
          dist += std::abs(x - s.x_ref(d)) / s.radius(d);
        }
        inside += dist <= 1.0;
      }
      const double target = 1.0 - eps;
      EXPECT_GE(static_cast<double>(inside) / n, target - 4 * std::sqrt(target * (1 - target) / n))
          << "eps " << eps;
    }
  }
}

TEST(LinearizedChanceL1, ZScoreSplitsTheLevelAcrossDimensions) {
  std::mt19937_64 rng(3);
  LinearizedChanceSpec s = RandomL1Spec(4, 2, 0.09, &rng);  // D = 3, ε_d = 0.03
  EXPECT_EQ(s.num_constrained(), 3);
  // Level 0.9: α = min(0.1/3, 0.03) = 0.03 (the floor); level 0.95: α = 0.05/3.
  EXPECT_NEAR(s.ZScore(0, 0.9), NormalQuantile(1.0 - 0.015), 1e-12);
  EXPECT_NEAR(s.ZScore(0, 0.95), NormalQuantile(1.0 - 0.05 / 6.0), 1e-12);
  SafeRegionNorm n;
  EXPECT_TRUE(FromString("l1", &n));
  EXPECT_EQ(n, SafeRegionNorm::kL1);
  EXPECT_STREQ(ToString(SafeRegionNorm::kBox), "box");
  s.sigma_c(1) = -1.0;
  std::string why;
  EXPECT_FALSE(s.IsValid(2, &why));
  EXPECT_NE(why.find("sigma_c"), std::string::npos);
}

}  // namespace
}  // namespace safetune

// ------------------------------------------------------------------------------------------------
// Monte Carlo over the ensemble members: a bootstrapped ensemble of a noisy linear system, fitted
// on few samples (so its members disagree), linearized and propagated T = 2 steps; the MILP pushes
// U as far as the L1 chance rows allow (maximise a random linear Q). The fraction of members whose
// own propagated prediction A_k x + B_k U + c_k lies in the L1 sphere must be >= 1 − ε.
namespace safetune {
namespace {

TEST(LinearizedChanceL1, AdmittedSequencesReturnForTheEnsembleMembers) {
  std::mt19937_64 rng(41);
  std::normal_distribution<double> n01(0.0, 1.0);
  const int nx = 4, m = 2, T = 2, n = 40, K = 200;
  Eigen::MatrixXd A = 0.9 * Eigen::MatrixXd::Identity(nx, nx);
  A(0, 1) = 0.1;
  A(2, 3) = -0.1;
  Eigen::MatrixXd B(nx, m);
  B << 0.3, 0.0, 0.0, 0.2, -0.1, 0.25, 0.2, 0.1;
  Eigen::MatrixXd xs(n, nx), us(n, m), next(n, nx);
  for (int i = 0; i < n; ++i) {
    for (int d = 0; d < nx; ++d) xs(i, d) = 0.5 * n01(rng);
    for (int j = 0; j < m; ++j) us(i, j) = n01(rng);
    Eigen::VectorXd e(nx);
    for (int d = 0; d < nx; ++d) e(d) = 0.05 * n01(rng);
    next.row(i) = (A * xs.row(i).transpose() + B * us.row(i).transpose() + e).transpose();
  }
  ensemble::TransitionData data;
  std::string why;
  ASSERT_TRUE(ensemble::MakeTransitionData(xs, us, next, &data, &why)) << why;
  ensemble::Ensemble::Options eo;
  eo.member_kind = ensemble::MemberKind::kLinear;
  eo.num_members = K;
  eo.seed = 3;
  ensemble::Ensemble ens;
  ASSERT_TRUE(ensemble::Ensemble::Fit(data.inputs, data.outputs, eo, &ens).IsUsable());
  CbcMilpSolver cbc;
  int checked = 0;
  for (bool centred : {false, true})
    for (double eps : {0.05, 0.2}) {
      for (int trial = 0; trial < 4; ++trial) {
        Eigen::VectorXd x_t(nx), u0(m);
        for (int d = 0; d < nx; ++d) x_t(d) = 0.3 * n01(rng);
        for (int j = 0; j < m; ++j) u0(j) = centred ? 0.5 * n01(rng) : 0.0;
        ensemble::LinearizedDynamics one, two;
        ASSERT_TRUE(ensemble::Linearize(ens, x_t, u0, &one, &why)) << why;
        ASSERT_TRUE(ensemble::Propagate(one, T, &two, &why)) << why;
        LinearizedChanceSpec s;
        s.A_bar = two.a_mean;
        s.B_bar = two.b_mean;
        s.sigma_A = two.a_std;
        s.sigma_B = two.b_std;
        s.c_bar = two.c_mean;
        s.sigma_c = two.c_std;
        s.x_t = x_t;
        if (centred) {
          // The decision's form: spread centred at U0 = (u0, u0).
          s.u_center = u0.replicate(T, 1);
          s.sigma_A.setZero();
          s.sigma_c = ensemble::MemberPredictionStd(two, x_t, s.u_center);
        }
        s.x_ref = Eigen::VectorXd::Zero(nx);
        s.radius = Eigen::VectorXd::Constant(nx, 1.0);
        s.norm = SafeRegionNorm::kL1;
        s.epsilon = Eigen::VectorXd::Constant(nx, eps / nx);
        s.lambda = 0.0;
        ActionLimits lim;
        lim.steps = T;
        lim.lower = -2.0 * Eigen::VectorXd::Ones(m);
        lim.upper = 2.0 * Eigen::VectorXd::Ones(m);
        // Q = a·U: a one-layer network; the MILP drives U to the chance boundary.
        ReluNetwork q;
        Eigen::MatrixXd w(1, T * m);
        for (int j = 0; j < T * m; ++j) w(0, j) = n01(rng);
        q.layers.push_back({w, Eigen::VectorXd::Zero(1)});
        SafeMilpOptions opt;
        const SequenceProposal p = ProposeActionSequence(q, lim, &s, 1.0, cbc, opt);
        if (p.status == ProposalStatus::kInfeasible) continue;
        ASSERT_TRUE(p.IsUsable()) << p.BriefReport();
        ASSERT_GE(s.Margin(p.action, p.confidence_level, nullptr), -1e-7);
        int inside = 0;
        for (int k = 0; k < K; ++k) {
          const Eigen::VectorXd xk =
              two.a_members[k] * x_t + two.b_members[k] * p.action + two.c_members[k];
          inside += xk.cwiseAbs().sum() <= 1.0;
        }
        const double target = 1.0 - eps;
        const double frac = static_cast<double>(inside) / K;
        EXPECT_GE(frac, target - 3.0 * std::sqrt(target * (1 - target) / K))
            << "centred " << centred << " eps " << eps << " trial " << trial << " U "
            << p.action.transpose();
        ++checked;
      }
    }
  EXPECT_GE(checked, 8);
}

}  // namespace
}  // namespace safetune
