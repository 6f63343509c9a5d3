#include "engine/ensemble/member_network.h"

#include <cmath>
#include <limits>
#include <ostream>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Core>

namespace safetune::ensemble {
namespace {

Eigen::MatrixXd RandomMatrix(int rows, int cols, std::mt19937_64* rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::MatrixXd m(rows, cols);
  for (int c = 0; c < cols; ++c) {
    for (int r = 0; r < rows; ++r) m(r, c) = normal(*rng);
  }
  return m;
}

MemberNetwork RandomNetwork(int in, std::vector<int> hidden, int out, bool skip,
                            std::uint64_t seed) {
  MemberNetwork net(in, std::move(hidden), out, skip);
  std::mt19937_64 rng(seed);
  net.InitializeGlorot(&rng);
  if (skip) {
    std::normal_distribution<double> normal(0.0, 0.5);
    Eigen::MatrixXd s(out, in);
    for (int r = 0; r < out; ++r) {
      for (int c = 0; c < in; ++c) s(r, c) = normal(rng);
    }
    net.SetSkipWeight(s);
  }
  // Non-zero biases so that the bias gradients are exercised.
  std::normal_distribution<double> normal(0.0, 0.3);
  for (int l = 0; l < net.num_layers(); ++l) {
    for (int j = 0; j < net.fan_out(l); ++j) {
      (*net.mutable_parameters())(net.RowOffset(l, j) + net.fan_in(l)) = normal(rng);
    }
  }
  return net;
}

struct Shape {
  int in;
  std::vector<int> hidden;
  int out;
  bool skip;
};

void PrintTo(const Shape& shape, std::ostream* os) {
  *os << "in " << shape.in << ", hidden " << shape.hidden.size() << " layers, out " << shape.out
      << (shape.skip ? ", skip" : "");
}

std::string ShapeName(const ::testing::TestParamInfo<Shape>& info) {
  std::string name = "in" + std::to_string(info.param.in);
  for (int h : info.param.hidden) name += "_h" + std::to_string(h);
  name += "_out" + std::to_string(info.param.out);
  if (info.param.skip) name += "_skip";
  return name;
}

class MemberNetworkShapes : public ::testing::TestWithParam<Shape> {};

TEST_P(MemberNetworkShapes, LossGradientMatchesCentralDifferences) {
  const Shape shape = GetParam();
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    MemberNetwork net = RandomNetwork(shape.in, shape.hidden, shape.out, shape.skip, seed);
    std::mt19937_64 rng(seed + 100);
    const Eigen::MatrixXd z = RandomMatrix(shape.in, 7, &rng);
    const Eigen::MatrixXd y = RandomMatrix(shape.out, 7, &rng);
    const double lambda = 0.03;
    Eigen::VectorXd gradient;
    net.LossAndGradient(z, y, lambda, &gradient);
    ASSERT_EQ(gradient.size(), net.num_parameters());
    const double h = 1e-6;
    for (int p = 0; p < net.num_parameters(); ++p) {
      MemberNetwork plus = net;
      MemberNetwork minus = net;
      (*plus.mutable_parameters())(p) += h;
      (*minus.mutable_parameters())(p) -= h;
      const double fd = (plus.LossAndGradient(z, y, lambda, nullptr) -
                         minus.LossAndGradient(z, y, lambda, nullptr)) /
                        (2 * h);
      EXPECT_NEAR(gradient(p), fd, 1e-7 * (1.0 + std::abs(fd))) << "parameter " << p;
    }
  }
}

TEST_P(MemberNetworkShapes, InputJacobianMatchesCentralDifferences) {
  const Shape shape = GetParam();
  for (std::uint64_t seed : {4u, 5u, 6u}) {
    const MemberNetwork net = RandomNetwork(shape.in, shape.hidden, shape.out, shape.skip, seed);
    std::mt19937_64 rng(seed + 200);
    const Eigen::VectorXd z = RandomMatrix(shape.in, 1, &rng).col(0);
    const Eigen::MatrixXd jac = net.InputJacobian(z);
    ASSERT_EQ(jac.rows(), shape.out);
    ASSERT_EQ(jac.cols(), shape.in);
    const double h = 1e-6;
    for (int k = 0; k < shape.in; ++k) {
      Eigen::VectorXd zp = z;
      Eigen::VectorXd zm = z;
      zp(k) += h;
      zm(k) -= h;
      const Eigen::VectorXd fd = (net.Forward(zp) - net.Forward(zm)).col(0) / (2 * h);
      for (int o = 0; o < shape.out; ++o) {
        EXPECT_NEAR(jac(o, k), fd(o), 1e-7 * (1.0 + std::abs(fd(o))));
      }
    }
  }
}

TEST_P(MemberNetworkShapes, LayersRoundTripExactly) {
  const Shape shape = GetParam();
  const MemberNetwork net = RandomNetwork(shape.in, shape.hidden, shape.out, shape.skip, 9);
  MemberNetwork copy;
  std::string why;
  const Eigen::MatrixXd skip = net.SkipWeight();
  ASSERT_TRUE(MemberNetwork::FromLayers(net.ToLayers(), &skip, &copy, &why)) << why;
  EXPECT_EQ(copy.hidden_sizes(), shape.hidden);
  EXPECT_EQ(copy.has_skip(), shape.skip);
  ASSERT_EQ(copy.num_parameters(), net.num_parameters());
  EXPECT_EQ(copy.parameters(), net.parameters());
}

INSTANTIATE_TEST_SUITE_P(Shapes, MemberNetworkShapes,
                         ::testing::Values(Shape{3, {}, 2, false}, Shape{4, {5}, 3, false},
                                           Shape{3, {4, 6}, 2, false}, Shape{4, {5}, 3, true},
                                           Shape{3, {4, 6}, 2, true}),
                         ShapeName);

TEST(MemberNetwork, ForwardMatchesHandComputedTwoLayerNet) {
  MemberNetwork net(2, {2}, 1);
  // Row layout: [w0, w1, bias].
  Eigen::VectorXd& p = *net.mutable_parameters();
  p << 0.5, -1.0, 0.1,  // hidden 0
      2.0, 0.25, -0.2,  // hidden 1
      1.5, -0.5, 0.3;   // output
  Eigen::VectorXd z(2);
  z << 0.4, -0.7;
  const double h0 = std::tanh(0.5 * 0.4 - 1.0 * -0.7 + 0.1);
  const double h1 = std::tanh(2.0 * 0.4 + 0.25 * -0.7 - 0.2);
  EXPECT_NEAR(net.Forward(z)(0, 0), 1.5 * h0 - 0.5 * h1 + 0.3, 1e-15);

  MemberNetwork with_skip(2, {2}, 1, /*linear_skip=*/true);
  with_skip.mutable_parameters()->head(9) = p;
  Eigen::MatrixXd s(1, 2);
  s << 0.7, -0.1;
  with_skip.SetSkipWeight(s);
  EXPECT_NEAR(with_skip.Forward(z)(0, 0), 1.5 * h0 - 0.5 * h1 + 0.3 + 0.7 * 0.4 - 0.1 * -0.7,
              1e-15);
}

TEST(MemberNetwork, FromLayersRejectsBadShapesAndNonFiniteValues) {
  std::vector<DenseLayerWeights> layers(2);
  layers[0].weight = Eigen::MatrixXd::Ones(3, 2);
  layers[0].bias = Eigen::VectorXd::Zero(3);
  layers[1].weight = Eigen::MatrixXd::Ones(1, 4);  // should be 1 x 3
  layers[1].bias = Eigen::VectorXd::Zero(1);
  MemberNetwork net;
  std::string why;
  EXPECT_FALSE(MemberNetwork::FromLayers(layers, nullptr, &net, &why));
  EXPECT_NE(why.find("layer 1"), std::string::npos) << why;
  layers[1].weight = Eigen::MatrixXd::Ones(1, 3);
  layers[0].bias(1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(MemberNetwork::FromLayers(layers, nullptr, &net, &why));
  layers[0].bias(1) = 0.0;
  EXPECT_TRUE(MemberNetwork::FromLayers(layers, nullptr, &net, &why)) << why;
  EXPECT_FALSE(MemberNetwork::FromLayers({}, nullptr, &net, &why));
  const Eigen::MatrixXd wrong_skip = Eigen::MatrixXd::Ones(2, 2);  // should be 1 x 2
  EXPECT_FALSE(MemberNetwork::FromLayers(layers, &wrong_skip, &net, &why));
  EXPECT_NE(why.find("skip"), std::string::npos) << why;
  const Eigen::MatrixXd skip = Eigen::MatrixXd::Ones(1, 2);
  EXPECT_TRUE(MemberNetwork::FromLayers(layers, &skip, &net, &why)) << why;
  EXPECT_TRUE(net.has_skip());
  EXPECT_FALSE(MemberNetwork::FromLayers({layers[1]}, &skip, &net, &why));  // affine + skip
}

}  // namespace
}  // namespace safetune::ensemble
