#include "engine/gp/safe_cholesky.h"

#include <gtest/gtest.h>

namespace safetune::gp {
namespace {

TEST(SafeCholesky, PositiveDefiniteNeedsNoJitter) {
  Eigen::Matrix3d a;
  a << 4, 1, 0.5,  //
      1, 3, 0.2,   //
      0.5, 0.2, 2;
  Eigen::MatrixXd l(3, 3);
  const CholeskyResult r = SafeCholesky(a, JitterOptions{}, l);
  ASSERT_TRUE(r.ok);
  EXPECT_EQ(r.jitter, 0.0);
  EXPECT_EQ(r.attempts, 1);
  const Eigen::MatrixXd lower = l.triangularView<Eigen::Lower>();
  EXPECT_LT((lower * lower.transpose() - a).cwiseAbs().maxCoeff(), 1e-14);
}

TEST(SafeCholesky, SingularMatrixGetsReportedJitter) {
  // Rank one: duplicate inputs without noise.
  Eigen::MatrixXd a = Eigen::MatrixXd::Ones(4, 4);
  Eigen::MatrixXd l(4, 4);
  const CholeskyResult r = SafeCholesky(a, JitterOptions{}, l);
  ASSERT_TRUE(r.ok);
  EXPECT_GT(r.jitter, 0.0);
  EXPECT_LE(r.jitter, 1e-4);
  const Eigen::MatrixXd lower = l.triangularView<Eigen::Lower>();
  const Eigen::MatrixXd expected = a + r.jitter * Eigen::MatrixXd::Identity(4, 4);
  EXPECT_LT((lower * lower.transpose() - expected).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(SafeCholesky, IndefiniteMatrixFailsAfterTheLadder) {
  Eigen::Matrix2d a;
  a << 1, 2,  //
      2, 1;   // eigenvalues 3 and −1
  Eigen::MatrixXd l(2, 2);
  const JitterOptions options;
  const CholeskyResult r = SafeCholesky(a, options, l);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.attempts, 1 + 7);  // 0, then 1e-10 … 1e-4
}

TEST(SafeCholesky, NonFiniteInputFails) {
  Eigen::Matrix2d a;
  a << 1, 0, 0, std::numeric_limits<double>::quiet_NaN();
  Eigen::MatrixXd l(2, 2);
  EXPECT_FALSE(SafeCholesky(a, JitterOptions{}, l).ok);
}

TEST(SafeCholesky, OptionsValidation) {
  std::string why;
  EXPECT_TRUE(JitterOptions{}.IsValid(&why));
  JitterOptions bad;
  bad.growth = 1.0;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("growth"), std::string::npos);
  bad = JitterOptions{};
  bad.last_relative = 1e-12;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("last_relative"), std::string::npos);
}

}  // namespace
}  // namespace safetune::gp
