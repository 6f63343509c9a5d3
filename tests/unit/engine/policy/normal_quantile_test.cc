#include "engine/policy/normal_quantile.h"

#include <cmath>

#include <gtest/gtest.h>

namespace safetune::policy {
namespace {

TEST(NormalQuantileTest, KnownValues) {
  EXPECT_NEAR(StandardNormalQuantile(0.95), 1.6448536269514722, 1e-14);
  EXPECT_NEAR(StandardNormalQuantile(0.975), 1.959963984540054, 1e-14);
  EXPECT_NEAR(StandardNormalQuantile(0.5), 0.0, 1e-15);
  EXPECT_NEAR(StandardNormalQuantile(1e-10), -6.361340902404056, 1e-12);
  EXPECT_NEAR(StandardNormalCdf(1.0), 0.8413447460685429, 1e-15);
  EXPECT_TRUE(std::isinf(StandardNormalQuantile(0.0)));
  EXPECT_TRUE(std::isinf(StandardNormalQuantile(1.0)));
  EXPECT_TRUE(std::isnan(StandardNormalQuantile(1.5)));
}

TEST(NormalQuantileTest, InvertsTheCdfInBothTails) {
  for (double p : {1e-12, 1e-6, 0.001, 0.02, 0.0243, 0.0245, 0.2, 0.49, 0.51, 0.8, 0.99, 0.999999}) {
    const double x = StandardNormalQuantile(p);
    EXPECT_NEAR(StandardNormalCdf(x), p, 1e-10 * std::min(p, 1.0 - p) + 2e-16) << p;
    // 1 − p is exact only away from the far tail.
    if (p >= 1e-3 && p <= 1.0 - 1e-3) EXPECT_NEAR(StandardNormalQuantile(1.0 - p), -x, 1e-12) << p;
  }
}

}  // namespace
}  // namespace safetune::policy
