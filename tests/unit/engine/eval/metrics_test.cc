#include "engine/eval/metrics.h"

#include <cmath>
#include <set>

#include <gtest/gtest.h>

namespace safetune::eval {
namespace {

policy::GridModel Model(const std::vector<double>& mean) {
  policy::GridModel m;
  const int n = static_cast<int>(mean.size());
  m.grid = Eigen::VectorXd::LinSpaced(n, 0.0, 1.0 * (n - 1));
  m.mean = Eigen::Map<const Eigen::VectorXd>(mean.data(), n);
  m.std = Eigen::VectorXd::Constant(n, 0.1);
  m.objective_scale = m.grid;
  return m;
}

TEST(MetricsTest, EstimatedOptimumMaximizesTheObjectiveMeanOverEligiblePoints) {
  // objective = a·μ: 0, 0.5, 1.2, 0.6, 1.2
  const policy::GridModel m = Model({1.0, 0.5, 0.6, 0.2, 0.3});
  EXPECT_EQ(EstimatedOptimumIndex(m, {1, 1, 1, 1, 1}), 2);  // tie 2 vs 4: lowest index
  EXPECT_EQ(EstimatedOptimumIndex(m, {1, 1, 0, 1, 1}), 4);
  EXPECT_EQ(EstimatedOptimumIndex(m, {1, 0, 0, 0, 0}), 0);
  EXPECT_EQ(EstimatedOptimumIndex(m, {0, 0, 0, 0, 0}), -1);
}

TEST(MetricsTest, ModelSafeOptimumIgnoresTheStepLimit) {
  const policy::GridModel m = Model({0.5, 0.5, 0.5, 0.5, -0.5});
  policy::SafetyLimits l;
  l.max_step = 1.0;
  l.hard_max = 3.0;
  const policy::SafeSet safe = policy::ComputeSafeSet(m, l, {{0.0, 0.4}});
  EXPECT_EQ(safe.allowed.back(), 1);             // the step window ends at 1
  EXPECT_EQ(ModelSafeOptimumIndex(m, safe), 3);  // the estimate may lie beyond it, up to hard_max
}

TEST(MetricsTest, ErrorAndInformationGainConventions) {
  EXPECT_DOUBLE_EQ(NormalizedError(1.0, 3.0, 0.0, 4.0), 0.5);
  EXPECT_DOUBLE_EQ(NormalizedError(3.0, 1.0, 0.0, 4.0), 0.5);
  const double floor = 0.05 / 4.0;
  EXPECT_DOUBLE_EQ(InformationGain(0.5, 0.125, floor), 0.75);
  EXPECT_DOUBLE_EQ(InformationGain(0.5, 0.0, floor), 1.0);
  EXPECT_DOUBLE_EQ(InformationGain(0.5, 0.75, floor), -0.5);  // worse than the seeds
  // e_0 = 0: staying exact scores 0; drifting k grid steps scores -k.
  EXPECT_DOUBLE_EQ(InformationGain(0.0, 0.0, floor), 0.0);
  EXPECT_DOUBLE_EQ(InformationGain(0.0, 2 * floor, floor), -2.0);
  // Below the floor the floor is the denominator.
  EXPECT_DOUBLE_EQ(InformationGain(floor / 2, 0.0, floor), 0.5);
}

TEST(MetricsTest, MedianAndInterval) {
  EXPECT_TRUE(std::isnan(Median({})));
  EXPECT_DOUBLE_EQ(Median({3.0, 1.0, 2.0}), 2.0);
  EXPECT_DOUBLE_EQ(Median({4.0, 1.0, 3.0, 2.0}), 2.5);
  const MeanInterval one = MeanWithInterval95({2.0});
  EXPECT_EQ(one.lo, 2.0);
  EXPECT_EQ(one.hi, 2.0);
  const MeanInterval m = MeanWithInterval95({1.0, 2.0, 3.0, 4.0, 5.0});
  EXPECT_DOUBLE_EQ(m.mean, 3.0);
  const double half = 2.776 * std::sqrt(2.5) / std::sqrt(5.0);
  EXPECT_NEAR(m.hi - m.mean, half, 1e-9);
  EXPECT_NEAR(m.mean - m.lo, half, 1e-9);
  std::vector<double> many(200);
  for (int i = 0; i < 200; ++i) many[i] = i % 2;
  const MeanInterval big = MeanWithInterval95(many);
  EXPECT_NEAR(big.hi - big.mean, 1.972 * std::sqrt(0.25 * 200 / 199.0) / std::sqrt(200.0), 2e-4);
  EXPECT_TRUE(std::isnan(MeanWithInterval95({}).mean));
}

TEST(MetricsTest, DerivedSeedsAreDeterministicAndDistinct) {
  std::set<std::uint64_t> seen;
  for (std::uint64_t base : {0ULL, 1ULL, 12345ULL}) {
    for (std::uint64_t stream = 0; stream < 100; ++stream) {
      EXPECT_EQ(DeriveSeed(base, stream), DeriveSeed(base, stream));
      seen.insert(DeriveSeed(base, stream));
    }
  }
  EXPECT_EQ(seen.size(), 300u);
}

}  // namespace
}  // namespace safetune::eval
