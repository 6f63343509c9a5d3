#include "engine/acquisition/q_function.h"

#include <random>

#include <gtest/gtest.h>

#include "engine/nn/random.h"
#include "tests/unit/engine/nn/gradient_check.h"

namespace safetune::acquisition {
namespace {

using nn::testing::GradientsMatch;
using nn::testing::NumericalGradient;

Eigen::VectorXd RandomVector(int n, std::mt19937_64* rng, double scale = 1.0) {
  Eigen::VectorXd v(n);
  for (int i = 0; i < n; ++i) v(i) = scale * nn::StandardNormal(rng);
  return v;
}

QFunction MakeQ(std::uint64_t seed, QFunction::Architecture arch) {
  QFunction q(arch);
  std::mt19937_64 rng(seed);
  q.Initialize(&rng);
  for (nn::Dense& l : q.mutable_mlp().mutable_layers())
    l.bias = RandomVector(l.output_size(), &rng, 0.1);
  return q;
}

TEST(QFunction, DefaultArchitectureIsTwoReluLayersOf32) {
  const QFunction::Architecture arch;
  EXPECT_EQ(arch.hidden_sizes, (std::vector<int>{32, 32}));
  const QFunction q(arch);
  ASSERT_EQ(q.mlp().layers().size(), 3u);
  EXPECT_EQ(q.mlp().layers()[0].input_size(), arch.query_size + arch.embedding_size);
  EXPECT_EQ(q.mlp().layers()[2].output_size(), 1);
}

TEST(QFunction, BackwardMatchesFiniteDifferences) {
  const QFunction::Architecture arch{.query_size = 3, .embedding_size = 5, .hidden_sizes = {7, 6}};
  const QFunction q = MakeQ(1, arch);
  std::mt19937_64 rng(2);
  const Eigen::VectorXd u = RandomVector(3, &rng);
  const Eigen::VectorXd z = RandomVector(5, &rng);
  const double dq = -1.7;
  QFunction::Workspace ws;
  q.Evaluate(u, z, &ws);
  Eigen::VectorXd grad = Eigen::VectorXd::Zero(q.num_parameters());
  Eigen::VectorXd dz, du;
  q.Backward(ws, dq, grad, &dz, &du);
  auto of_params = [&](const Eigen::VectorXd& p) {
    QFunction qq = q;
    qq.SetParameters(p);
    QFunction::Workspace w;
    return dq * qq.Evaluate(u, z, &w);
  };
  EXPECT_TRUE(GradientsMatch(grad, NumericalGradient(of_params, q.GetParameters())));
  auto of_z = [&](const Eigen::VectorXd& zz) {
    QFunction::Workspace w;
    return dq * q.Evaluate(u, zz, &w);
  };
  EXPECT_TRUE(GradientsMatch(dz, NumericalGradient(of_z, z)));
  auto of_u = [&](const Eigen::VectorXd& uu) {
    QFunction::Workspace w;
    return dq * q.Evaluate(uu, z, &w);
  };
  EXPECT_TRUE(GradientsMatch(du, NumericalGradient(of_u, u)));
}

TEST(QFunction, FoldedReluNetworkEqualsQ) {
  for (std::uint64_t seed : {3u, 4u, 5u}) {
    const QFunction q = MakeQ(seed, QFunction::Architecture{});  // default 1 + 16 → 32 → 32 → 1
    std::mt19937_64 rng(seed + 10);
    const Eigen::VectorXd z = RandomVector(16, &rng);
    const ReluNetwork folded = q.FoldEmbedding(z);
    std::string why;
    ASSERT_TRUE(folded.IsValid(&why)) << why;
    ASSERT_EQ(folded.input_size(), 1);
    ASSERT_EQ(folded.num_hidden_layers(), 2);
    QFunction::Workspace ws;
    for (int i = 0; i < 50; ++i) {
      const Eigen::VectorXd u = RandomVector(1, &rng, 3.0);
      EXPECT_NEAR(folded.Evaluate(u), q.Evaluate(u, z, &ws), 1e-12);
    }
  }
  // Multi-dimensional U (aircraft-sized).
  const QFunction q = MakeQ(6, {.query_size = 8, .embedding_size = 24, .hidden_sizes = {40, 20}});
  std::mt19937_64 rng(7);
  const Eigen::VectorXd z = RandomVector(24, &rng);
  const ReluNetwork folded = q.FoldEmbedding(z);
  QFunction::Workspace ws;
  for (int i = 0; i < 20; ++i) {
    const Eigen::VectorXd u = RandomVector(8, &rng);
    EXPECT_NEAR(folded.Evaluate(u), q.Evaluate(u, z, &ws), 1e-12);
  }
}

TEST(QFunction, ArchitectureValidationNamesTheField) {
  std::string why;
  EXPECT_FALSE((QFunction::Architecture{.query_size = 0}).IsValid(&why));
  EXPECT_NE(why.find("query_size"), std::string::npos);
  EXPECT_FALSE((QFunction::Architecture{.hidden_sizes = {}}).IsValid(&why));
  EXPECT_NE(why.find("at least one"), std::string::npos);
  EXPECT_FALSE((QFunction::Architecture{.hidden_sizes = {32, -1}}).IsValid(&why));
  EXPECT_NE(why.find("hidden_sizes[1]"), std::string::npos);
}

}  // namespace
}  // namespace safetune::acquisition
