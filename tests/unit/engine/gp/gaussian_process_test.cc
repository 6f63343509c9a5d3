#include "engine/gp/gaussian_process.h"

#include <cmath>

#include <Eigen/LU>

#include <gtest/gtest.h>

#include "tests/unit/engine/gp/test_util.h"

namespace safetune::gp {
namespace {

using testing::MakeHyper;

constexpr KernelType kAllKernels[] = {KernelType::kSquaredExponential, KernelType::kMatern32,
                                      KernelType::kMatern52};

GaussianProcess MakeGp(KernelType kernel, const Hyperparameters& h, int d = 1) {
  GaussianProcess::Options options;
  options.kernel = kernel;
  options.input_dim = d;
  options.initial = h;
  return GaussianProcess(options);
}

Eigen::MatrixXd Column(std::initializer_list<double> values) {
  Eigen::MatrixXd x(static_cast<Eigen::Index>(values.size()), 1);
  Eigen::Index i = 0;
  for (double v : values) x(i++, 0) = v;
  return x;
}

TEST(GaussianProcess, NoDataGivesThePrior) {
  GaussianProcess gp = MakeGp(KernelType::kMatern32, MakeHyper(0.3, 1.0, 0.5, 0.2));
  const Posterior p = gp.Predict(Column({-1.0, 4.0}));
  EXPECT_DOUBLE_EQ(p.mean[0], 0.3);
  EXPECT_DOUBLE_EQ(p.latent_variance[1], 0.25);
  EXPECT_DOUBLE_EQ(p.predictive_variance[1], 0.25 + 0.04);
}

TEST(GaussianProcess, OnePointMatchesClosedForm) {
  const double m = 0.157, ell = 1.8, sf = 0.325, sn = 0.33;
  GaussianProcess gp = MakeGp(KernelType::kSquaredExponential, MakeHyper(m, ell, sf, sn));
  ASSERT_TRUE(gp.SetData(Column({1.0}), Eigen::VectorXd::Constant(1, 0.6)).IsUsable());
  const Posterior p = gp.Predict(Column({1.0, 2.5}));
  for (int i = 0; i < 2; ++i) {
    const double xs = i == 0 ? 1.0 : 2.5;
    const double ks = sf * sf * std::exp(-0.5 * (xs - 1.0) * (xs - 1.0) / (ell * ell));
    const double denom = sf * sf + sn * sn;
    EXPECT_NEAR(p.mean[i], m + ks / denom * (0.6 - m), 1e-14);
    EXPECT_NEAR(p.latent_variance[i], sf * sf - ks * ks / denom, 1e-14);
    EXPECT_NEAR(p.predictive_variance[i], sf * sf - ks * ks / denom + sn * sn, 1e-14);
  }
}

TEST(GaussianProcess, TwoPointsMatchExplicitInverse) {
  const Hyperparameters h = MakeHyper(-0.1, 0.7, 1.1, 0.2);
  for (KernelType t : kAllKernels) {
    GaussianProcess gp = MakeGp(t, h);
    const Eigen::MatrixXd x = Column({0.0, 0.9});
    Eigen::VectorXd y(2);
    y << 0.4, 1.0;
    ASSERT_TRUE(gp.SetData(x, y).IsUsable());
    const Eigen::MatrixXd xs = Column({0.45, 2.0});
    const Posterior p = gp.Predict(xs);
    Eigen::Matrix2d k = testing::KernelMatrix(t, h, x, x);
    k.diagonal().array() += 0.04;
    const Eigen::Matrix2d kinv = k.inverse();
    const Eigen::MatrixXd ks = testing::KernelMatrix(t, h, xs, x);
    for (int i = 0; i < 2; ++i) {
      const Eigen::RowVector2d kr = ks.row(i);
      const double mean = -0.1 + kr * kinv * (y.array() + 0.1).matrix();
      const double var = 1.21 - kr * kinv * kr.transpose();
      EXPECT_NEAR(p.mean[i], mean, 1e-13) << ToString(t);
      EXPECT_NEAR(p.latent_variance[i], var, 1e-13) << ToString(t);
    }
  }
}

TEST(GaussianProcess, RankOneUpdateEqualsFullRefit) {
  for (KernelType t : kAllKernels) {
    for (int d : {1, 2}) {
      const Hyperparameters h = MakeHyper(0.2, 0.9, 0.8, 0.15, d);
      const Eigen::MatrixXd x = testing::UniformInputs(30, d, 0.0, 5.0, 3 + d);
      const Eigen::VectorXd y = testing::DrawFromGp(t, h, x, 17);
      GaussianProcess incremental = MakeGp(t, h, d);
      ASSERT_TRUE(incremental.SetData(x.topRows(5), y.head(5)).IsUsable());
      for (int i = 5; i < 30; ++i) {
        const ConditionSummary s = incremental.AddObservation(x.row(i).transpose(), y[i]);
        ASSERT_TRUE(s.IsUsable()) << s.BriefReport();
        EXPECT_TRUE(s.rank_one_update);
      }
      GaussianProcess full = MakeGp(t, h, d);
      ASSERT_TRUE(full.SetData(x, y).IsUsable());
      const Eigen::MatrixXd xs = testing::UniformInputs(81, d, -1.0, 6.0, 99);
      const Posterior a = incremental.Predict(xs);
      const Posterior b = full.Predict(xs);
      EXPECT_LT((a.mean - b.mean).cwiseAbs().maxCoeff(), 1e-10);
      EXPECT_LT((a.latent_variance - b.latent_variance).cwiseAbs().maxCoeff(), 1e-10);
      EXPECT_LT((a.predictive_variance - b.predictive_variance).cwiseAbs().maxCoeff(), 1e-10);
      EXPECT_NEAR(incremental.LogMarginalLikelihood(), full.LogMarginalLikelihood(), 1e-10);
    }
  }
}

TEST(GaussianProcess, AddObservationFromEmpty) {
  const Hyperparameters h = MakeHyper(0.0, 1.0, 1.0, 0.1);
  GaussianProcess gp = MakeGp(KernelType::kSquaredExponential, h);
  ASSERT_TRUE(gp.AddObservation(Eigen::VectorXd::Constant(1, 0.5), 1.0).IsUsable());
  GaussianProcess full = MakeGp(KernelType::kSquaredExponential, h);
  ASSERT_TRUE(full.SetData(Column({0.5}), Eigen::VectorXd::Constant(1, 1.0)).IsUsable());
  EXPECT_NEAR(gp.Predict(Column({0.7})).mean[0], full.Predict(Column({0.7})).mean[0], 1e-15);
  // Growing past the initial capacity keeps the factor intact.
  for (int i = 0; i < 40; ++i) {
    ASSERT_TRUE(gp.AddObservation(Eigen::VectorXd::Constant(1, 0.1 * i), std::sin(i)).IsUsable());
  }
  EXPECT_EQ(gp.num_observations(), 41);
  full = MakeGp(KernelType::kSquaredExponential, h);
  ASSERT_TRUE(full.SetData(gp.inputs(), gp.outputs()).IsUsable());
  EXPECT_NEAR(gp.Predict(Column({2.05})).mean[0], full.Predict(Column({2.05})).mean[0], 1e-10);
}

TEST(GaussianProcess, InvalidInputsLeaveStateUnchanged) {
  GaussianProcess gp = MakeGp(KernelType::kSquaredExponential, MakeHyper(0, 1, 1, 0.1));
  ASSERT_TRUE(gp.SetData(Column({0.0, 1.0}), Eigen::Vector2d(1.0, 2.0)).IsUsable());
  ConditionSummary s = gp.SetData(Eigen::MatrixXd::Zero(3, 2), Eigen::VectorXd::Zero(3));
  EXPECT_EQ(s.status, ConditionStatus::kInvalidInput);
  s = gp.SetData(Column({0.0}), Eigen::VectorXd::Constant(1, std::nan("")));
  EXPECT_EQ(s.status, ConditionStatus::kInvalidInput);
  s = gp.AddObservation(Eigen::Vector2d(1, 2), 0.0);
  EXPECT_EQ(s.status, ConditionStatus::kInvalidInput);
  Hyperparameters bad = MakeHyper(0, 1, 1, 0.1);
  bad.noise_std = -1.0;
  s = gp.SetHyperparameters(bad);
  EXPECT_EQ(s.status, ConditionStatus::kInvalidInput);
  EXPECT_NE(s.message.find("noise_std"), std::string::npos);
  EXPECT_EQ(gp.num_observations(), 2);
  EXPECT_DOUBLE_EQ(gp.hyperparameters().noise_std, 0.1);
  EXPECT_EQ(ConditionStatusFromString(ToString(ConditionStatus::kNotPositiveDefinite)),
            ConditionStatus::kNotPositiveDefinite);
}

TEST(GaussianProcess, OptionsValidation) {
  GaussianProcess::Options o;
  std::string why;
  EXPECT_TRUE(o.IsValid(&why));
  o.input_dim = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("input_dim"), std::string::npos);
  o = AdmetsGpOptions();
  EXPECT_TRUE(o.IsValid(&why));
  o.prior.log_noise_std->variance = 0.0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("log_noise_std"), std::string::npos);
  o = GaussianProcess::Options{};
  o.initial = MakeHyper(0, 1, 1, 0.1, 2);
  EXPECT_FALSE(o.IsValid(&why));
}

// Robustness: awkward data must factor (with a reported jitter if needed) and predict finite,
// non-negative variances.
void ExpectSanePosterior(const GaussianProcess& gp) {
  const Eigen::MatrixXd xs = Eigen::VectorXd::LinSpaced(81, 0.0, 4.0);
  const Posterior p = gp.Predict(xs);
  EXPECT_TRUE(p.mean.allFinite());
  EXPECT_TRUE(p.latent_variance.allFinite());
  EXPECT_GE(p.latent_variance.minCoeff(), 0.0);
  EXPECT_GE((p.predictive_variance - p.latent_variance).minCoeff(), 0.0);
}

TEST(GaussianProcessRobustness, DuplicateInputs) {
  for (KernelType t : kAllKernels) {
    GaussianProcess gp = MakeGp(t, MakeHyper(0.0, 1.0, 1.0, 0.3));
    const Eigen::MatrixXd x = Column({1.0, 1.0, 1.0, 2.0, 2.0});
    Eigen::VectorXd y(5);
    y << 0.1, 0.3, 0.2, -0.4, -0.5;
    ASSERT_TRUE(gp.SetData(x, y).IsUsable());
    ExpectSanePosterior(gp);
    // The posterior mean at a triple duplicate is the noise-weighted average pulled to the mean.
    const double at1 = gp.Predict(Column({1.0})).mean[0];
    EXPECT_GT(at1, 0.0);
    EXPECT_LT(at1, 0.3);
    ASSERT_TRUE(gp.AddObservation(Eigen::VectorXd::Constant(1, 2.0), -0.45).IsUsable());
    const FitSummary fit = gp.Fit(FitOptions{});
    EXPECT_TRUE(fit.IsUsable()) << fit.BriefReport();
    ExpectSanePosterior(gp);
  }
}

TEST(GaussianProcessRobustness, NearDuplicatesWithTinyNoise) {
  for (KernelType t : kAllKernels) {
    GaussianProcess gp = MakeGp(t, MakeHyper(0.0, 1.0, 1.0, 1e-10));
    const Eigen::MatrixXd x = Column({1.0, 1.0 + 1e-9, 2.0, 2.0 + 1e-9, 3.0});
    Eigen::VectorXd y(5);
    y << 0.1, 0.1, -0.4, -0.4, 0.2;
    const ConditionSummary s = gp.SetData(x, y);
    ASSERT_TRUE(s.IsUsable()) << s.BriefReport();
    EXPECT_GT(s.jitter, 0.0) << ToString(t);  // σ_n² = 1e-20 alone cannot separate them
    EXPECT_LE(s.jitter, 1e-4 * 1.0001);
    ExpectSanePosterior(gp);
    EXPECT_NEAR(gp.Predict(Column({2.0})).mean[0], -0.4, 1e-3);
    // Appending another near-duplicate keeps working (rank-one or ladder fallback).
    EXPECT_TRUE(gp.AddObservation(Eigen::VectorXd::Constant(1, 3.0 + 1e-9), 0.2).IsUsable());
    ExpectSanePosterior(gp);
  }
}

TEST(GaussianProcessRobustness, NearDuplicatesFitWithSafeOptPrior) {
  GaussianProcess gp(AdmetsGpOptions());
  const Eigen::MatrixXd x = Column({0.0, 1e-9, 0.5, 0.5 + 1e-9, 1.0, 1.0 + 1e-9});
  Eigen::VectorXd y(6);
  y << 0.4, 0.45, 0.3, 0.35, 0.1, 0.05;
  ASSERT_TRUE(gp.SetData(x, y).IsUsable());
  const FitSummary fit = gp.Fit(FitOptions{});
  EXPECT_TRUE(fit.IsUsable()) << fit.BriefReport();
  ExpectSanePosterior(gp);
}

TEST(GaussianProcessRobustness, ConstantOutputs) {
  for (Scaling scaling : {Scaling::kNone, Scaling::kStandardize}) {
    GaussianProcess::Options o = AdmetsGpOptions();
    o.output_scaling = scaling;
    o.input_scaling = scaling;
    GaussianProcess gp(o);
    const Eigen::MatrixXd x = Eigen::VectorXd::LinSpaced(10, 0.0, 3.0);
    ASSERT_TRUE(gp.SetData(x, Eigen::VectorXd::Constant(10, 0.42)).IsUsable());
    const FitSummary fit = gp.Fit(FitOptions{});
    ASSERT_TRUE(fit.IsUsable()) << fit.BriefReport();
    ExpectSanePosterior(gp);
    const Posterior p = gp.Predict(Column({1.5}));
    EXPECT_NEAR(p.mean[0], 0.42, 0.05) << ToString(scaling);
  }
  // Without priors (maximum likelihood) constant data must still give a usable answer or a
  // status, never a crash or NaN.
  GaussianProcess::Options flat;
  flat.output_scaling = Scaling::kStandardize;
  GaussianProcess gp(flat);
  ASSERT_TRUE(
      gp.SetData(Eigen::VectorXd::LinSpaced(8, 0.0, 1.0), Eigen::VectorXd::Constant(8, -3.0))
          .IsUsable());
  const FitSummary fit = gp.Fit(FitOptions{});
  if (fit.IsUsable()) {
    ExpectSanePosterior(gp);
    EXPECT_NEAR(gp.Predict(Column({0.5})).mean[0], -3.0, 1e-3);
  } else {
    EXPECT_EQ(fit.status, FitStatus::kFailed);
    EXPECT_FALSE(fit.message.empty());
  }
}

TEST(GaussianProcessRobustness, SingleObservation) {
  GaussianProcess gp(AdmetsGpOptions());
  ASSERT_TRUE(gp.SetData(Column({0.5}), Eigen::VectorXd::Constant(1, 0.6)).IsUsable());
  const FitSummary fit = gp.Fit(FitOptions{.num_starts = 3});
  ASSERT_TRUE(fit.IsUsable()) << fit.BriefReport();
  ExpectSanePosterior(gp);
  // One point cannot move tight priors far.
  EXPECT_NEAR(std::log(gp.hyperparameters().length_scales[0]), 0.585, 0.2);
}

TEST(GaussianProcessRobustness, FiveHundredObservations) {
  GaussianProcess gp(AdmetsGpOptions());
  const Hyperparameters truth = MakeHyper(0.157, 1.8, 0.325, 0.33);
  const Eigen::MatrixXd x = testing::UniformInputs(500, 1, 0.0, 7.0, 500);
  const Eigen::VectorXd y = testing::DrawFromGp(KernelType::kSquaredExponential, truth, x, 501);
  ASSERT_TRUE(gp.SetData(x, y).IsUsable());
  FitOptions fo;
  fo.max_iterations = 40;
  const FitSummary fit = gp.Fit(fo);
  ASSERT_TRUE(fit.IsUsable()) << fit.BriefReport();
  ExpectSanePosterior(gp);
  EXPECT_NEAR(gp.hyperparameters().noise_std, 0.33, 0.05);
  ASSERT_TRUE(gp.AddObservation(Eigen::VectorXd::Constant(1, 3.3), 0.1).IsUsable());
  ExpectSanePosterior(gp);
}

TEST(GaussianProcess, ScalingIsAReparametrization) {
  // Fixed hyperparameters: the posterior does not depend on the scaling.
  const Eigen::MatrixXd x = testing::UniformInputs(20, 2, 0.0, 30.0, 8);
  const Hyperparameters h = MakeHyper(5.0, 8.0, 3.0, 0.5, 2);
  const Eigen::VectorXd y = testing::DrawFromGp(KernelType::kMatern52, h, x, 9);
  const Eigen::MatrixXd xs = testing::UniformInputs(15, 2, 0.0, 30.0, 10);
  GaussianProcess::Options plain;
  plain.kernel = KernelType::kMatern52;
  plain.input_dim = 2;
  plain.initial = h;
  GaussianProcess::Options scaled = plain;
  scaled.input_scaling = Scaling::kStandardize;
  scaled.output_scaling = Scaling::kStandardize;
  GaussianProcess a(plain), b(scaled);
  ASSERT_TRUE(a.SetData(x, y).IsUsable());
  ASSERT_TRUE(b.SetData(x, y).IsUsable());
  EXPECT_NE(b.scaling().output_scale, 1.0);
  const Posterior pa = a.Predict(xs), pb = b.Predict(xs);
  EXPECT_LT((pa.mean - pb.mean).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_LT((pa.predictive_variance - pb.predictive_variance).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_NEAR(a.LogMarginalLikelihood(), b.LogMarginalLikelihood(), 1e-9);
}

}  // namespace
}  // namespace safetune::gp
