#include <gtest/gtest.h>

#include "engine/gp/gaussian_process.h"
#include "tests/unit/engine/gp/test_util.h"

namespace safetune::gp {
namespace {

void ExpectBitIdentical(const Posterior& a, const Posterior& b) {
  ASSERT_EQ(a.mean.size(), b.mean.size());
  for (Eigen::Index i = 0; i < a.mean.size(); ++i) {
    EXPECT_EQ(a.mean[i], b.mean[i]) << i;
    EXPECT_EQ(a.latent_variance[i], b.latent_variance[i]) << i;
    EXPECT_EQ(a.predictive_variance[i], b.predictive_variance[i]) << i;
  }
}

GaussianProcess RoundTrip(const GaussianProcess& gp) {
  const std::string text = gp.ToJson().dump();
  std::string why;
  std::optional<GaussianProcess> back =
      GaussianProcess::FromJson(nlohmann::json::parse(text), &why);
  EXPECT_TRUE(back) << why;
  return back ? *back : gp;
}

// A restarted server must reproduce the posterior bit for bit, including after rank-one updates
// (the factor is rebuilt by replaying them) and with scaling.
TEST(GpJson, RoundTripReproducesPosteriorBitExactly) {
  for (KernelType t :
       {KernelType::kSquaredExponential, KernelType::kMatern32, KernelType::kMatern52}) {
    for (Scaling s : {Scaling::kNone, Scaling::kStandardize}) {
      GaussianProcess::Options o = AdmetsGpOptions();
      o.kernel = t;
      o.input_scaling = s;
      o.output_scaling = s;
      GaussianProcess gp(o);
      const Eigen::MatrixXd grid = Eigen::VectorXd::LinSpaced(81, 0.0, 4.0);
      ExpectBitIdentical(RoundTrip(gp).Predict(grid), gp.Predict(grid));
      const Eigen::MatrixXd x = testing::UniformInputs(25, 1, 0.0, 4.0, 61);
      const Eigen::VectorXd y =
          testing::DrawFromGp(t, testing::MakeHyper(0.157, 1.8, 0.325, 0.33), x, 62);
      ASSERT_TRUE(gp.SetData(x.topRows(20), y.head(20)).IsUsable());
      ASSERT_TRUE(gp.Fit(FitOptions{}).IsUsable());
      for (int i = 20; i < 25; ++i) ASSERT_TRUE(gp.AddObservation(x.row(i), y[i]).IsUsable());
      GaussianProcess back = RoundTrip(gp);
      ExpectBitIdentical(back.Predict(grid), gp.Predict(grid));
      EXPECT_EQ(back.LogMarginalLikelihood(), gp.LogMarginalLikelihood());
      EXPECT_EQ(back.ToJson().dump(), gp.ToJson().dump());
      // The restored object keeps evolving identically.
      ASSERT_TRUE(back.AddObservation(Eigen::VectorXd::Constant(1, 1.1), 0.3).IsUsable());
      ASSERT_TRUE(gp.AddObservation(Eigen::VectorXd::Constant(1, 1.1), 0.3).IsUsable());
      ExpectBitIdentical(back.Predict(grid), gp.Predict(grid));
    }
  }
}

TEST(GpJson, RejectsMalformedState) {
  GaussianProcess gp(AdmetsGpOptions());
  ASSERT_TRUE(gp.SetData(Eigen::VectorXd::LinSpaced(3, 0.0, 1.0), Eigen::Vector3d(0.1, 0.2, 0.3))
                  .IsUsable());
  const nlohmann::json good = gp.ToJson();
  std::string why;
  ASSERT_TRUE(GaussianProcess::FromJson(good, &why)) << why;

  nlohmann::json j = good;
  j["version"] = 99;
  EXPECT_FALSE(GaussianProcess::FromJson(j, &why));
  EXPECT_NE(why.find("version"), std::string::npos);
  j = good;
  j["theta"] = nlohmann::json::array({1.0, 2.0});
  EXPECT_FALSE(GaussianProcess::FromJson(j, &why));
  EXPECT_NE(why.find("theta"), std::string::npos);
  j = good;
  j["y"][1] = nullptr;  // what a NaN would have become
  EXPECT_FALSE(GaussianProcess::FromJson(j, &why));
  j = good;
  j["options"]["kernel"] = "rbf";
  EXPECT_FALSE(GaussianProcess::FromJson(j, &why));
  EXPECT_NE(why.find("kernel"), std::string::npos);
  j = good;
  j["factored_prefix"] = 7;
  EXPECT_FALSE(GaussianProcess::FromJson(j, &why));
  j = good;
  j.erase("scaling");
  EXPECT_FALSE(GaussianProcess::FromJson(j, &why));
  EXPECT_FALSE(GaussianProcess::FromJson(nlohmann::json::array(), &why));
}

TEST(GpJson, HyperparametersAndPriorRoundTrip) {
  const HyperPrior p = SafeOptAdmetsPrior();
  std::string why;
  std::optional<HyperPrior> back =
      HyperPriorFromJson(nlohmann::json::parse(ToJson(p).dump()), &why);
  ASSERT_TRUE(back) << why;
  EXPECT_EQ(back->log_signal_std->mean, p.log_signal_std->mean);
  EXPECT_EQ(back->log_noise_std->variance, p.log_noise_std->variance);
  HyperPrior partial;
  partial.mean = GaussianPrior{1.0, 2.0};
  back = HyperPriorFromJson(ToJson(partial), &why);
  ASSERT_TRUE(back) << why;
  EXPECT_FALSE(back->log_length_scale);
}

}  // namespace
}  // namespace safetune::gp
