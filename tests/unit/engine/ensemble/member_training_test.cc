#include "engine/ensemble/member_training.h"

#include <cmath>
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

std::vector<int> Sizes(const MemberNetwork& net) {
  std::vector<int> sizes{net.input_size()};
  for (int h : net.hidden_sizes()) sizes.push_back(h);
  sizes.push_back(net.output_size());
  return sizes;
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

class ResidualShapes : public ::testing::TestWithParam<Shape> {};

// Every block of the hand-written LM Jacobian against central differences of the residual.
TEST_P(ResidualShapes, OutputResidualJacobianMatchesCentralDifferences) {
  const Shape shape = GetParam();
  for (std::uint64_t seed : {11u, 12u}) {
    MemberNetwork net(shape.in, shape.hidden, shape.out, shape.skip);
    std::mt19937_64 rng(seed);
    net.InitializeGlorot(&rng);
    net.mutable_parameters()->array() += 0.1;  // non-zero biases and skip
    const std::vector<int> sizes = Sizes(net);
    const Eigen::VectorXd z = RandomMatrix(shape.in, 1, &rng).col(0);
    for (int o = 0; o < shape.out; ++o) {
      const MlpOutputResidual residual(&sizes, z.data(), 0.37, 0.8, shape.skip);
      std::vector<double*> blocks;
      for (int l = 0; l + 1 < net.num_layers(); ++l) {
        for (int j = 0; j < net.fan_out(l); ++j) {
          blocks.push_back(net.mutable_parameters()->data() + net.RowOffset(l, j));
        }
      }
      blocks.push_back(net.mutable_parameters()->data() + net.RowOffset(net.num_layers() - 1, o));
      if (shape.skip) blocks.push_back(net.mutable_parameters()->data() + net.SkipOffset(o));
      ASSERT_EQ(residual.parameter_block_sizes().size(), blocks.size());
      std::vector<std::vector<double>> jac_storage;
      std::vector<double*> jacobians;
      for (int32_t size : residual.parameter_block_sizes()) {
        jac_storage.emplace_back(size, 0.0);
      }
      for (std::vector<double>& j : jac_storage) jacobians.push_back(j.data());
      double r = 0.0;
      ASSERT_TRUE(residual.Evaluate(blocks.data(), &r, jacobians.data()));
      // The residual itself: (f_o(z) − y) · scale.
      const double f = net.Forward(z)(o, 0);
      EXPECT_NEAR(r, (f - 0.37) * 0.8, 1e-12);
      const double h = 1e-6;
      for (size_t b = 0; b < blocks.size(); ++b) {
        for (int p = 0; p < residual.parameter_block_sizes()[b]; ++p) {
          const double saved = blocks[b][p];
          double rp = 0.0;
          double rm = 0.0;
          blocks[b][p] = saved + h;
          residual.Evaluate(blocks.data(), &rp, nullptr);
          blocks[b][p] = saved - h;
          residual.Evaluate(blocks.data(), &rm, nullptr);
          blocks[b][p] = saved;
          const double fd = (rp - rm) / (2 * h);
          EXPECT_NEAR(jacobians[b][p], fd, 1e-7 * (1.0 + std::abs(fd)))
              << "output " << o << " block " << b << " entry " << p;
        }
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Shapes, ResidualShapes,
                         ::testing::Values(Shape{3, {}, 2, false}, Shape{4, {5}, 3, false},
                                           Shape{3, {4, 6}, 2, false}, Shape{4, {5}, 3, true},
                                           Shape{3, {4, 6}, 2, true}),
                         ShapeName);

class WeightDecayBias : public ::testing::TestWithParam<bool> {};

TEST_P(WeightDecayBias, JacobianMatchesCentralDifferences) {
  const bool has_bias = GetParam();
  const int fan_in = 4;
  const int block = has_bias ? fan_in + 1 : fan_in;
  const WeightDecayResidual residual(fan_in, 0.3, has_bias);
  std::vector<double> row{0.5, -1.0, 2.0, 0.25, 7.0};  // last entry is the bias (if any)
  row.resize(block);
  double* blocks[] = {row.data()};
  std::vector<double> jac(fan_in * block);
  double* jacobians[] = {jac.data()};
  std::vector<double> r(fan_in);
  ASSERT_TRUE(residual.Evaluate(blocks, r.data(), jacobians));
  for (int k = 0; k < fan_in; ++k) EXPECT_DOUBLE_EQ(r[k], 0.3 * row[k]);
  const double h = 1e-6;
  for (int p = 0; p < block; ++p) {
    std::vector<double> rp(fan_in), rm(fan_in);
    const double saved = row[p];
    row[p] = saved + h;
    residual.Evaluate(blocks, rp.data(), nullptr);
    row[p] = saved - h;
    residual.Evaluate(blocks, rm.data(), nullptr);
    row[p] = saved;
    for (int k = 0; k < fan_in; ++k) {
      EXPECT_NEAR(jac[k * block + p], (rp[k] - rm[k]) / (2 * h), 1e-8);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Bias, WeightDecayBias, ::testing::Bool());

TEST(FitRidge, RecoversAnExactAffineMapAndZeroesTheGradient) {
  std::mt19937_64 rng(21);
  const Eigen::MatrixXd w = RandomMatrix(2, 3, &rng);
  const Eigen::VectorXd b = RandomMatrix(2, 1, &rng).col(0);
  const Eigen::MatrixXd z = RandomMatrix(3, 40, &rng);
  Eigen::MatrixXd y = w * z;
  y.colwise() += b;
  MemberNetwork net(3, {}, 2);
  const MemberTrainingReport exact = FitRidge(z, y, 1e-12, &net);
  ASSERT_TRUE(exact.usable) << exact.message;
  const std::vector<DenseLayerWeights> layers = net.ToLayers();
  EXPECT_LT((layers[0].weight - w).cwiseAbs().maxCoeff(), 1e-8);
  EXPECT_LT((layers[0].bias - b).cwiseAbs().maxCoeff(), 1e-8);
  // With a real ridge the closed form is the minimiser of the shared objective: ∇L = 0.
  MemberNetwork ridged(3, {}, 2);
  ASSERT_TRUE(FitRidge(z, y, 0.5, &ridged).usable);
  Eigen::VectorXd gradient;
  ridged.LossAndGradient(z, y, 0.5, &gradient);
  EXPECT_LT(gradient.cwiseAbs().maxCoeff(), 1e-10);
}

TEST(FitRidge, ZeroRidgeWithCollinearInputsIsNotUsable) {
  Eigen::MatrixXd z(2, 10);
  for (int i = 0; i < 10; ++i) z.col(i) << i, 2.0 * i;  // second row = 2 × first
  const Eigen::MatrixXd y = Eigen::MatrixXd::Ones(1, 10);
  MemberNetwork net(2, {}, 1);
  const MemberTrainingReport report = FitRidge(z, y, 0.0, &net);
  EXPECT_FALSE(report.usable);
  EXPECT_FALSE(report.message.empty());
}

// A nonlinear target that no affine map explains: both MLP trainers must learn it.
void NonlinearData(int n, std::uint64_t seed, Eigen::MatrixXd* z, Eigen::MatrixXd* y) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(-1.5, 1.5);
  z->resize(2, n);
  y->resize(1, n);
  for (int i = 0; i < n; ++i) {
    (*z)(0, i) = uniform(rng);
    (*z)(1, i) = uniform(rng);
    (*y)(0, i) = std::sin(2.0 * (*z)(0, i)) * (*z)(1, i);
  }
}

double HeldOutMse(const MemberNetwork& net, const Eigen::MatrixXd& z, const Eigen::MatrixXd& y) {
  return (net.Forward(z) - y).squaredNorm() / static_cast<double>(z.cols());
}

TEST(MlpTrainers, BothTrainersLearnANonlinearMapMuchBetterThanALinearFit) {
  Eigen::MatrixXd z, y, z_test, y_test;
  NonlinearData(200, 31, &z, &y);
  NonlinearData(400, 32, &z_test, &y_test);
  MemberNetwork linear(2, {}, 1);
  ASSERT_TRUE(FitRidge(z, y, 1e-6, &linear).usable);
  const double linear_mse = HeldOutMse(linear, z_test, y_test);

  for (std::uint64_t seed : {41u, 42u}) {
    MemberNetwork init(2, {16}, 1, /*linear_skip=*/seed == 42u);
    std::mt19937_64 rng(seed);
    init.InitializeGlorot(&rng);

    MemberNetwork lm_net = init;
    LevenbergMarquardtOptions lm;
    lm.max_iterations = 100;
    const double before = lm_net.LossAndGradient(z, y, 1e-4, nullptr);
    const MemberTrainingReport lm_report = TrainLevenbergMarquardt(z, y, 1e-4, lm, &lm_net);
    ASSERT_TRUE(lm_report.usable) << lm_report.message;
    // Ceres' cost is the same objective as LossAndGradient.
    EXPECT_NEAR(lm_report.initial_loss, before, 1e-10 * before);
    EXPECT_NEAR(lm_report.final_loss, lm_net.LossAndGradient(z, y, 1e-4, nullptr),
                1e-10 * lm_report.final_loss + 1e-14);
    EXPECT_LT(HeldOutMse(lm_net, z_test, y_test), 0.1 * linear_mse);

    MemberNetwork adam_net = init;
    AdamTrainingOptions adam;
    std::mt19937_64 order_rng(seed + 1);
    const MemberTrainingReport adam_report = TrainAdam(z, y, 1e-4, adam, &order_rng, &adam_net);
    ASSERT_TRUE(adam_report.usable) << adam_report.message;
    EXPECT_LT(adam_report.final_loss, adam_report.initial_loss);
    EXPECT_LT(HeldOutMse(adam_net, z_test, y_test), 0.1 * linear_mse);
  }
}

TEST(TrainerOptions, IsValidNamesTheField) {
  std::string why;
  LevenbergMarquardtOptions lm;
  EXPECT_TRUE(lm.IsValid(&why));
  lm.max_iterations = 0;
  EXPECT_FALSE(lm.IsValid(&why));
  EXPECT_NE(why.find("max_iterations"), std::string::npos);
  lm = LevenbergMarquardtOptions();
  lm.linear_solver = ceres::ITERATIVE_SCHUR;
  EXPECT_FALSE(lm.IsValid(&why));
  EXPECT_NE(why.find("linear_solver"), std::string::npos);

  AdamTrainingOptions adam;
  EXPECT_TRUE(adam.IsValid(&why));
  adam.learning_rate = -1.0;
  EXPECT_FALSE(adam.IsValid(&why));
  EXPECT_NE(why.find("learning_rate"), std::string::npos);
  adam = AdamTrainingOptions();
  adam.batch_size = 0;
  EXPECT_FALSE(adam.IsValid(&why));
  EXPECT_NE(why.find("batch_size"), std::string::npos);
}

}  // namespace
}  // namespace safetune::ensemble
