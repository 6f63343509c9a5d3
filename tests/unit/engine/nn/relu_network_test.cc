#include "engine/nn/relu_network.h"

#include <gtest/gtest.h>

namespace safetune {
namespace {

ReluNetwork TinyNetwork() {
  ReluNetwork net;
  Eigen::MatrixXd w1(2, 1);
  w1 << 1.0, -1.0;
  Eigen::VectorXd b1(2);
  b1 << 0.0, 1.0;
  Eigen::MatrixXd w2(1, 2);
  w2 << 2.0, 3.0;
  Eigen::VectorXd b2(1);
  b2 << -0.5;
  net.layers = {{w1, b1}, {w2, b2}};
  return net;
}

TEST(ReluNetwork, EvaluatesByHand) {
  ReluNetwork net = TinyNetwork();
  std::string why;
  ASSERT_TRUE(net.IsValid(&why)) << why;
  Eigen::VectorXd u(1);
  u << 0.25;  // h = (0.25, 0.75) -> 0.5 + 2.25 - 0.5
  EXPECT_DOUBLE_EQ(net.Evaluate(u), 2.25);
  u << 2.0;  // h = (2, 0) -> 4 - 0.5
  EXPECT_DOUBLE_EQ(net.Evaluate(u), 3.5);
  EXPECT_EQ(net.HiddenPreActivations(u)[0](1), -1.0);
}

TEST(ReluNetwork, IsValidNamesTheProblem) {
  ReluNetwork net = TinyNetwork();
  net.layers[1].weight.resize(2, 2);
  net.layers[1].weight.setOnes();
  net.layers[1].bias.setZero(2);
  std::string why;
  EXPECT_FALSE(net.IsValid(&why));
  EXPECT_NE(why.find("one row"), std::string::npos);
  EXPECT_FALSE(ReluNetwork{}.IsValid(&why));
}

}  // namespace
}  // namespace safetune
