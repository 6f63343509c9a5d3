// The engine's shared helpers (engine/common): Fail, Seconds, MeanAndStd.
#include <chrono>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "engine/common/fail.h"
#include "engine/common/mean_and_std.h"
#include "engine/common/seconds.h"

namespace safetune {
namespace {

TEST(Fail, SetsWhyAndReturnsFalse) {
  std::string why = "old";
  EXPECT_FALSE(Fail(&why, "weights: missing"));
  EXPECT_EQ(why, "weights: missing");
}

TEST(Fail, AcceptsANullWhy) { EXPECT_FALSE(Fail(nullptr, "ignored")); }

TEST(Seconds, CountsFromAPastStart) {
  const auto start = std::chrono::steady_clock::now() - std::chrono::milliseconds(1500);
  const double s = Seconds(start);
  EXPECT_GE(s, 1.5);
  EXPECT_LT(s, 1.5 + 3600.0);  // the clock's unit is seconds, not milliseconds
}

TEST(MeanAndStd, ElementWiseWithTheSampleDenominator) {
  Eigen::MatrixXd a(1, 2), b(1, 2), c(1, 2);
  a << 1.0, 10.0;
  b << 2.0, 10.0;
  c << 3.0, 10.0;
  Eigen::MatrixXd mean, sd;
  MeanAndStd({a, b, c}, &mean, &sd);
  EXPECT_DOUBLE_EQ(mean(0, 0), 2.0);
  EXPECT_DOUBLE_EQ(mean(0, 1), 10.0);
  EXPECT_DOUBLE_EQ(sd(0, 0), 1.0);  // sqrt(((1-2)^2 + 0 + (3-2)^2) / (3 - 1))
  EXPECT_DOUBLE_EQ(sd(0, 1), 0.0);
}

TEST(MeanAndStd, OneItemHasZeroSpread) {
  Eigen::MatrixXd a(2, 1);
  a << -4.0, 7.5;
  Eigen::MatrixXd mean, sd;
  MeanAndStd({a}, &mean, &sd);
  EXPECT_EQ(mean, a);
  EXPECT_EQ(sd, Eigen::MatrixXd::Zero(2, 1));
}

}  // namespace
}  // namespace safetune
