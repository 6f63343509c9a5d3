#include "engine/nn/lstm.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "engine/nn/lstm_kernel.h"
#include "engine/nn/random.h"
#include "tests/unit/engine/nn/gradient_check.h"

namespace safetune::nn {
namespace {

using testing::GradientsMatch;
using testing::NumericalGradient;

Eigen::MatrixXd RandomMatrix(int rows, int cols, std::mt19937_64* rng, double scale = 1.0) {
  Eigen::MatrixXd m(rows, cols);
  for (Eigen::Index j = 0; j < cols; ++j)
    for (Eigen::Index i = 0; i < rows; ++i) m(i, j) = scale * StandardNormal(rng);
  return m;
}

Eigen::VectorXd Flatten(const Eigen::MatrixXd& m) {
  return Eigen::Map<const Eigen::VectorXd>(m.data(), m.size());
}

Lstm MakeLstm(std::uint64_t seed, int d, int h) {
  Lstm lstm({.input_size = d, .hidden_size = h});
  std::mt19937_64 rng(seed);
  lstm.Initialize(&rng);
  // Perturb the biases so every gate's bias gradient is exercised away from the init pattern.
  lstm.bias += RandomMatrix(4 * h, 1, &rng, 0.3);
  return lstm;
}

// Reference forward pass written out with std:: functions, step by step.
Eigen::MatrixXd ReferenceHidden(const Lstm& lstm, const Eigen::MatrixXd& x) {
  const int h = lstm.hidden_size();
  Eigen::VectorXd hp = Eigen::VectorXd::Zero(h), cp = Eigen::VectorXd::Zero(h);
  Eigen::MatrixXd out(h, x.cols());
  auto sig = [](double v) { return 1.0 / (1.0 + std::exp(-v)); };
  for (Eigen::Index t = 0; t < x.cols(); ++t) {
    const Eigen::VectorXd a = lstm.input_weight * x.col(t) + lstm.recurrent_weight * hp + lstm.bias;
    for (int k = 0; k < h; ++k) {
      const double i = sig(a(k)), f = sig(a(h + k)), g = std::tanh(a(2 * h + k)),
                   o = sig(a(3 * h + k));
      cp(k) = f * cp(k) + i * g;
      hp(k) = o * std::tanh(cp(k));
    }
    out.col(t) = hp;
  }
  return out;
}

TEST(Lstm, ForwardMatchesAStepByStepReference) {
  const Lstm lstm = MakeLstm(1, 3, 5);
  std::mt19937_64 rng(2);
  const Eigen::MatrixXd x = RandomMatrix(3, 9, &rng, 2.0);
  Lstm::Workspace ws;
  lstm.Forward(x, &ws);
  const Eigen::MatrixXd ref = ReferenceHidden(lstm, x);
  EXPECT_LT((ws.hidden.rightCols(9) - ref).lpNorm<Eigen::Infinity>(), 1e-14);
  // Saturating inputs stay finite.
  lstm.Forward(1e4 * x, &ws);
  EXPECT_TRUE(ws.hidden.allFinite());
  EXPECT_LE(ws.hidden.cwiseAbs().maxCoeff(), 1.0);
}

TEST(Lstm, EmptySequenceGivesZeroStateAndNoGradient) {
  const Lstm lstm = MakeLstm(3, 2, 4);
  Lstm::Workspace ws;
  const Eigen::MatrixXd x(2, 0);
  lstm.Forward(x, &ws);
  EXPECT_EQ(ws.steps, 0);
  EXPECT_EQ(ws.hidden.col(0), Eigen::VectorXd::Zero(4));
  Eigen::VectorXd grad = Eigen::VectorXd::Zero(lstm.num_parameters());
  Eigen::MatrixXd dx;
  lstm.BackwardFinal(x, ws, Eigen::VectorXd::Ones(4), grad, &dx);
  EXPECT_EQ(grad.norm(), 0.0);
  EXPECT_EQ(dx.cols(), 0);
}

// L = Σ_t <C_t, h_t>: a loss on every hidden state, so BPTT combines direct and recurrent paths.
TEST(Lstm, BackpropagationThroughTimeMatchesFiniteDifferences) {
  for (std::uint64_t seed : {5u, 6u, 7u}) {
    const int d = 3, h = 4, steps = 7;
    const Lstm lstm = MakeLstm(seed, d, h);
    std::mt19937_64 rng(seed + 100);
    const Eigen::MatrixXd x = RandomMatrix(d, steps, &rng);
    const Eigen::MatrixXd c = RandomMatrix(h, steps, &rng);
    Lstm::Workspace ws;
    lstm.Forward(x, &ws);
    Eigen::VectorXd grad = Eigen::VectorXd::Zero(lstm.num_parameters());
    Eigen::MatrixXd dx;
    lstm.Backward(x, ws, c, grad, &dx);

    auto loss_of_params = [&](const Eigen::VectorXd& p) {
      Lstm l = lstm;
      l.SetParameters(p);
      Lstm::Workspace w;
      l.Forward(x, &w);
      return (c.array() * w.hidden.rightCols(steps).array()).sum();
    };
    EXPECT_TRUE(GradientsMatch(grad, NumericalGradient(loss_of_params, lstm.GetParameters())))
        << "seed " << seed;
    auto loss_of_input = [&](const Eigen::VectorXd& xf) {
      Lstm::Workspace w;
      lstm.Forward(Eigen::Map<const Eigen::MatrixXd>(xf.data(), d, steps), &w);
      return (c.array() * w.hidden.rightCols(steps).array()).sum();
    };
    EXPECT_TRUE(GradientsMatch(Flatten(dx), NumericalGradient(loss_of_input, Flatten(x))))
        << "seed " << seed;
  }
}

// Loss only on h_T, through a 30-step sequence (the encoder's case).
TEST(Lstm, FinalStateGradientMatchesFiniteDifferencesOverThirtySteps) {
  const int d = 4, h = 6, steps = 30;
  const Lstm lstm = MakeLstm(9, d, h);
  std::mt19937_64 rng(10);
  const Eigen::MatrixXd x = RandomMatrix(d, steps, &rng);
  const Eigen::VectorXd c = RandomMatrix(h, 1, &rng);
  Lstm::Workspace ws;
  lstm.Forward(x, &ws);
  Eigen::VectorXd grad = Eigen::VectorXd::Zero(lstm.num_parameters());
  Eigen::MatrixXd dx;
  lstm.BackwardFinal(x, ws, c, grad, &dx);
  auto loss_of_params = [&](const Eigen::VectorXd& p) {
    Lstm l = lstm;
    l.SetParameters(p);
    Lstm::Workspace w;
    l.Forward(x, &w);
    return c.dot(w.hidden.col(steps));
  };
  EXPECT_TRUE(GradientsMatch(grad, NumericalGradient(loss_of_params, lstm.GetParameters())));
  auto loss_of_input = [&](const Eigen::VectorXd& xf) {
    Lstm::Workspace w;
    lstm.Forward(Eigen::Map<const Eigen::MatrixXd>(xf.data(), d, steps), &w);
    return c.dot(w.hidden.col(steps));
  };
  EXPECT_TRUE(GradientsMatch(Flatten(dx), NumericalGradient(loss_of_input, Flatten(x))));
  // BackwardFinal equals Backward with a dh that is zero except in the last column.
  Eigen::MatrixXd dh = Eigen::MatrixXd::Zero(h, steps);
  dh.col(steps - 1) = c;
  Eigen::VectorXd grad2 = Eigen::VectorXd::Zero(lstm.num_parameters());
  lstm.Backward(x, ws, dh, grad2, nullptr);
  EXPECT_LT((grad2 - grad).norm(), 1e-13 * grad.norm());
}

TEST(Lstm, SeededInitializationIsDeterministicWithForgetBiasOne) {
  Lstm a({.input_size = 3, .hidden_size = 8});
  Lstm b({.input_size = 3, .hidden_size = 8});
  Lstm c({.input_size = 3, .hidden_size = 8});
  std::mt19937_64 ra(77), rb(77), rc(78);
  a.Initialize(&ra);
  b.Initialize(&rb);
  c.Initialize(&rc);
  EXPECT_EQ(a.GetParameters(), b.GetParameters());
  EXPECT_NE(a.GetParameters(), c.GetParameters());
  EXPECT_EQ(a.bias.segment(8, 8), Eigen::VectorXd::Ones(8));
  EXPECT_EQ(a.bias.head(8), Eigen::VectorXd::Zero(8));
  EXPECT_EQ(a.bias.tail(16), Eigen::VectorXd::Zero(16));
  const double bound = std::sqrt(6.0 / 11.0);
  EXPECT_LE(a.input_weight.cwiseAbs().maxCoeff(), bound);
  EXPECT_GT(a.input_weight.cwiseAbs().maxCoeff(), 0.5 * bound);
}

TEST(Lstm, ParameterLayoutRoundTrips) {
  const Lstm lstm = MakeLstm(12, 2, 3);
  const Eigen::VectorXd p = lstm.GetParameters();
  EXPECT_EQ(p.size(), 12 * 2 + 12 * 3 + 12);
  EXPECT_EQ(p(1), lstm.input_weight(1, 0));
  EXPECT_EQ(p(24), lstm.recurrent_weight(0, 0));
  EXPECT_EQ(p(60), lstm.bias(0));
  Lstm other({.input_size = 2, .hidden_size = 3});
  other.SetParameters(p);
  EXPECT_EQ(other.GetParameters(), p);
}

TEST(LstmKernel, ExpIsAccurateAndClampsOutsideTheDoubleRange) {
  double worst = 0.0;
  for (int k = -70000; k <= 70000; ++k) {
    const double x = k * 0.01 + 0.00123;  // [−700, 700], off the grid of exact powers
    worst = std::max(worst, std::abs(internal::KernelExp(x) - std::exp(x)) / std::exp(x));
  }
  EXPECT_LT(worst, 4e-16);
  EXPECT_EQ(internal::KernelExp(0.0), 1.0);
  EXPECT_EQ(internal::KernelExp(-1e6), internal::KernelExp(-708.0));
  EXPECT_EQ(internal::KernelExp(1e6), internal::KernelExp(708.0));
  EXPECT_TRUE(std::isfinite(internal::KernelExp(1e300)));
  EXPECT_GT(internal::KernelExp(-1e300), 0.0);
}

TEST(Lstm, ArchitectureValidationNamesTheField) {
  std::string why;
  EXPECT_FALSE((Lstm::Architecture{.input_size = 0, .hidden_size = 3}).IsValid(&why));
  EXPECT_NE(why.find("input_size"), std::string::npos);
  EXPECT_FALSE((Lstm::Architecture{.input_size = 2, .hidden_size = 0}).IsValid(&why));
  EXPECT_NE(why.find("hidden_size"), std::string::npos);
}

}  // namespace
}  // namespace safetune::nn
