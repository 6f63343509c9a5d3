#include "engine/acquisition/acquisition_network.h"

#include <cmath>
#include <cstring>
#include <random>

#include <gtest/gtest.h>

#include "engine/nn/adam.h"
#include "engine/nn/dense.h"
#include "engine/nn/random.h"
#include "tests/unit/engine/nn/gradient_check.h"

namespace safetune::acquisition {
namespace {

using nn::testing::GradientsMatch;
using nn::testing::NumericalGradient;

Eigen::MatrixXd RandomMatrix(int rows, int cols, std::mt19937_64* rng, double scale = 1.0) {
  Eigen::MatrixXd m(rows, cols);
  for (Eigen::Index j = 0; j < cols; ++j)
    for (Eigen::Index i = 0; i < rows; ++i) m(i, j) = scale * nn::StandardNormal(rng);
  return m;
}

AcquisitionNetwork::Architecture SmallArch() {
  AcquisitionNetwork::Architecture a;
  a.encoder = {.action_size = 1, .outcome_size = 1, .hidden_size = 8, .embedding_size = 4};
  a.query_size = 2;
  a.q_hidden_sizes = {6, 5};
  return a;
}

AcquisitionNetwork MakeNet(std::uint64_t seed, const AcquisitionNetwork::Architecture& arch) {
  AcquisitionNetwork net(arch);
  std::mt19937_64 rng(seed);
  net.Initialize(&rng);
  Eigen::VectorXd p = net.GetParameters();
  p += RandomMatrix(static_cast<int>(p.size()), 1, &rng, 0.05);  // non-zero biases everywhere
  net.SetParameters(p);
  HistoryEncoder::Normalization norm;
  norm.shift = RandomMatrix(arch.encoder.step_size(), 1, &rng, 0.2);
  norm.scale = Eigen::VectorXd::Constant(arch.encoder.step_size(), 1.5);
  net.mutable_encoder().set_normalization(norm);
  return net;
}

// The DQN use: Huber loss on Q(U, Encode(history)) against a target y, differentiated with respect
// to every weight — Q layers, projection, and the LSTM through time.
TEST(AcquisitionNetwork, LossGradientFlowsThroughQIntoTheLstm) {
  const AcquisitionNetwork::Architecture arch = SmallArch();
  for (int steps_count : {0, 1, 12}) {
    const AcquisitionNetwork net = MakeNet(11, arch);
    std::mt19937_64 rng(12 + steps_count);
    const Eigen::MatrixXd steps = RandomMatrix(arch.encoder.step_size(), steps_count, &rng);
    const Eigen::VectorXd u = RandomMatrix(2, 1, &rng);
    AcquisitionNetwork::Workspace ws;
    const double q = net.Evaluate(steps, u, &ws);
    for (double target : {q + 0.3, q - 5.0}) {  // quadratic and linear Huber branches
      Eigen::VectorXd dq;
      nn::HuberLoss(Eigen::VectorXd::Constant(1, q), Eigen::VectorXd::Constant(1, target), 1.0,
                    &dq);
      Eigen::VectorXd grad = Eigen::VectorXd::Zero(net.num_parameters());
      net.Backward(ws, dq(0), grad);
      auto loss = [&](const Eigen::VectorXd& p) {
        AcquisitionNetwork n = net;
        n.SetParameters(p);
        AcquisitionNetwork::Workspace w;
        const double qq = n.Evaluate(steps, u, &w);
        return nn::HuberLoss(Eigen::VectorXd::Constant(1, qq), Eigen::VectorXd::Constant(1, target),
                             1.0);
      };
      EXPECT_TRUE(GradientsMatch(grad, NumericalGradient(loss, net.GetParameters())))
          << "T = " << steps_count << ", target " << target;
      const int n_lstm = net.encoder().lstm().num_parameters();
      if (steps_count > 1) {
        EXPECT_GT(grad.head(n_lstm).norm(), 0.0);  // the LSTM does receive gradient
      } else if (steps_count == 0) {
        EXPECT_EQ(grad.head(n_lstm).norm(), 0.0);
      }
    }
  }
}

TEST(AcquisitionNetwork, QNetworkForMilpEqualsQ) {
  AcquisitionNetwork::Architecture arch;  // defaults: ADMETS sizes, hidden 32, Z 16, Q 32-32
  const AcquisitionNetwork net = MakeNet(21, arch);
  std::mt19937_64 rng(22);
  for (int steps_count : {0, 3, 30}) {
    const Eigen::MatrixXd steps = RandomMatrix(arch.encoder.step_size(), steps_count, &rng);
    HistoryEncoder::Workspace ews;
    const Eigen::VectorXd z = net.Encode(steps, &ews);
    const ReluNetwork milp = net.QNetworkForMilp(z);
    std::string why;
    ASSERT_TRUE(milp.IsValid(&why)) << why;
    QFunction::Workspace qws;
    AcquisitionNetwork::Workspace ws;
    for (int i = 0; i < 20; ++i) {
      const Eigen::VectorXd u = RandomMatrix(1, 1, &rng, 2.0);
      const double q = net.Q(u, z, &qws);
      EXPECT_NEAR(milp.Evaluate(u), q, 1e-12);
      EXPECT_EQ(net.Evaluate(steps, u, &ws), q);
    }
  }
}

TEST(AcquisitionNetwork, SoftUpdateMixesParameters) {
  const AcquisitionNetwork::Architecture arch = SmallArch();
  const AcquisitionNetwork online = MakeNet(31, arch);
  AcquisitionNetwork target = MakeNet(32, arch);
  const Eigen::VectorXd theta = online.GetParameters();
  const Eigen::VectorXd phi = target.GetParameters();
  ASSERT_GT((theta - phi).norm(), 1.0);
  target.SoftUpdateFrom(online, 0.01);
  EXPECT_LT((target.GetParameters() - (0.01 * theta + 0.99 * phi)).lpNorm<Eigen::Infinity>(),
            1e-15);
  EXPECT_EQ(target.encoder().normalization().shift, online.encoder().normalization().shift);
  target.SoftUpdateFrom(online, 1.0);
  EXPECT_EQ(target.GetParameters(), theta);
  AcquisitionNetwork frozen = MakeNet(33, arch);
  const Eigen::VectorXd before = frozen.GetParameters();
  frozen.SoftUpdateFrom(online, 0.0);
  EXPECT_EQ(frozen.GetParameters(), before);
}

TEST(AcquisitionNetwork, SeededInitializationIsDeterministic) {
  const AcquisitionNetwork::Architecture arch;
  AcquisitionNetwork a(arch), b(arch), c(arch);
  std::mt19937_64 ra(5), rb(5), rc(6);
  a.Initialize(&ra);
  b.Initialize(&rb);
  c.Initialize(&rc);
  EXPECT_EQ(a.GetParameters(), b.GetParameters());
  EXPECT_NE(a.GetParameters(), c.GetParameters());
  EXPECT_EQ(a.num_parameters(),
            4 * 32 * (4 + 32) + 4 * 32 +                      // LSTM on 4-entry steps
                16 * (32 + 4) + 16 +                          // projection of [h; mean; std] to Z
                (1 + 16) * 32 + 32 + 32 * 32 + 32 + 32 + 1);  // Q
}

TEST(AcquisitionNetwork, JsonRoundTripIsBitExact) {
  const AcquisitionNetwork::Architecture arch = SmallArch();
  const AcquisitionNetwork net = MakeNet(41, arch);
  const std::string text = AcquisitionNetworkToJson(net).dump();
  std::string why;
  std::optional<AcquisitionNetwork> back =
      AcquisitionNetworkFromJson(nlohmann::json::parse(text), &arch, &why);
  ASSERT_TRUE(back) << why;
  const Eigen::VectorXd p = net.GetParameters(), q = back->GetParameters();
  ASSERT_EQ(p.size(), q.size());
  EXPECT_EQ(std::memcmp(p.data(), q.data(), sizeof(double) * p.size()), 0);
  EXPECT_EQ(back->encoder().normalization().shift, net.encoder().normalization().shift);
  EXPECT_EQ(back->encoder().normalization().scale, net.encoder().normalization().scale);
  EXPECT_EQ(AcquisitionNetworkToJson(*back).dump(), text);
  // Same outputs.
  std::mt19937_64 rng(42);
  const Eigen::MatrixXd steps = RandomMatrix(4, 6, &rng);
  const Eigen::VectorXd u = RandomMatrix(2, 1, &rng);
  AcquisitionNetwork::Workspace w1, w2;
  EXPECT_EQ(net.Evaluate(steps, u, &w1), back->Evaluate(steps, u, &w2));
}

TEST(AcquisitionNetwork, JsonRejectsMismatches) {
  const AcquisitionNetwork::Architecture arch = SmallArch();
  const nlohmann::json good = AcquisitionNetworkToJson(MakeNet(51, arch));
  std::string why;

  AcquisitionNetwork::Architecture other = arch;
  other.encoder.hidden_size = 16;
  EXPECT_FALSE(AcquisitionNetworkFromJson(good, &other, &why));
  EXPECT_NE(why.find("architecture mismatch"), std::string::npos) << why;
  EXPECT_NE(why.find("lstm 8"), std::string::npos) << why;

  nlohmann::json j = good;
  j["format_version"] = 7;
  EXPECT_FALSE(AcquisitionNetworkFromJson(j, nullptr, &why));
  EXPECT_NE(why.find("format_version 7 is not supported"), std::string::npos) << why;

  j = good;
  j["kind"] = "mlp";
  EXPECT_FALSE(AcquisitionNetworkFromJson(j, nullptr, &why));
  EXPECT_NE(why.find("expected kind"), std::string::npos) << why;

  j = good;
  j["architecture"]["embedding_size"] = 5;  // weights were written for Z of size 4
  EXPECT_FALSE(AcquisitionNetworkFromJson(j, nullptr, &why));
  EXPECT_NE(why.find("projection.weight: shape"), std::string::npos) << why;

  j = good;
  j["normalization"]["scale"][1] = -1.0;
  EXPECT_FALSE(AcquisitionNetworkFromJson(j, nullptr, &why));
  EXPECT_NE(why.find("scale must be finite and > 0"), std::string::npos) << why;

  j = good;
  j["q"]["layers"][2]["bias"] = nlohmann::json::array({1.0, 2.0});
  EXPECT_FALSE(AcquisitionNetworkFromJson(j, nullptr, &why));
  EXPECT_NE(why.find("layers[2].bias: size 2"), std::string::npos) << why;

  j = good;
  j.erase("lstm");
  EXPECT_FALSE(AcquisitionNetworkFromJson(j, nullptr, &why));
  EXPECT_NE(why.find("lstm: missing"), std::string::npos) << why;
}

// Learning sanity: the whole network (LSTM → Z → Q) learns a target that depends on the history,
// y = 2 u · mean(outcomes) + last action, from 128 histories of 2–10 steps with full-batch Adam,
// and predicts 64 held-out histories: held-out MSE must be below 10% of the targets' variance
// (the variance itself is asserted to be > 0.3, so a constant predictor fails).
TEST(AcquisitionNetwork, LearnsAHistoryDependentTarget) {
  AcquisitionNetwork::Architecture arch;
  arch.encoder = {.action_size = 1, .outcome_size = 1, .hidden_size = 16, .embedding_size = 8};
  arch.q_hidden_sizes = {16, 16};
  AcquisitionNetwork net(arch);
  std::mt19937_64 rng(2025);
  net.Initialize(&rng);

  struct Sample {
    Eigen::MatrixXd steps;
    Eigen::VectorXd u;
    double y = 0.0;
  };
  auto make = [&](int n) {
    std::vector<Sample> data;
    for (int i = 0; i < n; ++i) {
      const int t = 2 + static_cast<int>(nn::UniformOpen01(&rng) * 9.0);
      Sample s;
      s.steps.resize(4, t);
      double mean_outcome = 0.0;
      for (int k = 0; k < t; ++k) {
        const double a = nn::Uniform(-1.0, 1.0, &rng);
        const double o = nn::Uniform(-1.0, 1.0, &rng);
        s.steps.col(k) << a, o, 0.5 * o, 0.2;
        mean_outcome += o / t;
      }
      s.u = Eigen::VectorXd::Constant(1, nn::Uniform(-1.0, 1.0, &rng));
      s.y = 2.0 * s.u(0) * mean_outcome + s.steps(0, t - 1);
      data.push_back(std::move(s));
    }
    return data;
  };
  const std::vector<Sample> train = make(128);
  const std::vector<Sample> test = make(64);
  double mean_y = 0.0, var_y = 0.0;
  for (const Sample& s : test) mean_y += s.y / test.size();
  for (const Sample& s : test) var_y += (s.y - mean_y) * (s.y - mean_y) / test.size();
  ASSERT_GT(var_y, 0.3);

  nn::Adam::Options o;
  o.learning_rate = 3e-3;
  nn::Adam adam(net.num_parameters(), o);
  Eigen::VectorXd params = net.GetParameters();
  Eigen::VectorXd grad(net.num_parameters());
  AcquisitionNetwork::Workspace ws;
  auto mse = [&](const std::vector<Sample>& data) {
    double l = 0.0;
    for (const Sample& s : data) {
      const double e = net.Evaluate(s.steps, s.u, &ws) - s.y;
      l += e * e / data.size();
    }
    return l;
  };
  const double initial = mse(test);
  for (int epoch = 0; epoch < 400; ++epoch) {
    grad.setZero();
    for (const Sample& s : train) {
      const double e = net.Evaluate(s.steps, s.u, &ws) - s.y;
      net.Backward(ws, 2.0 * e / train.size(), grad);
    }
    adam.Step(grad, &params);
    net.SetParameters(params);
  }
  EXPECT_GT(initial, 0.5 * var_y);
  EXPECT_LT(mse(test), 0.1 * var_y);
}

}  // namespace
}  // namespace safetune::acquisition
