#include "engine/safety/normal.h"

#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>
#include <boost/math/distributions/normal.hpp>

namespace safetune {
namespace {

TEST(NormalCdf, KnownValues) {
  EXPECT_NEAR(NormalCdf(0.0), 0.5, 1e-16);
  EXPECT_NEAR(NormalCdf(1.0), 0.8413447460685429, 1e-15);
  EXPECT_NEAR(NormalCdf(-1.959963984540054), 0.025, 1e-15);
  EXPECT_NEAR(NormalCdf(3.0), 0.9986501019683699, 1e-15);
  // Lower tail keeps relative precision. Reference values from Python's statistics.NormalDist
  // (Wichura AS241) and Boost.Math.
  EXPECT_NEAR(NormalCdf(-10.0) / 7.619853024160527e-24, 1.0, 1e-12);
  EXPECT_EQ(NormalCdf(-std::numeric_limits<double>::infinity()), 0.0);
  EXPECT_EQ(NormalCdf(std::numeric_limits<double>::infinity()), 1.0);
}

TEST(NormalQuantile, KnownValues) {
  EXPECT_NEAR(NormalQuantile(0.5), 0.0, 1e-15);
  EXPECT_NEAR(NormalQuantile(0.975), 1.959963984540054, 1e-13);
  EXPECT_NEAR(NormalQuantile(0.95), 1.6448536269514722, 1e-13);
  EXPECT_NEAR(NormalQuantile(0.99), 2.3263478740408408, 1e-13);
  EXPECT_NEAR(NormalQuantile(0.999), 3.090232306167813, 1e-13);
  EXPECT_NEAR(NormalQuantile(0.505), 0.012533469508069276, 1e-14);
  EXPECT_NEAR(NormalQuantile(1e-10), -6.361340902404056, 1e-12);
  EXPECT_NEAR(NormalQuantile(0.02425), -1.9729610513118845, 1e-13);  // Acklam's breakpoint
  EXPECT_EQ(NormalQuantile(0.0), -std::numeric_limits<double>::infinity());
  EXPECT_EQ(NormalQuantile(1.0), std::numeric_limits<double>::infinity());
  EXPECT_TRUE(std::isnan(NormalQuantile(-0.1)));
  EXPECT_TRUE(std::isnan(NormalQuantile(1.1)));
  EXPECT_TRUE(std::isnan(NormalQuantile(std::nan(""))));
}

TEST(NormalQuantile, MatchesBoostAcrossTheRange) {
  const boost::math::normal_distribution<double> n01;
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> e(-300.0, -0.3010);  // log10 p in (1e-300, 0.5)
  for (int i = 0; i < 2000; ++i) {
    const double p = std::pow(10.0, e(rng));
    const double want = boost::math::quantile(n01, p);
    EXPECT_NEAR(NormalQuantile(p), want, 1e-13 * std::abs(want) + 1e-15) << p;
    if (p > 1e-15) {  // 1 − p rounds to 1 below that
      EXPECT_NEAR(NormalQuantile(1.0 - p), boost::math::quantile(n01, 1.0 - p),
                  1e-12 * std::abs(want) + 1e-13)
          << 1.0 - p;
    }
  }
}

TEST(NormalQuantile, InvertsTheCdf) {
  for (double p = 1e-6; p < 1.0; p += 0.001317) {
    EXPECT_NEAR(NormalCdf(NormalQuantile(p)), p, 1e-15 + 1e-14 * p) << p;
  }
}

TEST(NormalCdf, MatchesBoost) {
  const boost::math::normal_distribution<double> n01;
  for (double x = -30.0; x <= 8.0; x += 0.0731) {
    const double want = boost::math::cdf(n01, x);
    EXPECT_NEAR(NormalCdf(x), want, 1e-14 * want + 1e-300) << x;
  }
}

}  // namespace
}  // namespace safetune
