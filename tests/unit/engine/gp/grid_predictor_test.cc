#include "engine/gp/grid_predictor.h"

#include <gtest/gtest.h>

#include "tests/unit/engine/gp/test_util.h"

namespace safetune::gp {
namespace {

void ExpectClose(const Posterior& a, const Posterior& b, double tol) {
  ASSERT_EQ(a.mean.size(), b.mean.size());
  EXPECT_LT((a.mean - b.mean).cwiseAbs().maxCoeff(), tol);
  EXPECT_LT((a.latent_variance - b.latent_variance).cwiseAbs().maxCoeff(), tol);
  EXPECT_LT((a.predictive_variance - b.predictive_variance).cwiseAbs().maxCoeff(), tol);
}

TEST(GridPredictor, TracksAppendsAndRefactorsLikePredict) {
  for (Scaling s : {Scaling::kNone, Scaling::kStandardize}) {
    GaussianProcess::Options o = AdmetsGpOptions();
    o.output_scaling = s;
    o.input_scaling = s;
    GaussianProcess gp(o);
    const Eigen::MatrixXd grid = Eigen::VectorXd::LinSpaced(81, 0.0, 4.0);
    GridPredictor predictor(grid);
    ExpectClose(predictor.Update(gp), gp.Predict(grid), 1e-15);  // prior, no data
    const Eigen::MatrixXd x = testing::UniformInputs(30, 1, 0.0, 4.0, 41);
    const Eigen::VectorXd y = testing::DrawFromGp(
        KernelType::kSquaredExponential, testing::MakeHyper(0.157, 1.8, 0.325, 0.33), x, 42);
    ASSERT_TRUE(gp.SetData(x.topRows(3), y.head(3)).IsUsable());
    ExpectClose(predictor.Update(gp), gp.Predict(grid), 1e-12);
    for (int i = 3; i < 30; ++i) {
      ASSERT_TRUE(gp.AddObservation(x.row(i).transpose(), y[i]).IsUsable());
      if (i % 5 == 0) {
        ASSERT_TRUE(gp.Fit(FitOptions{}).IsUsable());  // forces a recompute
      }
      ExpectClose(predictor.Update(gp), gp.Predict(grid), 1e-12);
    }
    // A different GP object (a copy) is recognized and recomputed.
    GaussianProcess copy = gp;
    ASSERT_TRUE(copy.AddObservation(Eigen::VectorXd::Constant(1, 2.0), -0.5).IsUsable());
    ExpectClose(predictor.Update(copy), copy.Predict(grid), 1e-12);
    ExpectClose(predictor.Update(gp), gp.Predict(grid), 1e-12);
  }
}

// Another GP assigned into the same object (same address, possibly the same revision count) with
// different data must not be extended from the stale cache.
TEST(GridPredictor, DetectsADifferentGpAtTheSameAddress) {
  const Eigen::MatrixXd grid = Eigen::VectorXd::LinSpaced(41, 0.0, 4.0);
  const Eigen::MatrixXd x = testing::UniformInputs(6, 1, 0.0, 4.0, 51);
  const Eigen::VectorXd y = Eigen::VectorXd::LinSpaced(6, 0.5, -0.5);
  GaussianProcess a(AdmetsGpOptions());
  ASSERT_TRUE(a.SetData(x.topRows(3), y.head(3)).IsUsable());
  GaussianProcess b(AdmetsGpOptions());
  ASSERT_TRUE(b.SetData(x.topRows(3), -y.head(3)).IsUsable());
  ASSERT_TRUE(b.AddObservation(x.row(3).transpose(), 0.9).IsUsable());
  GridPredictor predictor(grid);
  predictor.Update(a);
  a = b;  // same address, same revision count, one more point
  ExpectClose(predictor.Update(a), a.Predict(grid), 1e-12);
}

}  // namespace
}  // namespace safetune::gp
