#include <cmath>

#include <gtest/gtest.h>

#include "engine/gp/gaussian_process.h"
#include "tests/unit/engine/gp/test_util.h"

namespace safetune::gp {
namespace {

using testing::MakeHyper;

double LogPosteriorAt(GaussianProcess gp, const Eigen::VectorXd& theta) {
  const Hyperparameters h = Hyperparameters::FromLogVector(theta, gp.input_dim());
  EXPECT_TRUE(gp.SetHyperparameters(h).IsUsable());
  return gp.LogMarginalLikelihood() + gp.options().prior.LogDensity(theta, nullptr);
}

// Maximum likelihood (flat priors) recovers the generating hyperparameters, n = 200 on [0, 10].
// Tolerances on the log scale: ℓ within 0.4 (×/÷ 1.5), σ_f within 0.45, σ_n within 0.15, the mean
// within 0.6 output units. (Measured over seeds 1–8: |Δ log ℓ| ≤ 0.34 for Matérn, where ℓ and σ_f
// trade off, ≤ 0.14 for SE; |Δ log σ_n| ≤ 0.08.) The optimizer itself is checked exactly: the
// fitted likelihood is never below the likelihood of the generating hyperparameters.
TEST(GpFit, MaximumLikelihoodRecoversKnownHyperparameters) {
  const Hyperparameters truth = MakeHyper(0.5, 0.8, 1.0, 0.2);
  for (KernelType t : {KernelType::kSquaredExponential, KernelType::kMatern52}) {
    for (std::uint64_t seed : {1u, 2u, 3u, 4u}) {
      const Eigen::MatrixXd x = testing::UniformInputs(200, 1, 0.0, 10.0, seed);
      const Eigen::VectorXd y = testing::DrawFromGp(t, truth, x, 100 + seed);
      GaussianProcess::Options o;
      o.kernel = t;
      o.output_scaling = Scaling::kStandardize;
      GaussianProcess gp(o);
      ASSERT_TRUE(gp.SetData(x, y).IsUsable());
      FitOptions fo;
      fo.num_starts = 3;
      fo.seed = seed;
      const FitSummary fit = gp.Fit(fo);
      ASSERT_EQ(fit.status, FitStatus::kConverged) << fit.BriefReport();
      const Hyperparameters& h = gp.hyperparameters();
      SCOPED_TRACE(std::string(ToString(t)) + " seed " + std::to_string(seed));
      EXPECT_NEAR(std::log(h.length_scales[0]), std::log(0.8), 0.4);
      EXPECT_NEAR(std::log(h.signal_std), std::log(1.0), 0.45);
      EXPECT_NEAR(std::log(h.noise_std), std::log(0.2), 0.15);
      EXPECT_NEAR(h.mean, 0.5, 0.6);
      const double fitted = gp.LogMarginalLikelihood();
      ASSERT_TRUE(gp.SetHyperparameters(truth).IsUsable());
      EXPECT_GE(fitted, gp.LogMarginalLikelihood() - 1e-9);
    }
  }
}

// 2-D ARD: the two length scales are told apart.
TEST(GpFit, RecoversArdLengthScales) {
  Hyperparameters truth = MakeHyper(0.0, 1.0, 1.0, 0.1, 2);
  truth.length_scales << 0.5, 3.0;
  for (std::uint64_t seed : {7u, 8u}) {
    const Eigen::MatrixXd x = testing::UniformInputs(250, 2, 0.0, 6.0, seed);
    const Eigen::VectorXd y = testing::DrawFromGp(KernelType::kSquaredExponential, truth, x, seed);
    GaussianProcess::Options o;
    o.input_dim = 2;
    o.input_scaling = Scaling::kStandardize;
    o.output_scaling = Scaling::kStandardize;
    GaussianProcess gp(o);
    ASSERT_TRUE(gp.SetData(x, y).IsUsable());
    FitOptions fo;
    fo.num_starts = 3;
    fo.seed = seed;
    const FitSummary fit = gp.Fit(fo);
    ASSERT_TRUE(fit.IsUsable()) << fit.BriefReport();
    const Eigen::VectorXd& ls = gp.hyperparameters().length_scales;
    EXPECT_NEAR(std::log(ls[0]), std::log(0.5), 0.3) << seed;
    EXPECT_NEAR(std::log(ls[1]), std::log(3.0), 0.4) << seed;
    EXPECT_NEAR(std::log(gp.hyperparameters().noise_std), std::log(0.1), 0.3) << seed;
  }
}

// MAP under the SAFE-OPT priors on data drawn at the prior means stays near them, and the result
// is a local maximum of the raw-unit log posterior for every scaling choice (which checks the
// prior and the chain rule through the scaling), and the scalings agree with each other.
TEST(GpFit, SafeOptMapIsALocalMaximumAndScalingInvariant) {
  const Hyperparameters truth = MakeHyper(0.157, 1.8, 0.325, 0.33);
  const Eigen::MatrixXd x = testing::UniformInputs(30, 1, 0.0, 4.0, 21);
  const Eigen::VectorXd y = testing::DrawFromGp(KernelType::kSquaredExponential, truth, x, 22);
  Eigen::VectorXd reference;
  for (Scaling s : {Scaling::kNone, Scaling::kStandardize}) {
    GaussianProcess::Options o = AdmetsGpOptions();
    o.input_scaling = s;
    o.output_scaling = s;
    GaussianProcess gp(o);
    ASSERT_TRUE(gp.SetData(x, y).IsUsable());
    FitOptions fo;
    fo.gradient_tolerance = 1e-9;
    const FitSummary fit = gp.Fit(fo);
    ASSERT_EQ(fit.status, FitStatus::kConverged) << fit.BriefReport();
    const Eigen::VectorXd theta = gp.hyperparameters().ToLogVector();
    EXPECT_NEAR(fit.log_posterior, LogPosteriorAt(gp, theta), 1e-9);
    EXPECT_NEAR(fit.log_marginal_likelihood, gp.LogMarginalLikelihood(), 1e-12);
    const double best = LogPosteriorAt(gp, theta);
    for (int i = 0; i < theta.size(); ++i) {
      for (double step : {-1e-3, 1e-3}) {
        Eigen::VectorXd moved = theta;
        moved[i] += step;
        EXPECT_LE(LogPosteriorAt(gp, moved), best + 1e-9) << ToString(s) << " parameter " << i;
      }
    }
    EXPECT_NEAR(theta[1], 0.585, 0.3);
    if (reference.size() == 0) {
      reference = theta;
    } else {
      EXPECT_LT((theta - reference).cwiseAbs().maxCoeff(), 1e-4);
    }
  }
}

TEST(GpFit, MultiStartIsDeterministicAndNoWorseThanOneStart) {
  const Eigen::MatrixXd x = testing::UniformInputs(40, 1, 0.0, 5.0, 31);
  const Eigen::VectorXd y =
      testing::DrawFromGp(KernelType::kMatern32, MakeHyper(0, 0.6, 1.0, 0.3), x, 32);
  GaussianProcess::Options o;
  o.kernel = KernelType::kMatern32;
  GaussianProcess one(o), many_a(o), many_b(o);
  for (GaussianProcess* gp : {&one, &many_a, &many_b}) ASSERT_TRUE(gp->SetData(x, y).IsUsable());
  FitOptions fo;
  const FitSummary s1 = one.Fit(fo);
  fo.num_starts = 4;
  fo.seed = 77;
  const FitSummary sa = many_a.Fit(fo);
  const FitSummary sb = many_b.Fit(fo);
  ASSERT_TRUE(s1.IsUsable() && sa.IsUsable() && sb.IsUsable());
  EXPECT_EQ(sa.starts_used, 4);
  EXPECT_EQ(many_a.hyperparameters().ToLogVector(), many_b.hyperparameters().ToLogVector());
  EXPECT_GE(sa.log_posterior, s1.log_posterior - 1e-9);
}

TEST(GpFit, StatusesAndSummaries) {
  GaussianProcess gp(AdmetsGpOptions());
  ASSERT_TRUE(gp.SetData(Eigen::VectorXd::LinSpaced(12, 0.0, 3.0),
                         Eigen::VectorXd::LinSpaced(12, 0.5, -0.3))
                  .IsUsable());
  const Hyperparameters before = gp.hyperparameters();
  FitOptions bad;
  bad.num_starts = 0;
  FitSummary s = gp.Fit(bad);
  EXPECT_EQ(s.status, FitStatus::kInvalidOptions);
  EXPECT_NE(s.message.find("num_starts"), std::string::npos);
  EXPECT_FALSE(s.IsUsable());
  EXPECT_EQ(gp.hyperparameters().ToLogVector(), before.ToLogVector());

  FitOptions short_run;
  short_run.max_iterations = 1;
  short_run.gradient_tolerance = 0.0;
  short_run.function_tolerance = 0.0;
  short_run.parameter_tolerance = 0.0;
  s = gp.Fit(short_run);
  EXPECT_EQ(s.status, FitStatus::kMaxIterations) << s.BriefReport();
  EXPECT_TRUE(s.IsUsable());

  s = gp.Fit(FitOptions{});
  EXPECT_EQ(s.status, FitStatus::kConverged) << s.BriefReport();
  EXPECT_EQ(s.starts_used, 1);
  EXPECT_NE(s.BriefReport().find("converged"), std::string::npos);
  for (FitStatus st : {FitStatus::kConverged, FitStatus::kMaxIterations, FitStatus::kFailed,
                       FitStatus::kInvalidOptions}) {
    EXPECT_EQ(FitStatusFromString(ToString(st)), st);
  }
}

TEST(GpFit, NoDataGivesThePriorMode) {
  GaussianProcess gp(AdmetsGpOptions());
  const FitSummary s = gp.Fit(FitOptions{.num_starts = 2});
  ASSERT_TRUE(s.IsUsable()) << s.BriefReport();
  EXPECT_NEAR(gp.hyperparameters().mean, 0.157, 1e-6);
  EXPECT_NEAR(std::log(gp.hyperparameters().noise_std), -1.109, 1e-6);
}

}  // namespace
}  // namespace safetune::gp
