#include "engine/acquisition/history_encoder.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "engine/nn/random.h"
#include "tests/unit/engine/nn/gradient_check.h"

namespace safetune::acquisition {
namespace {

using nn::testing::GradientsMatch;
using nn::testing::NumericalGradient;

Eigen::MatrixXd RandomMatrix(int rows, int cols, std::mt19937_64* rng) {
  Eigen::MatrixXd m(rows, cols);
  for (Eigen::Index j = 0; j < cols; ++j)
    for (Eigen::Index i = 0; i < rows; ++i) m(i, j) = nn::StandardNormal(rng);
  return m;
}

HistoryEncoder MakeEncoder(std::uint64_t seed, HistoryEncoder::Architecture arch) {
  HistoryEncoder enc(arch);
  std::mt19937_64 rng(seed);
  enc.Initialize(&rng);
  // Non-trivial normalization and biases.
  HistoryEncoder::Normalization norm;
  norm.shift = 0.3 * RandomMatrix(arch.step_size(), 1, &rng);
  norm.scale = (RandomMatrix(arch.step_size(), 1, &rng).array().abs() + 0.5).matrix();
  enc.set_normalization(norm);
  enc.mutable_projection().bias = 0.2 * RandomMatrix(arch.embedding_size, 1, &rng);
  return enc;
}

const HistoryEncoder::Architecture kSmall{
    .action_size = 2, .outcome_size = 1, .hidden_size = 6, .embedding_size = 4};

TEST(HistoryEncoder, MatchesTheDefinitionByHand) {
  const HistoryEncoder enc = MakeEncoder(1, kSmall);
  std::mt19937_64 rng(2);
  const Eigen::MatrixXd steps = RandomMatrix(kSmall.step_size(), 5, &rng);
  HistoryEncoder::Workspace ws;
  const Eigen::VectorXd z = enc.Encode(steps, &ws);

  const Eigen::MatrixXd x = (steps.colwise() - enc.normalization().shift).array().colwise() /
                            enc.normalization().scale.array();
  nn::Lstm::Workspace lw;
  enc.lstm().Forward(x, &lw);
  const int k = 3;
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(k), var = Eigen::VectorXd::Zero(k);
  for (int t = 0; t < 5; ++t) mean += x.col(t).head(k) / 5.0;
  for (int t = 0; t < 5; ++t) var += (x.col(t).head(k) - mean).cwiseAbs2() / 5.0;
  Eigen::VectorXd feature(6 + 2 * k);
  feature << lw.hidden.col(5), mean, var.cwiseSqrt();
  const Eigen::VectorXd expect = enc.projection().weight * feature + enc.projection().bias;
  EXPECT_LT((z - expect).lpNorm<Eigen::Infinity>(), 1e-13);
}

TEST(HistoryEncoder, EmptyHistoryGivesTheProjectionBias) {
  const HistoryEncoder enc = MakeEncoder(3, kSmall);
  HistoryEncoder::Workspace ws;
  const Eigen::MatrixXd none(kSmall.step_size(), 0);
  std::string why;
  ASSERT_TRUE(enc.CheckSteps(none, &why)) << why;
  EXPECT_EQ(enc.Encode(none, &ws), enc.projection().bias);
  // A single step: std part of the feature is zero.
  std::mt19937_64 rng(4);
  enc.Encode(RandomMatrix(kSmall.step_size(), 1, &rng), &ws);
  EXPECT_EQ(ws.feature.tail(3), Eigen::VectorXd::Zero(3));
  EXPECT_TRUE(ws.embedding.allFinite());
}

TEST(HistoryEncoder, EveryPrefixEqualsEncodingEachPrefix) {
  const HistoryEncoder enc = MakeEncoder(5, kSmall);
  std::mt19937_64 rng(6);
  const Eigen::MatrixXd steps = RandomMatrix(kSmall.step_size(), 12, &rng);
  HistoryEncoder::Workspace ws;
  Eigen::MatrixXd all;
  enc.EncodeEveryPrefix(steps, &ws, &all);
  ASSERT_EQ(all.cols(), 13);
  for (int t = 0; t <= 12; ++t) {
    HistoryEncoder::Workspace w;
    const Eigen::VectorXd z = enc.Encode(steps.leftCols(t), &w);
    EXPECT_LT((all.col(t) - z).lpNorm<Eigen::Infinity>(), 1e-12) << "prefix " << t;
  }
}

TEST(HistoryEncoder, BackwardMatchesFiniteDifferences) {
  for (int steps_count : {0, 1, 9}) {
    const HistoryEncoder enc = MakeEncoder(7, kSmall);
    std::mt19937_64 rng(8);
    const Eigen::MatrixXd steps = RandomMatrix(kSmall.step_size(), steps_count, &rng);
    const Eigen::VectorXd c = RandomMatrix(kSmall.embedding_size, 1, &rng);
    HistoryEncoder::Workspace ws;
    enc.Encode(steps, &ws);
    Eigen::VectorXd grad = Eigen::VectorXd::Zero(enc.num_parameters());
    enc.Backward(ws, c, grad);
    auto loss = [&](const Eigen::VectorXd& p) {
      HistoryEncoder e = enc;
      e.SetParameters(p);
      HistoryEncoder::Workspace w;
      return c.dot(e.Encode(steps, &w));
    };
    EXPECT_TRUE(GradientsMatch(grad, NumericalGradient(loss, enc.GetParameters())))
        << "T = " << steps_count;
    if (steps_count == 0) {
      EXPECT_EQ(grad.head(enc.lstm().num_parameters()).norm(), 0.0);  // LSTM unused
    }
  }
}

TEST(HistoryEncoder, ChecksRejectMalformedInput) {
  const HistoryEncoder enc(kSmall);
  std::string why;
  EXPECT_FALSE(enc.CheckSteps(Eigen::MatrixXd::Zero(4, 3), &why));
  EXPECT_NE(why.find("must have 5 entries"), std::string::npos) << why;
  Eigen::MatrixXd bad = Eigen::MatrixXd::Zero(5, 2);
  bad(3, 1) = std::nan("");
  EXPECT_FALSE(enc.CheckSteps(bad, &why));
  EXPECT_NE(why.find("finite"), std::string::npos) << why;

  HistoryEncoder::Normalization norm{Eigen::VectorXd::Zero(5), Eigen::VectorXd::Ones(5)};
  EXPECT_TRUE(enc.CheckNormalization(norm, &why)) << why;
  norm.scale(2) = 0.0;
  EXPECT_FALSE(enc.CheckNormalization(norm, &why));
  EXPECT_NE(why.find("scale"), std::string::npos) << why;
  norm.scale = Eigen::VectorXd::Ones(4);
  EXPECT_FALSE(enc.CheckNormalization(norm, &why));

  EXPECT_FALSE((HistoryEncoder::Architecture{.action_size = 0}).IsValid(&why));
  EXPECT_NE(why.find("action_size"), std::string::npos);
  EXPECT_FALSE((HistoryEncoder::Architecture{.embedding_size = 0}).IsValid(&why));
  EXPECT_NE(why.find("embedding_size"), std::string::npos);
}

TEST(HistoryEncoder, MakeStepConcatenatesInOrder) {
  const Eigen::VectorXd s =
      HistoryEncoder::MakeStep(Eigen::Vector2d(1, 2), Eigen::VectorXd::Constant(1, 3),
                               Eigen::VectorXd::Constant(1, 4), Eigen::VectorXd::Constant(1, 5));
  ASSERT_EQ(s.size(), 5);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(s(i), i + 1);
}

}  // namespace
}  // namespace safetune::acquisition
