#include "engine/nn/adam.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "engine/nn/dense.h"
#include "engine/nn/random.h"

namespace safetune::nn {
namespace {

TEST(AdamOptions, IsValidNamesTheField) {
  Adam::Options o;
  std::string why;
  EXPECT_TRUE(o.IsValid(&why));
  o.learning_rate = 0.0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("learning_rate"), std::string::npos);
  o = Adam::Options{};
  o.beta1 = 1.0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("beta1"), std::string::npos);
  o = Adam::Options{};
  o.beta2 = -0.1;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("beta2"), std::string::npos);
  o = Adam::Options{};
  o.epsilon = std::nan("");
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("epsilon"), std::string::npos);
  o = Adam::Options{};
  o.max_gradient_norm = -1.0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("max_gradient_norm"), std::string::npos);
}

// The first Adam step moves every coordinate by lr · sign(g) (bias correction makes m̂ = g,
// v̂ = g²), up to epsilon.
TEST(Adam, FirstStepIsLearningRateTimesSign) {
  Adam::Options o;
  o.learning_rate = 0.01;
  Adam adam(3, o);
  Eigen::VectorXd params = Eigen::VectorXd::Zero(3);
  Eigen::VectorXd g(3);
  g << 2.0, -0.5, 1e-3;
  const Adam::StepReport r = adam.Step(g, &params);
  EXPECT_EQ(r.status, AdamStepStatus::kApplied);
  EXPECT_FALSE(r.clipped);
  EXPECT_NEAR(params(0), -0.01, 1e-9);
  EXPECT_NEAR(params(1), 0.01, 1e-9);
  EXPECT_NEAR(params(2), -0.01, 1e-7);
  EXPECT_EQ(adam.step_count(), 1);
}

TEST(Adam, MatchesReferenceRecurrenceOverSeveralSteps) {
  Adam::Options o;
  o.learning_rate = 0.05;
  o.beta1 = 0.8;
  o.beta2 = 0.99;
  Adam adam(2, o);
  Eigen::VectorXd params(2);
  params << 1.0, -2.0;
  Eigen::Vector2d m = Eigen::Vector2d::Zero(), v = Eigen::Vector2d::Zero(), p(1.0, -2.0);
  for (int t = 1; t <= 5; ++t) {
    const Eigen::VectorXd g = Eigen::Vector2d(std::sin(t), std::cos(3.0 * t));
    adam.Step(g, &params);
    m = 0.8 * m + 0.2 * Eigen::Vector2d(g);
    v = 0.99 * v + 0.01 * Eigen::Vector2d(g.cwiseAbs2());
    for (int i = 0; i < 2; ++i) {
      const double mh = m(i) / (1.0 - std::pow(0.8, t));
      const double vh = v(i) / (1.0 - std::pow(0.99, t));
      p(i) -= 0.05 * mh / (std::sqrt(vh) + 1e-8);
    }
  }
  EXPECT_NEAR(params(0), p(0), 1e-13);
  EXPECT_NEAR(params(1), p(1), 1e-13);
}

TEST(Adam, ClipsTheGlobalNorm) {
  Adam::Options o;
  o.max_gradient_norm = 1.0;
  Adam adam(2, o);
  Eigen::VectorXd params = Eigen::VectorXd::Zero(2);
  const Adam::StepReport r = adam.Step(Eigen::Vector2d(30.0, 40.0), &params);
  EXPECT_TRUE(r.clipped);
  EXPECT_DOUBLE_EQ(r.gradient_norm, 50.0);
  // The moments saw the clipped gradient (0.6, 0.8).
  EXPECT_NEAR(adam.first_moment()(0), 0.1 * 0.6, 1e-15);
  EXPECT_NEAR(adam.first_moment()(1), 0.1 * 0.8, 1e-15);
}

TEST(Adam, SkipsNonFiniteGradientsWithoutChangingState) {
  Adam adam(2, Adam::Options{});
  Eigen::VectorXd params(2);
  params << 1.0, 2.0;
  adam.Step(Eigen::Vector2d(1.0, 1.0), &params);
  const Eigen::VectorXd before = params;
  const Eigen::VectorXd m_before = adam.first_moment();
  const Adam::StepReport r = adam.Step(Eigen::Vector2d(std::nan(""), 1.0), &params);
  EXPECT_EQ(r.status, AdamStepStatus::kNonFiniteGradient);
  EXPECT_STREQ(ToString(r.status), "non_finite_gradient");
  EXPECT_EQ(params, before);
  EXPECT_EQ(adam.first_moment(), m_before);
  EXPECT_EQ(adam.step_count(), 1);
}

TEST(Adam, MinimizesAnIllConditionedQuadratic) {
  // f(x) = Σ c_i (x_i − 1)², c spanning three decades.
  Eigen::VectorXd c(3);
  c << 0.1, 1.0, 100.0;
  Adam::Options o;
  o.learning_rate = 0.05;
  Adam adam(3, o);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(3);
  for (int it = 0; it < 2000; ++it) {
    const Eigen::VectorXd g = 2.0 * c.cwiseProduct(x - Eigen::VectorXd::Ones(3));
    adam.Step(g, &x);
  }
  EXPECT_LT((x - Eigen::VectorXd::Ones(3)).lpNorm<Eigen::Infinity>(), 1e-3);
}

// Tiny learning sanity test: a 1-16-16-1 ReLU MLP fits y = sin(2x) on [−1.5, 1.5] (40 points)
// with full-batch Adam. The variance of the targets is about 0.5; the fit must reach MSE < 5e-3.
TEST(Adam, TrainsAnMlpOnASmallRegression) {
  std::mt19937_64 rng(2024);
  const int n = 40;
  Eigen::MatrixXd x(1, n), y(1, n);
  for (int i = 0; i < n; ++i) {
    x(0, i) = -1.5 + 3.0 * i / (n - 1);
    y(0, i) = std::sin(2.0 * x(0, i));
  }
  Mlp net({.input_size = 1, .hidden_sizes = {16, 16}, .output_size = 1});
  net.Initialize(InitScheme::kHe, &rng);
  Adam::Options o;
  o.learning_rate = 1e-2;
  Adam adam(net.num_parameters(), o);
  Eigen::VectorXd params = net.GetParameters();
  Eigen::VectorXd grad(net.num_parameters());
  Mlp::Workspace ws;
  Eigen::MatrixXd dy;
  const double initial = MeanSquaredError(net.Forward(x, &ws), y);
  double loss = initial;
  for (int it = 0; it < 3000; ++it) {
    loss = MeanSquaredError(net.Forward(x, &ws), y, &dy);
    grad.setZero();
    net.Backward(ws, dy, grad, nullptr);
    adam.Step(grad, &params);
    net.SetParameters(params);
  }
  loss = MeanSquaredError(net.Forward(x, &ws), y);
  EXPECT_GT(initial, 0.05);
  EXPECT_LT(loss, 5e-3);
}

}  // namespace
}  // namespace safetune::nn
