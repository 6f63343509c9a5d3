#include "engine/nn/dense.h"

#include <random>

#include <gtest/gtest.h>

#include "engine/nn/random.h"
#include "tests/unit/engine/nn/gradient_check.h"

namespace safetune::nn {
namespace {

using testing::GradientsMatch;
using testing::NumericalGradient;

Eigen::MatrixXd RandomMatrix(int rows, int cols, std::mt19937_64* rng) {
  Eigen::MatrixXd m(rows, cols);
  for (Eigen::Index j = 0; j < cols; ++j)
    for (Eigen::Index i = 0; i < rows; ++i) m(i, j) = StandardNormal(rng);
  return m;
}

Eigen::VectorXd Flatten(const Eigen::MatrixXd& m) {
  return Eigen::Map<const Eigen::VectorXd>(m.data(), m.size());
}

// Fixed random linear functional of the output, L = <C, y>, so dL/dy = C.
TEST(Dense, BackwardMatchesFiniteDifferences) {
  std::mt19937_64 rng(11);
  Dense layer(4, 3);
  layer.Initialize(InitScheme::kGlorot, &rng);
  layer.bias = RandomMatrix(3, 1, &rng);
  const Eigen::MatrixXd x = RandomMatrix(4, 5, &rng);
  const Eigen::MatrixXd c = RandomMatrix(3, 5, &rng);

  Eigen::VectorXd grad = Eigen::VectorXd::Zero(layer.num_parameters());
  Eigen::MatrixXd dx;
  layer.BackwardFlat(x, c, grad, &dx);

  Eigen::VectorXd params(layer.num_parameters());
  layer.GetParameters(params);
  auto loss_of_params = [&](const Eigen::VectorXd& p) {
    Dense l = layer;
    l.SetParameters(p);
    Eigen::MatrixXd y;
    l.Forward(x, &y);
    return (c.array() * y.array()).sum();
  };
  EXPECT_TRUE(GradientsMatch(grad, NumericalGradient(loss_of_params, params)));

  auto loss_of_input = [&](const Eigen::VectorXd& xf) {
    Eigen::MatrixXd y;
    layer.Forward(Eigen::Map<const Eigen::MatrixXd>(xf.data(), 4, 5), &y);
    return (c.array() * y.array()).sum();
  };
  EXPECT_TRUE(GradientsMatch(Flatten(dx), NumericalGradient(loss_of_input, Flatten(x))));
}

TEST(Dense, BackwardAccumulatesParameterGradients) {
  std::mt19937_64 rng(3);
  Dense layer(2, 2);
  layer.Initialize(InitScheme::kHe, &rng);
  const Eigen::MatrixXd x = RandomMatrix(2, 1, &rng);
  const Eigen::MatrixXd dy = RandomMatrix(2, 1, &rng);
  Eigen::VectorXd once = Eigen::VectorXd::Zero(layer.num_parameters());
  layer.BackwardFlat(x, dy, once, nullptr);
  Eigen::VectorXd twice = Eigen::VectorXd::Zero(layer.num_parameters());
  layer.BackwardFlat(x, dy, twice, nullptr);
  layer.BackwardFlat(x, dy, twice, nullptr);
  EXPECT_LT((twice - 2.0 * once).norm(), 1e-14);
  EXPECT_GT(once.norm(), 0.0);
}

TEST(Dense, VectorAndBatchForwardAgree) {
  std::mt19937_64 rng(5);
  Dense layer(3, 2);
  layer.Initialize(InitScheme::kGlorot, &rng);
  const Eigen::VectorXd x = RandomMatrix(3, 1, &rng);
  Eigen::VectorXd yv;
  Eigen::MatrixXd ym;
  layer.Forward(x, &yv);
  layer.Forward(Eigen::MatrixXd(x), &ym);
  EXPECT_EQ(yv, ym.col(0));
  EXPECT_EQ(yv, layer.weight * x + layer.bias);
}

TEST(Relu, ForwardAndBackwardMatchFiniteDifferences) {
  std::mt19937_64 rng(17);
  const Eigen::MatrixXd v = RandomMatrix(6, 4, &rng);
  const Eigen::MatrixXd c = RandomMatrix(6, 4, &rng);
  Eigen::MatrixXd h;
  Relu(v, &h);
  for (Eigen::Index i = 0; i < v.size(); ++i) EXPECT_EQ(h(i), v(i) > 0.0 ? v(i) : 0.0);
  Eigen::MatrixXd dv;
  ReluBackward(v, c, &dv);
  auto loss = [&](const Eigen::VectorXd& vf) {
    Eigen::MatrixXd hh;
    Relu(Eigen::Map<const Eigen::MatrixXd>(vf.data(), 6, 4), &hh);
    return (c.array() * hh.array()).sum();
  };
  EXPECT_TRUE(GradientsMatch(Flatten(dv), NumericalGradient(loss, Flatten(v))));
  // At exactly zero the derivative is defined as 0.
  Eigen::MatrixXd zero = Eigen::MatrixXd::Zero(1, 1);
  Eigen::MatrixXd one = Eigen::MatrixXd::Ones(1, 1);
  ReluBackward(zero, one, &dv);
  EXPECT_EQ(dv(0, 0), 0.0);
}

Mlp MakeMlp(std::uint64_t seed, int in, std::vector<int> hidden, int out) {
  Mlp net({.input_size = in, .hidden_sizes = std::move(hidden), .output_size = out});
  std::mt19937_64 rng(seed);
  net.Initialize(InitScheme::kHe, &rng);
  // Non-zero biases so the check exercises the bias gradient too.
  for (Dense& l : net.mutable_layers()) l.bias = 0.1 * RandomMatrix(l.output_size(), 1, &rng);
  return net;
}

TEST(Mlp, BackwardMatchesFiniteDifferencesVectorOutput) {
  const Mlp net = MakeMlp(21, 3, {5, 4}, 2);
  std::mt19937_64 rng(22);
  const Eigen::MatrixXd x = RandomMatrix(3, 7, &rng);
  const Eigen::MatrixXd c = RandomMatrix(2, 7, &rng);
  Mlp::Workspace ws;
  net.Forward(x, &ws);
  Eigen::VectorXd grad = Eigen::VectorXd::Zero(net.num_parameters());
  Eigen::MatrixXd dx;
  net.Backward(ws, c, grad, &dx);

  auto loss_of_params = [&](const Eigen::VectorXd& p) {
    Mlp n = net;
    n.SetParameters(p);
    Mlp::Workspace w;
    return (c.array() * n.Forward(x, &w).array()).sum();
  };
  EXPECT_TRUE(GradientsMatch(grad, NumericalGradient(loss_of_params, net.GetParameters())));
  auto loss_of_input = [&](const Eigen::VectorXd& xf) {
    Mlp::Workspace w;
    return (c.array() * net.Forward(Eigen::Map<const Eigen::MatrixXd>(xf.data(), 3, 7), &w).array())
        .sum();
  };
  EXPECT_TRUE(GradientsMatch(Flatten(dx), NumericalGradient(loss_of_input, Flatten(x))));
}

TEST(Mlp, ScalarOutputMatchesReluNetworkAndJacobian) {
  const Mlp net = MakeMlp(31, 2, {6, 6}, 1);
  const ReluNetwork relu = net.ToReluNetwork();
  std::string why;
  ASSERT_TRUE(relu.IsValid(&why)) << why;
  std::mt19937_64 rng(32);
  Mlp::Workspace ws;
  for (int trial = 0; trial < 5; ++trial) {
    const Eigen::VectorXd x = RandomMatrix(2, 1, &rng);
    EXPECT_NEAR(net.ForwardScalar(x, &ws), relu.Evaluate(x), 1e-14);
    const Eigen::MatrixXd jac = net.InputJacobian(x, &ws);
    auto f = [&](const Eigen::VectorXd& xx) {
      Mlp::Workspace w;
      return net.ForwardScalar(xx, &w);
    };
    EXPECT_TRUE(GradientsMatch(jac.row(0).transpose(), NumericalGradient(f, x)));
  }
}

TEST(Mlp, InputJacobianMatchesFiniteDifferencesForVectorOutput) {
  const Mlp net = MakeMlp(41, 4, {8}, 3);
  std::mt19937_64 rng(42);
  const Eigen::VectorXd x = RandomMatrix(4, 1, &rng);
  Mlp::Workspace ws;
  const Eigen::MatrixXd jac = net.InputJacobian(x, &ws);
  ASSERT_EQ(jac.rows(), 3);
  ASSERT_EQ(jac.cols(), 4);
  for (int r = 0; r < 3; ++r) {
    auto f = [&](const Eigen::VectorXd& xx) {
      Mlp::Workspace w;
      return net.Forward(xx, &w)(r, 0);
    };
    EXPECT_TRUE(GradientsMatch(jac.row(r).transpose(), NumericalGradient(f, x)));
  }
}

TEST(Mlp, SeededInitializationIsDeterministic) {
  const Mlp a = MakeMlp(123, 3, {16, 16}, 1);
  const Mlp b = MakeMlp(123, 3, {16, 16}, 1);
  const Mlp c = MakeMlp(124, 3, {16, 16}, 1);
  EXPECT_EQ(a.GetParameters(), b.GetParameters());
  EXPECT_NE(a.GetParameters(), c.GetParameters());
  // He scale: first-layer weights have variance close to 2 / fan_in.
  const Mlp wide = MakeMlp(9, 50, {400}, 1);
  const Eigen::MatrixXd& w = wide.layers()[0].weight;
  const double var = w.squaredNorm() / static_cast<double>(w.size());
  EXPECT_NEAR(var, 2.0 / 50.0, 0.1 * 2.0 / 50.0);
}

TEST(Mlp, ParameterRoundTrip) {
  Mlp net = MakeMlp(55, 3, {4}, 2);
  const Eigen::VectorXd p = net.GetParameters();
  EXPECT_EQ(p.size(), 3 * 4 + 4 + 4 * 2 + 2);
  Mlp other({.input_size = 3, .hidden_sizes = {4}, .output_size = 2});
  other.SetParameters(p);
  EXPECT_EQ(other.GetParameters(), p);
  EXPECT_EQ(other.layers()[1].weight, net.layers()[1].weight);
  // Layout: first layer weight column-major first.
  EXPECT_EQ(p(1), net.layers()[0].weight(1, 0));
  EXPECT_EQ(p(12), net.layers()[0].bias(0));
}

TEST(Mlp, ArchitectureValidationNamesTheField) {
  std::string why;
  EXPECT_FALSE(
      (Mlp::Architecture{.input_size = 0, .hidden_sizes = {}, .output_size = 1}).IsValid(&why));
  EXPECT_NE(why.find("input_size"), std::string::npos);
  EXPECT_FALSE((Mlp::Architecture{.input_size = 2, .hidden_sizes = {3, 0}}).IsValid(&why));
  EXPECT_NE(why.find("hidden_sizes[1]"), std::string::npos);
  EXPECT_TRUE(
      (Mlp::Architecture{.input_size = 2, .hidden_sizes = {}, .output_size = 1}).IsValid(&why));
}

TEST(Losses, MeanSquaredErrorValueAndGradient) {
  std::mt19937_64 rng(61);
  const Eigen::MatrixXd p = RandomMatrix(3, 4, &rng);
  const Eigen::MatrixXd t = RandomMatrix(3, 4, &rng);
  Eigen::MatrixXd g;
  const double l = MeanSquaredError(p, t, &g);
  EXPECT_NEAR(l, (p - t).squaredNorm() / 12.0, 1e-15);
  EXPECT_EQ(l, MeanSquaredError(p, t));
  auto f = [&](const Eigen::VectorXd& pf) {
    return MeanSquaredError(Eigen::Map<const Eigen::MatrixXd>(pf.data(), 3, 4), t);
  };
  EXPECT_TRUE(GradientsMatch(Flatten(g), NumericalGradient(f, Flatten(p))));
  Eigen::VectorXd gv;
  MeanSquaredError(p.col(0), t.col(0), &gv);
  EXPECT_LT((gv - 2.0 / 3.0 * (p.col(0) - t.col(0))).norm(), 1e-15);
}

TEST(Losses, HuberValueAndGradientOnBothBranches) {
  std::mt19937_64 rng(71);
  const Eigen::MatrixXd p = 2.0 * RandomMatrix(5, 6, &rng);
  const Eigen::MatrixXd t = RandomMatrix(5, 6, &rng);
  const double delta = 1.0;
  const Eigen::ArrayXXd r = (p - t).array();
  ASSERT_GT((r.abs() > delta).count(), 3);  // both branches exercised
  ASSERT_GT((r.abs() < delta).count(), 3);
  Eigen::MatrixXd g;
  const double l = HuberLoss(p, t, delta, &g);
  double expect = 0.0;
  for (Eigen::Index i = 0; i < r.size(); ++i) {
    const double a = std::abs(r(i));
    expect += a <= delta ? 0.5 * a * a : delta * (a - 0.5 * delta);
  }
  EXPECT_NEAR(l, expect / 30.0, 1e-15);
  auto f = [&](const Eigen::VectorXd& pf) {
    return HuberLoss(Eigen::Map<const Eigen::MatrixXd>(pf.data(), 5, 6), t, delta);
  };
  EXPECT_TRUE(GradientsMatch(Flatten(g), NumericalGradient(f, Flatten(p))));
  // Small residuals: Huber equals half the squared error.
  const Eigen::MatrixXd q = t.array() + 0.01;
  EXPECT_NEAR(HuberLoss(q, t, delta), 0.5 * MeanSquaredError(q, t), 1e-15);
}

TEST(InitScheme, StringRoundTrip) {
  for (InitScheme s : {InitScheme::kHe, InitScheme::kGlorot, InitScheme::kZero}) {
    InitScheme parsed = InitScheme::kZero;
    ASSERT_TRUE(FromString(ToString(s), &parsed));
    EXPECT_EQ(parsed, s);
  }
  InitScheme parsed = InitScheme::kHe;
  EXPECT_FALSE(FromString("xavier-ish", &parsed));
}

}  // namespace
}  // namespace safetune::nn
