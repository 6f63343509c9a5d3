#include "engine/ensemble/linearized_dynamics.h"

#include <cmath>
#include <ostream>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Core>

namespace safetune::ensemble {
namespace {

// x' = A x + B u + c + noise, the known linear system of the convergence tests.
struct LinearSystem {
  Eigen::MatrixXd a;
  Eigen::MatrixXd b;
  Eigen::VectorXd c;
};

LinearSystem TrueSystem() {
  LinearSystem s;
  s.a.resize(3, 3);
  s.a << 0.90, 0.10, 0.00, -0.05, 0.95, 0.10, 0.00, 0.02, 0.80;
  s.b.resize(3, 2);
  s.b << 0.5, 0.0, 0.0, 0.3, -0.2, 0.4;
  s.c.resize(3);
  s.c << 0.05, -0.02, 0.0;
  return s;
}

TransitionData Simulate(const LinearSystem& s, int n, double noise, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::MatrixXd x(n, 3), u(n, 2), next(n, 3);
  for (int i = 0; i < n; ++i) {
    for (int d = 0; d < 3; ++d) x(i, d) = normal(rng);
    for (int d = 0; d < 2; ++d) u(i, d) = normal(rng);
    Eigen::VectorXd e(3);
    for (int d = 0; d < 3; ++d) e(d) = noise * normal(rng);
    next.row(i) = (s.a * x.row(i).transpose() + s.b * u.row(i).transpose() + s.c + e).transpose();
  }
  TransitionData data;
  std::string why;
  EXPECT_TRUE(MakeTransitionData(x, u, next, &data, &why)) << why;
  return data;
}

double MeanEntry(const Eigen::MatrixXd& m) { return m.mean(); }

TEST(MakeTransitionData, StacksInputsAndDifferencesStates) {
  Eigen::MatrixXd x(2, 2), u(2, 1), next(2, 2);
  x << 1, 2, 3, 4;
  u << 5, 6;
  next << 1.5, 2.5, 2, 5;
  TransitionData data;
  std::string why;
  ASSERT_TRUE(MakeTransitionData(x, u, next, &data, &why)) << why;
  Eigen::MatrixXd inputs(2, 3);
  inputs << 1, 2, 5, 3, 4, 6;
  Eigen::MatrixXd outputs(2, 2);
  outputs << 0.5, 0.5, -1, 1;
  EXPECT_EQ(data.inputs, inputs);
  EXPECT_EQ(data.outputs, outputs);
  EXPECT_FALSE(MakeTransitionData(x, u, next.topRows(1), &data, &why));
  EXPECT_FALSE(MakeTransitionData(x, u, next.leftCols(1), &data, &why));
  EXPECT_FALSE(MakeTransitionData(x, Eigen::MatrixXd(2, 0), next, &data, &why));
}

TEST(Linearize, ExactLinearDataGivesTheTrueMatricesWithZeroSpread) {
  const LinearSystem truth = TrueSystem();
  const TransitionData data = Simulate(truth, 30, 0.0, 1);
  Ensemble::Options options;
  options.member_kind = MemberKind::kLinear;
  options.weight_decay = 1e-12;
  Ensemble ensemble;
  ASSERT_TRUE(Ensemble::Fit(data.inputs, data.outputs, options, &ensemble).IsUsable());
  Eigen::VectorXd x0(3), u0(2);
  x0 << 0.3, -0.2, 0.1;
  u0 << 0.5, -1.0;
  LinearizedDynamics lin;
  std::string why;
  ASSERT_TRUE(Linearize(ensemble, x0, u0, &lin, &why)) << why;
  EXPECT_LT((lin.a_mean - truth.a).cwiseAbs().maxCoeff(), 1e-8);
  EXPECT_LT((lin.b_mean - truth.b).cwiseAbs().maxCoeff(), 1e-8);
  EXPECT_LT((lin.c_mean - truth.c).cwiseAbs().maxCoeff(), 1e-8);
  EXPECT_LT(lin.a_std.maxCoeff(), 1e-8);
  EXPECT_LT(lin.b_std.maxCoeff(), 1e-8);
}

// The acceptance test: Ā, B̄ converge to the true matrices and σ shrinks as data grow.
// Tolerances: with noise 0.05 and unit-variance regressors the OLS standard error of each
// coefficient is about 0.05/√n (0.0025 at n = 400), so 0.02 is ~8 standard errors for linear
// members; MLP members add approximation error of a tanh net fitting a plane, hence 0.06.
// σ should fall like 1/√n (a factor 4 from n = 25 to 400); we require a factor > 2 (linear)
// and > 1.5 (MLP, whose small-n spread is partly the weight-decay prior).
struct ConvergenceCase {
  MemberKind kind;
  MlpTrainer trainer;
  double tolerance;
  double shrink;
};

void PrintTo(const ConvergenceCase& c, std::ostream* os) {
  *os << ToString(c.kind) << "/" << ToString(c.trainer) << ", tolerance " << c.tolerance
      << ", shrink " << c.shrink;
}

class Convergence : public ::testing::TestWithParam<ConvergenceCase> {};

TEST_P(Convergence, MeanJacobiansApproachTruthAndSpreadShrinks) {
  const ConvergenceCase param = GetParam();
  const LinearSystem truth = TrueSystem();
  Eigen::VectorXd x0(3), u0(2);
  x0 << 0.2, -0.1, 0.3;
  u0 << -0.3, 0.2;
  const std::vector<std::uint64_t> seeds = param.kind == MemberKind::kLinear
                                               ? std::vector<std::uint64_t>{1, 2, 3, 4, 5}
                                               : std::vector<std::uint64_t>{1, 2, 3};
  for (std::uint64_t seed : seeds) {
    Ensemble::Options options;
    options.member_kind = param.kind;
    options.trainer = param.trainer;
    options.hidden_sizes = {16};
    options.seed = seed;
    double small_sigma = 0.0;
    double large_sigma = 0.0;
    for (int n : {25, 400}) {
      const TransitionData data = Simulate(truth, n, 0.05, 1000 * seed + n);
      Ensemble ensemble;
      const FitSummary summary = Ensemble::Fit(data.inputs, data.outputs, options, &ensemble);
      ASSERT_TRUE(summary.IsUsable()) << summary.BriefReport();
      LinearizedDynamics lin;
      std::string why;
      ASSERT_TRUE(Linearize(ensemble, x0, u0, &lin, &why)) << why;
      const double sigma = 0.5 * (MeanEntry(lin.a_std) + MeanEntry(lin.b_std));
      if (n == 25) {
        small_sigma = sigma;
      } else {
        large_sigma = sigma;
        EXPECT_LT((lin.a_mean - truth.a).cwiseAbs().maxCoeff(), param.tolerance)
            << "seed " << seed << "\n"
            << lin.a_mean;
        EXPECT_LT((lin.b_mean - truth.b).cwiseAbs().maxCoeff(), param.tolerance)
            << "seed " << seed << "\n"
            << lin.b_mean;
      }
    }
    EXPECT_GT(small_sigma, param.shrink * large_sigma)
        << "seed " << seed << ": σ(n=25) = " << small_sigma << ", σ(n=400) = " << large_sigma;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Members, Convergence,
    ::testing::Values(ConvergenceCase{MemberKind::kLinear, MlpTrainer::kAdam, 0.02, 2.0},
                      ConvergenceCase{MemberKind::kMlp, MlpTrainer::kAdam, 0.06, 1.5},
                      ConvergenceCase{MemberKind::kMlp, MlpTrainer::kLevenbergMarquardt, 0.06,
                                      1.5}),
    [](const ::testing::TestParamInfo<ConvergenceCase>& param_info) {
      return param_info.param.kind == MemberKind::kLinear
                 ? std::string("linear")
                 : std::string("mlp_") + ToString(param_info.param.trainer);
    });

TEST(Linearize, MemberMatricesAreTheFiniteDifferenceLinearizationOfEachMember) {
  const TransitionData data = Simulate(TrueSystem(), 60, 0.05, 7);
  // Make the data nonlinear so that the linearization depends on the point.
  TransitionData bent = data;
  bent.outputs.col(0) += 0.3 * data.inputs.col(1).array().sin().matrix();
  Ensemble::Options options;
  options.hidden_sizes = {10};
  options.adam.max_epochs = 100;
  Ensemble ensemble;
  ASSERT_TRUE(Ensemble::Fit(bent.inputs, bent.outputs, options, &ensemble).IsUsable());
  Eigen::VectorXd x0(3), u0(2);
  x0 << 0.4, 0.7, -0.5;
  u0 << 0.1, 0.9;
  LinearizedDynamics lin;
  std::string why;
  ASSERT_TRUE(Linearize(ensemble, x0, u0, &lin, &why)) << why;
  const double h = 1e-6;
  for (int k = 0; k < ensemble.num_members(); ++k) {
    auto next = [&](const Eigen::VectorXd& x, const Eigen::VectorXd& u) {
      Eigen::VectorXd z(5);
      z << x, u;
      return Eigen::VectorXd(x + ensemble.MemberPredict(k, z));
    };
    // The affine model reproduces the member exactly at the linearization point.
    const Eigen::VectorXd at = lin.a_members[k] * x0 + lin.b_members[k] * u0 + lin.c_members[k];
    EXPECT_LT((at - next(x0, u0)).cwiseAbs().maxCoeff(), 1e-12);
    for (int d = 0; d < 3; ++d) {
      Eigen::VectorXd xp = x0, xm = x0;
      xp(d) += h;
      xm(d) -= h;
      const Eigen::VectorXd fd = (next(xp, u0) - next(xm, u0)) / (2 * h);
      EXPECT_LT((lin.a_members[k].col(d) - fd).cwiseAbs().maxCoeff(), 1e-6);
    }
    for (int d = 0; d < 2; ++d) {
      Eigen::VectorXd up = u0, um = u0;
      up(d) += h;
      um(d) -= h;
      const Eigen::VectorXd fd = (next(x0, up) - next(x0, um)) / (2 * h);
      EXPECT_LT((lin.b_members[k].col(d) - fd).cwiseAbs().maxCoeff(), 1e-6);
    }
  }
}

// Residual form: x' ≈ g(x, u) + f_k(x, u) with a known nonlinear nominal g. The member matrices
// must be the finite-difference linearization of g + f_k (so the nominal Jacobian handed in and the
// members' are added correctly), and the affine model must reproduce g + f_k at the point.
TEST(LinearizeResidual, MemberMatricesAreTheFiniteDifferenceLinearizationOfNominalPlusMember) {
  const TransitionData data = Simulate(TrueSystem(), 60, 0.05, 9);
  TransitionData bent = data;
  bent.outputs.col(2) += 0.2 * data.inputs.col(3).array().cos().matrix();
  Ensemble::Options options;
  options.hidden_sizes = {8};
  options.adam.max_epochs = 80;
  Ensemble ensemble;
  ASSERT_TRUE(Ensemble::Fit(bent.inputs, bent.outputs, options, &ensemble).IsUsable());
  auto nominal = [](const Eigen::VectorXd& x, const Eigen::VectorXd& u) {
    Eigen::VectorXd g(3);
    g << std::sin(x(0)) + 0.5 * u(0), x(1) * x(2) + u(1) * u(1), x(2) + 0.1 * std::cos(u(0));
    return g;
  };
  Eigen::VectorXd x0(3), u0(2);
  x0 << 0.4, 0.7, -0.5;
  u0 << 0.1, 0.9;
  NominalStep nom;
  nom.value = nominal(x0, u0);
  nom.state.resize(3, 3);
  nom.state << std::cos(x0(0)), 0, 0, 0, x0(2), x0(1), 0, 0, 1;
  nom.action.resize(3, 2);
  nom.action << 0.5, 0, 0, 2 * u0(1), -0.1 * std::sin(u0(0)), 0;
  LinearizedDynamics lin;
  std::string why;
  ASSERT_TRUE(LinearizeResidual(ensemble, x0, u0, nom, &lin, &why)) << why;
  const double h = 1e-6;
  for (int k = 0; k < ensemble.num_members(); ++k) {
    auto next = [&](const Eigen::VectorXd& x, const Eigen::VectorXd& u) {
      Eigen::VectorXd z(5);
      z << x, u;
      return Eigen::VectorXd(nominal(x, u) + ensemble.MemberPredict(k, z));
    };
    const Eigen::VectorXd at = lin.a_members[k] * x0 + lin.b_members[k] * u0 + lin.c_members[k];
    EXPECT_LT((at - next(x0, u0)).cwiseAbs().maxCoeff(), 1e-12);
    for (int d = 0; d < 3; ++d) {
      Eigen::VectorXd xp = x0, xm = x0;
      xp(d) += h;
      xm(d) -= h;
      const Eigen::VectorXd fd = (next(xp, u0) - next(xm, u0)) / (2 * h);
      EXPECT_LT((lin.a_members[k].col(d) - fd).cwiseAbs().maxCoeff(), 1e-6) << k << " " << d;
    }
    for (int d = 0; d < 2; ++d) {
      Eigen::VectorXd up = u0, um = u0;
      up(d) += h;
      um(d) -= h;
      const Eigen::VectorXd fd = (next(x0, up) - next(x0, um)) / (2 * h);
      EXPECT_LT((lin.b_members[k].col(d) - fd).cwiseAbs().maxCoeff(), 1e-6) << k << " " << d;
    }
  }
  NominalStep wrong = nom;
  wrong.action.resize(3, 3);
  EXPECT_FALSE(LinearizeResidual(ensemble, x0, u0, wrong, &lin, &why));
}

TEST(Propagate, TwoStepsEqualComposingEachMemberTwice) {
  const TransitionData data = Simulate(TrueSystem(), 40, 0.1, 9);
  Ensemble::Options options;
  options.member_kind = MemberKind::kLinear;
  Ensemble ensemble;
  ASSERT_TRUE(Ensemble::Fit(data.inputs, data.outputs, options, &ensemble).IsUsable());
  Eigen::VectorXd x0(3), u0(2);
  x0 << 0.1, 0.2, 0.3;
  u0 << 0.0, 0.0;
  LinearizedDynamics one, two;
  std::string why;
  ASSERT_TRUE(Linearize(ensemble, x0, u0, &one, &why)) << why;
  ASSERT_TRUE(Propagate(one, 2, &two, &why)) << why;
  EXPECT_EQ(two.horizon, 2);
  ASSERT_EQ(two.b_mean.cols(), 4);
  Eigen::VectorXd ua(2), ub(2);
  ua << 0.7, -0.4;
  ub << -0.2, 0.5;
  Eigen::VectorXd stacked(4);
  stacked << ua, ub;
  std::vector<Eigen::MatrixXd> predictions;
  for (size_t k = 0; k < one.a_members.size(); ++k) {
    const Eigen::VectorXd x1 = one.a_members[k] * x0 + one.b_members[k] * ua + one.c_members[k];
    const Eigen::VectorXd x2 = one.a_members[k] * x1 + one.b_members[k] * ub + one.c_members[k];
    const Eigen::VectorXd propagated =
        two.a_members[k] * x0 + two.b_members[k] * stacked + two.c_members[k];
    EXPECT_LT((propagated - x2).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT((two.a_members[k] - one.a_members[k] * one.a_members[k]).cwiseAbs().maxCoeff(),
              1e-14);
  }
  // Mean of products, not product of means; std is over the propagated member matrices.
  Eigen::MatrixXd mean = Eigen::MatrixXd::Zero(3, 4);
  for (const Eigen::MatrixXd& b : two.b_members) mean += b;
  mean /= static_cast<double>(two.b_members.size());
  EXPECT_LT((two.b_mean - mean).cwiseAbs().maxCoeff(), 1e-14);
  EXPECT_GT(two.b_std.maxCoeff(), 0.0);
}

TEST(Linearize, RejectsMismatchedSizesAndEmptyEnsembles) {
  LinearizedDynamics lin;
  std::string why;
  Ensemble empty;
  EXPECT_FALSE(Linearize(empty, Eigen::VectorXd::Zero(3), Eigen::VectorXd::Zero(2), &lin, &why));
  const TransitionData data = Simulate(TrueSystem(), 20, 0.1, 10);
  Ensemble::Options options;
  options.member_kind = MemberKind::kLinear;
  Ensemble ensemble;
  ASSERT_TRUE(Ensemble::Fit(data.inputs, data.outputs, options, &ensemble).IsUsable());
  EXPECT_FALSE(Linearize(ensemble, Eigen::VectorXd::Zero(2), Eigen::VectorXd::Zero(3), &lin, &why));
  EXPECT_FALSE(why.empty());
  EXPECT_FALSE(Linearize(ensemble, Eigen::VectorXd::Zero(3), Eigen::VectorXd::Zero(1), &lin, &why));
  ASSERT_TRUE(Linearize(ensemble, Eigen::VectorXd::Zero(3), Eigen::VectorXd::Zero(2), &lin, &why));
  LinearizedDynamics out;
  EXPECT_FALSE(Propagate(lin, 0, &out, &why));
  LinearizedDynamics two;
  ASSERT_TRUE(Propagate(lin, 2, &two, &why));
  EXPECT_FALSE(Propagate(two, 2, &out, &why));  // input must be one-step
}

}  // namespace
}  // namespace safetune::ensemble
