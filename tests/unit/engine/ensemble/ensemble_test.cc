#include "engine/ensemble/ensemble.h"

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Core>
#include <nlohmann/json.hpp>

namespace safetune::ensemble {
namespace {

// A smooth nonlinear map R^3 -> R^2 on inputs with very different raw scales.
void ScaledData(int n, std::uint64_t seed, Eigen::MatrixXd* inputs, Eigen::MatrixXd* outputs) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  inputs->resize(n, 3);
  outputs->resize(n, 2);
  for (int i = 0; i < n; ++i) {
    const double a = normal(rng);
    const double b = normal(rng);
    const double c = normal(rng);
    inputs->row(i) << a, 1000.0 * b + 5000.0, 0.01 * c;
    (*outputs)(i, 0) = std::sin(a) + 0.5 * b + 0.05 * normal(rng);
    (*outputs)(i, 1) = 100.0 * (a * c + std::tanh(b)) + 3.0 * normal(rng);
  }
}

Ensemble::Options FastMlpOptions() {
  Ensemble::Options options;
  options.hidden_sizes = {12};
  options.adam.max_epochs = 150;
  return options;
}

TEST(EnsembleOptions, DefaultsAreValidAndBadFieldsAreNamed) {
  std::string why;
  Ensemble::Options options;
  EXPECT_TRUE(options.IsValid(&why)) << why;
  EXPECT_EQ(options.num_members, 5);
  options.num_members = 1;
  EXPECT_FALSE(options.IsValid(&why));
  EXPECT_NE(why.find("num_members"), std::string::npos);
  options = Ensemble::Options();
  options.hidden_sizes = {};
  EXPECT_FALSE(options.IsValid(&why));
  EXPECT_NE(why.find("hidden_sizes"), std::string::npos);
  options.member_kind = MemberKind::kLinear;  // hidden sizes do not matter for linear members
  EXPECT_TRUE(options.IsValid(&why)) << why;
  options = Ensemble::Options();
  options.weight_decay = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(options.IsValid(&why));
  EXPECT_NE(why.find("weight_decay"), std::string::npos);
  options = Ensemble::Options();
  options.adam.max_epochs = 0;
  EXPECT_FALSE(options.IsValid(&why));
  EXPECT_NE(why.find("adam.max_epochs"), std::string::npos);
}

TEST(EnsembleEnums, ToStringFromStringRoundTrip) {
  for (MemberKind k : {MemberKind::kLinear, MemberKind::kMlp}) {
    MemberKind back;
    ASSERT_TRUE(FromString(ToString(k), &back));
    EXPECT_EQ(back, k);
  }
  for (MlpTrainer t : {MlpTrainer::kLevenbergMarquardt, MlpTrainer::kAdam}) {
    MlpTrainer back;
    ASSERT_TRUE(FromString(ToString(t), &back));
    EXPECT_EQ(back, t);
  }
  for (FitStatus s :
       {FitStatus::kConverged, FitStatus::kIterationLimit, FitStatus::kInvalidOptions,
        FitStatus::kInvalidData, FitStatus::kTooFewSamples, FitStatus::kMemberFailed}) {
    FitStatus back;
    ASSERT_TRUE(FromString(ToString(s), &back));
    EXPECT_EQ(back, s);
  }
  MemberKind kind;
  EXPECT_FALSE(FromString("quadratic", &kind));
}

TEST(Ensemble, MemberJacobiansInRawUnitsMatchCentralDifferences) {
  Eigen::MatrixXd inputs, outputs;
  ScaledData(80, 3, &inputs, &outputs);
  for (MemberKind kind : {MemberKind::kLinear, MemberKind::kMlp}) {
    Ensemble::Options options = FastMlpOptions();
    options.member_kind = kind;
    options.hidden_sizes = {6, 5};  // two hidden layers: the deepest chain rule
    Ensemble ensemble;
    const FitSummary summary = Ensemble::Fit(inputs, outputs, options, &ensemble);
    ASSERT_TRUE(summary.IsUsable()) << summary.BriefReport();
    for (int point = 0; point < 3; ++point) {
      const Eigen::VectorXd z = inputs.row(point * 7).transpose();
      for (int k = 0; k < ensemble.num_members(); ++k) {
        const Eigen::MatrixXd jac = ensemble.MemberJacobian(k, z);
        for (int c = 0; c < 3; ++c) {
          const double h = 1e-5 * ensemble.input_scale()(c);
          Eigen::VectorXd zp = z;
          Eigen::VectorXd zm = z;
          zp(c) += h;
          zm(c) -= h;
          const Eigen::VectorXd fd =
              (ensemble.MemberPredict(k, zp) - ensemble.MemberPredict(k, zm)) / (2 * h);
          for (int o = 0; o < 2; ++o) {
            // Relative to the typical size of this Jacobian entry, output_scale / input_scale.
            const double typical = ensemble.output_scale()(o) / ensemble.input_scale()(c);
            EXPECT_NEAR(jac(o, c), fd(o), 1e-6 * typical)
                << ToString(kind) << " member " << k << " output " << o << " input " << c;
          }
        }
      }
    }
  }
}

TEST(Ensemble, PredictAndJacobianSummariesAreMeanAndSampleStdOfMembers) {
  Eigen::MatrixXd inputs, outputs;
  ScaledData(60, 4, &inputs, &outputs);
  Ensemble ensemble;
  ASSERT_TRUE(Ensemble::Fit(inputs, outputs, FastMlpOptions(), &ensemble).IsUsable());
  const Eigen::VectorXd z = inputs.row(5).transpose();
  const int K = ensemble.num_members();
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(2);
  for (int k = 0; k < K; ++k) sum += ensemble.MemberPredict(k, z);
  const Eigen::VectorXd mean = sum / K;
  Eigen::VectorXd var = Eigen::VectorXd::Zero(2);
  for (int k = 0; k < K; ++k) {
    var += (ensemble.MemberPredict(k, z) - mean).array().square().matrix();
  }
  const Eigen::VectorXd std_dev = (var / (K - 1)).array().sqrt().matrix();
  const Ensemble::Prediction p = ensemble.Predict(z);
  EXPECT_LT((p.mean - mean).cwiseAbs().maxCoeff(), 1e-12 * (1.0 + mean.cwiseAbs().maxCoeff()));
  EXPECT_LT((p.std - std_dev).cwiseAbs().maxCoeff(), 1e-9 * (1.0 + std_dev.maxCoeff()));
  EXPECT_GT(p.std.minCoeff(), 0.0);  // bootstrap members disagree

  const Ensemble::BatchPrediction batch = ensemble.PredictBatch(inputs.topRows(8));
  EXPECT_LT((batch.mean.row(5).transpose() - p.mean).cwiseAbs().maxCoeff(),
            1e-9 * (1.0 + p.mean.cwiseAbs().maxCoeff()));
  EXPECT_LT((batch.std.row(5).transpose() - p.std).cwiseAbs().maxCoeff(),
            1e-9 * (1.0 + p.std.maxCoeff()));

  const JacobianStatistics j = ensemble.Jacobian(z);
  ASSERT_EQ(static_cast<int>(j.members.size()), K);
  Eigen::MatrixXd jac_mean = Eigen::MatrixXd::Zero(2, 3);
  for (const Eigen::MatrixXd& m : j.members) jac_mean += m;
  jac_mean /= K;
  EXPECT_LT((j.mean - jac_mean).cwiseAbs().maxCoeff(), 1e-9 * jac_mean.cwiseAbs().maxCoeff());
  EXPECT_EQ(j.std.rows(), 2);
  EXPECT_EQ(j.std.cols(), 3);
  EXPECT_GE(j.std.minCoeff(), 0.0);
}

TEST(Ensemble, SplitJacobianSeparatesStateAndActionColumns) {
  Eigen::MatrixXd jac(2, 5);
  jac << 1, 2, 3, 4, 5, 6, 7, 8, 9, 10;
  const JacobianBlocks blocks = SplitJacobian(jac, 3);
  EXPECT_EQ(blocks.state, jac.leftCols(3));
  EXPECT_EQ(blocks.action, jac.rightCols(2));
}

TEST(Ensemble, FitIsDeterministicGivenTheSeedAndDependsOnIt) {
  Eigen::MatrixXd inputs, outputs;
  ScaledData(50, 5, &inputs, &outputs);
  for (MlpTrainer trainer : {MlpTrainer::kAdam, MlpTrainer::kLevenbergMarquardt}) {
    Ensemble::Options options = FastMlpOptions();
    options.trainer = trainer;
    options.levenberg_marquardt.max_iterations = 5;
    options.seed = 17;
    Ensemble a, b, c;
    ASSERT_TRUE(Ensemble::Fit(inputs, outputs, options, &a).IsUsable());
    ASSERT_TRUE(Ensemble::Fit(inputs, outputs, options, &b).IsUsable());
    options.seed = 18;
    ASSERT_TRUE(Ensemble::Fit(inputs, outputs, options, &c).IsUsable());
    const Eigen::VectorXd z = inputs.row(0).transpose();
    EXPECT_EQ(a.Predict(z).mean, b.Predict(z).mean);
    EXPECT_NE(a.Predict(z).mean, c.Predict(z).mean);
  }
}

TEST(EnsembleDegenerate, BadDataReturnsAStatusNotACrash) {
  Eigen::MatrixXd inputs, outputs;
  ScaledData(20, 6, &inputs, &outputs);
  const Ensemble::Options options = FastMlpOptions();
  Ensemble ensemble;

  FitSummary s = Ensemble::Fit(inputs, outputs.topRows(19), options, &ensemble);
  EXPECT_EQ(s.status, FitStatus::kInvalidData);
  EXPECT_FALSE(s.IsUsable());
  EXPECT_NE(s.message.find("rows"), std::string::npos) << s.message;

  Eigen::MatrixXd with_nan = inputs;
  with_nan(3, 1) = std::numeric_limits<double>::quiet_NaN();
  s = Ensemble::Fit(with_nan, outputs, options, &ensemble);
  EXPECT_EQ(s.status, FitStatus::kInvalidData);
  Eigen::MatrixXd with_inf = outputs;
  with_inf(0, 0) = std::numeric_limits<double>::infinity();
  EXPECT_EQ(Ensemble::Fit(inputs, with_inf, options, &ensemble).status, FitStatus::kInvalidData);

  EXPECT_EQ(Ensemble::Fit(Eigen::MatrixXd(0, 3), Eigen::MatrixXd(0, 2), options, &ensemble).status,
            FitStatus::kInvalidData);
  EXPECT_EQ(Ensemble::Fit(inputs.topRows(1), outputs.topRows(1), options, &ensemble).status,
            FitStatus::kTooFewSamples);
  Ensemble::Options bad = options;
  bad.num_members = 0;
  EXPECT_EQ(Ensemble::Fit(inputs, outputs, bad, &ensemble).status, FitStatus::kInvalidOptions);
  // Nothing above replaced the (empty) ensemble.
  EXPECT_EQ(ensemble.num_members(), 0);
}

TEST(EnsembleDegenerate, FewerSamplesThanInputsIsUsableAndFlagged) {
  Eigen::MatrixXd inputs, outputs;
  ScaledData(40, 7, &inputs, &outputs);
  // 16 inputs (the aircraft's 12 + 4) but only 6 samples.
  std::mt19937_64 rng(8);
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::MatrixXd wide(6, 16);
  for (int i = 0; i < 6; ++i) {
    for (int c = 0; c < 16; ++c) wide(i, c) = normal(rng);
  }
  const Eigen::MatrixXd narrow_out = outputs.topRows(6);
  for (MemberKind kind : {MemberKind::kLinear, MemberKind::kMlp}) {
    for (MlpTrainer trainer : {MlpTrainer::kAdam, MlpTrainer::kLevenbergMarquardt}) {
      Ensemble::Options options = FastMlpOptions();
      options.member_kind = kind;
      options.trainer = trainer;
      Ensemble ensemble;
      const FitSummary s = Ensemble::Fit(wide, narrow_out, options, &ensemble);
      ASSERT_TRUE(s.IsUsable()) << s.BriefReport();
      EXPECT_TRUE(s.underdetermined);
      const Ensemble::Prediction p = ensemble.Predict(wide.row(0).transpose());
      EXPECT_TRUE(p.mean.allFinite());
      EXPECT_TRUE(p.std.allFinite());
      EXPECT_TRUE(ensemble.Jacobian(wide.row(0).transpose()).std.allFinite());
    }
  }
}

TEST(EnsembleDegenerate, ConstantInputColumnsAreReportedAndHarmless) {
  Eigen::MatrixXd inputs, outputs;
  ScaledData(40, 9, &inputs, &outputs);
  inputs.col(1).setConstant(5000.0);
  for (MemberKind kind : {MemberKind::kLinear, MemberKind::kMlp}) {
    Ensemble::Options options = FastMlpOptions();
    options.member_kind = kind;
    Ensemble ensemble;
    const FitSummary s = Ensemble::Fit(inputs, outputs, options, &ensemble);
    ASSERT_TRUE(s.IsUsable()) << s.BriefReport();
    EXPECT_FALSE(s.underdetermined);
    ASSERT_EQ(s.constant_inputs, std::vector<int>{1});
    const JacobianStatistics j = ensemble.Jacobian(inputs.row(0).transpose());
    EXPECT_TRUE(j.mean.allFinite());
    EXPECT_TRUE(j.std.allFinite());
    if (kind == MemberKind::kLinear) {
      // Ridge assigns no slope to an input the data never moved.
      EXPECT_LT(j.mean.col(1).cwiseAbs().maxCoeff(), 1e-9);
      EXPECT_LT(j.std.col(1).cwiseAbs().maxCoeff(), 1e-9);
    }
  }
  // Every row identical: all inputs and outputs constant.
  const Eigen::MatrixXd same_in = inputs.row(0).replicate(10, 1);
  const Eigen::MatrixXd same_out = outputs.row(0).replicate(10, 1);
  Ensemble ensemble;
  const FitSummary s = Ensemble::Fit(same_in, same_out, FastMlpOptions(), &ensemble);
  ASSERT_TRUE(s.IsUsable()) << s.BriefReport();
  EXPECT_EQ(s.constant_inputs.size(), 3u);
  const Ensemble::Prediction p = ensemble.Predict(same_in.row(0).transpose());
  EXPECT_LT((p.mean - same_out.row(0).transpose()).cwiseAbs().maxCoeff(),
            1e-6 * (1.0 + same_out.cwiseAbs().maxCoeff()));
}

TEST(EnsembleJson, RoundTripIsBitExact) {
  Eigen::MatrixXd inputs, outputs;
  ScaledData(40, 10, &inputs, &outputs);
  for (MemberKind kind : {MemberKind::kLinear, MemberKind::kMlp}) {
    Ensemble::Options options = FastMlpOptions();
    options.member_kind = kind;
    options.hidden_sizes = {7, 4};
    Ensemble ensemble;
    ASSERT_TRUE(Ensemble::Fit(inputs, outputs, options, &ensemble).IsUsable());
    const std::string text = ensemble.ToJson().dump();
    Ensemble back;
    std::string why;
    ASSERT_TRUE(Ensemble::FromJson(nlohmann::json::parse(text), &back, &why)) << why;
    EXPECT_EQ(back.member_kind(), kind);
    EXPECT_EQ(back.num_members(), ensemble.num_members());
    EXPECT_EQ(back.ToJson().dump(), text);
    for (int k = 0; k < ensemble.num_members(); ++k) {
      EXPECT_EQ(back.member(k).parameters(), ensemble.member(k).parameters());
    }
    for (int i = 0; i < 5; ++i) {
      const Eigen::VectorXd z = inputs.row(i).transpose();
      EXPECT_EQ(back.Predict(z).mean, ensemble.Predict(z).mean);
      EXPECT_EQ(back.Predict(z).std, ensemble.Predict(z).std);
      EXPECT_EQ(back.Jacobian(z).mean, ensemble.Jacobian(z).mean);
    }
  }
}

TEST(EnsembleJson, MalformedInputIsRejectedWithAReason) {
  Eigen::MatrixXd inputs, outputs;
  ScaledData(30, 11, &inputs, &outputs);
  Ensemble ensemble;
  ASSERT_TRUE(Ensemble::Fit(inputs, outputs, FastMlpOptions(), &ensemble).IsUsable());
  const nlohmann::json good = ensemble.ToJson();
  Ensemble out;
  std::string why;

  nlohmann::json j = good;
  j["version"] = 2;
  EXPECT_FALSE(Ensemble::FromJson(j, &out, &why));
  EXPECT_NE(why.find("version"), std::string::npos);

  j = good;
  j.erase("input_scale");
  EXPECT_FALSE(Ensemble::FromJson(j, &out, &why));
  EXPECT_NE(why.find("input_scale"), std::string::npos);

  j = good;
  j["input_scale"][0] = 0.0;
  EXPECT_FALSE(Ensemble::FromJson(j, &out, &why));

  j = good;
  j["members"][1]["layers"][0]["bias"].erase(0);
  EXPECT_FALSE(Ensemble::FromJson(j, &out, &why));
  EXPECT_NE(why.find("members[1]"), std::string::npos) << why;

  j = good;
  j["member_kind"] = "linear";  // MLP layers under a linear kind
  EXPECT_FALSE(Ensemble::FromJson(j, &out, &why));

  j = good;
  j["members"][0]["layers"][0]["weight"][0][0] = "x";
  EXPECT_FALSE(Ensemble::FromJson(j, &out, &why));

  EXPECT_FALSE(Ensemble::FromJson(nlohmann::json::array(), &out, &why));
  EXPECT_EQ(out.num_members(), 0);  // untouched on every failure
}

}  // namespace
}  // namespace safetune::ensemble
