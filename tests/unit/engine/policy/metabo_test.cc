#include "engine/policy/metabo.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <Eigen/Dense>

namespace safetune::policy {
namespace {

// A 3-point prior with a hand-written PSD covariance (N = 50 >= MinTasks(3)).
MetaBoPrior TinyPrior(int num_tasks = 50) {
  MetaBoPrior p;
  p.grid = Eigen::Vector3d(0.0, 1.0, 2.0);
  p.mean = Eigen::Vector3d(0.1, 0.2, 0.3);
  p.covariance.resize(3, 3);
  p.covariance << 0.09, 0.05, 0.02,  //
      0.05, 0.08, 0.04,              //
      0.02, 0.04, 0.10;
  p.noise_variance = Eigen::Vector3d(0.04, 0.05, 0.06);
  p.num_tasks = num_tasks;
  return p;
}

TEST(MetaBoTest, TinyPriorIsValid) {
  std::string why;
  EXPECT_TRUE(TinyPrior().IsValid(&why)) << why;
  EXPECT_FALSE(TinyPrior(MetaBoPrior::MinTasks(3) - 1).IsValid(&why));
  MetaBoPrior asym = TinyPrior();
  asym.covariance(0, 1) += 0.01;
  EXPECT_FALSE(asym.IsValid(&why));
  MetaBoPrior indefinite = TinyPrior();
  indefinite.covariance(0, 2) = indefinite.covariance(2, 0) = 0.5;
  EXPECT_FALSE(indefinite.IsValid(&why));
  MetaBoPrior no_noise = TinyPrior();
  no_noise.noise_variance(1) = 0.0;
  EXPECT_FALSE(no_noise.IsValid(&why));
}

// The paper's formulas written out with an explicit 2×2 inverse, on distinct points.
TEST(MetaBoTest, PosteriorEqualsTheClosedFormOnDistinctPoints) {
  const MetaBoPrior p = TinyPrior();
  const History h = {{0.0, 0.35}, {2.0, -0.1}};
  const MetaBoPosterior post = ComputeMetaBoPosterior(p, h, p.grid);
  // C = K(X, X) + diag(σ²) = [[0.13, 0.02], [0.02, 0.16]]; det = 0.0204.
  const double det = 0.13 * 0.16 - 0.02 * 0.02;
  const double inv00 = 0.16 / det, inv01 = -0.02 / det, inv11 = 0.13 / det;
  const double r0 = 0.35 - 0.1, r1 = -0.1 - 0.3;
  const double a0 = inv00 * r0 + inv01 * r1, a1 = inv01 * r0 + inv11 * r1;
  const double scale = 49.0 / 47.0;  // (N − 1)/(N − t − 1), t = 2
  EXPECT_EQ(post.distinct_points, 2);
  EXPECT_NEAR(post.scaling, scale, 1e-15);
  const double k[3][2] = {{0.09, 0.02}, {0.05, 0.04}, {0.02, 0.10}};
  const double kxx[3] = {0.09, 0.08, 0.10};
  for (int x = 0; x < 3; ++x) {
    const double mean = p.mean(x) + k[x][0] * a0 + k[x][1] * a1;
    const double quad = k[x][0] * (inv00 * k[x][0] + inv01 * k[x][1]) +
                        k[x][1] * (inv01 * k[x][0] + inv11 * k[x][1]);
    EXPECT_NEAR(post.mean(x), mean, 1e-13) << x;
    EXPECT_NEAR(post.variance(x), scale * (kxx[x] - quad), 1e-13) << x;
  }
}

// Repeats at one point: the same as conditioning on every observation with its own noise (a
// 3×3 system solved densely), with t counting distinct points.
TEST(MetaBoTest, RepeatedPointsEqualTheFullObservationModel) {
  const MetaBoPrior p = TinyPrior();
  const History h = {{0.0, 0.35}, {2.0, -0.1}, {0.0, 0.05}};
  const MetaBoPosterior post = ComputeMetaBoPosterior(p, h, p.grid);
  const int idx[3] = {0, 2, 0};
  Eigen::Matrix3d c;
  Eigen::Vector3d r;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) c(a, b) = p.covariance(idx[a], idx[b]);
    c(a, a) += p.noise_variance(idx[a]);
    r(a) = h[static_cast<std::size_t>(a)].outcome - p.mean(idx[a]);
  }
  const Eigen::Matrix3d c_inv = c.inverse();
  EXPECT_EQ(post.distinct_points, 2);
  for (int x = 0; x < 3; ++x) {
    Eigen::Vector3d k;
    for (int a = 0; a < 3; ++a) k(a) = p.covariance(x, idx[a]);
    EXPECT_NEAR(post.mean(x), p.mean(x) + k.dot(c_inv * r), 1e-12);
    EXPECT_NEAR(post.variance(x), 49.0 / 47.0 * (p.covariance(x, x) - k.dot(c_inv * k)), 1e-12);
  }
}

TEST(MetaBoTest, VarianceScalesByNMinusOneOverNMinusTMinusOne) {
  const History h = {{0.0, 0.2}, {1.0, 0.1}, {2.0, 0.0}};
  for (int n : {40, 60, 500}) {
    const MetaBoPosterior scaled =
        ComputeMetaBoPosterior(TinyPrior(n), h, Eigen::Vector3d(0, 1, 2));
    const MetaBoPosterior reference =
        ComputeMetaBoPosterior(TinyPrior(1000000), h, Eigen::Vector3d(0, 1, 2));
    const double ref_scale = 999999.0 / 999996.0;
    for (int x = 0; x < 3; ++x) {
      EXPECT_NEAR(scaled.variance(x) / (reference.variance(x) / ref_scale),
                  (n - 1.0) / (n - 3.0 - 1.0), 1e-10);
      EXPECT_NEAR(scaled.mean(x), reference.mean(x), 1e-15);  // the mean is unscaled
    }
  }
  // No data: the prior, scaled by (N − 1)/(N − 1) = 1.
  const MetaBoPosterior prior = ComputeMetaBoPosterior(TinyPrior(), {}, Eigen::Vector3d(0, 1, 2));
  EXPECT_NEAR(prior.variance(1), 0.08, 1e-15);
  EXPECT_NEAR(prior.mean(2), 0.3, 1e-15);
}

// The observation variance is the latent posterior variance plus the scaled noise variance of the
// prior at each point, before and after observations.
TEST(MetaBoTest, ObservationVarianceAddsTheScaledNoise) {
  const MetaBoPrior p = TinyPrior();
  for (const History& h : {History{}, History{{1.0, 0.4}}, History{{0.0, 0.1}, {2.0, -0.2}}}) {
    const MetaBoPosterior post = ComputeMetaBoPosterior(p, h, Eigen::Vector3d(0, 1, 2));
    ASSERT_EQ(post.observation_variance.size(), 3);
    for (int i = 0; i < 3; ++i)
      EXPECT_NEAR(post.observation_variance(i),
                  post.variance(i) + post.scaling * p.noise_variance(i), 1e-15)
          << i;
  }
}

TEST(MetaBoTest, OffGridSettingsGoToTheNearestPriorPoint) {
  const MetaBoPrior p = TinyPrior();
  const MetaBoPosterior a = ComputeMetaBoPosterior(p, {{0.96, 0.4}}, Eigen::Vector2d(-3.0, 1.7));
  const MetaBoPosterior b = ComputeMetaBoPosterior(p, {{1.0, 0.4}}, Eigen::Vector2d(0.0, 2.0));
  EXPECT_EQ(a.mean, b.mean);
  EXPECT_EQ(a.variance, b.variance);
}

TEST(MetaBoTest, ZetaIsThePapersFiniteDomainChoice) {
  // ζ_t → √(2 log(3/δ)) as N → ∞; larger for small N; undefined once N − t − 1 <= 0.
  const double limit = std::sqrt(2.0 * std::log(3.0 / 0.05));
  EXPECT_NEAR(MetaBoPolicy::Zeta(5, 1000000000, 0.05), limit, 1e-3);
  EXPECT_GT(MetaBoPolicy::Zeta(5, 200, 0.05), MetaBoPolicy::Zeta(5, 2000, 0.05));
  EXPECT_GT(MetaBoPolicy::Zeta(20, 200, 0.05), MetaBoPolicy::Zeta(5, 200, 0.05));
  EXPECT_TRUE(std::isnan(MetaBoPolicy::Zeta(9, 10, 0.05)));
  // One value by hand: N = 1000, t = 4, δ = 0.05.
  const double l6 = std::log(120.0), l3 = std::log(60.0);
  const double first = std::sqrt(6.0 * (1000.0 - 3.0 + 4.0 + 2.0 * std::sqrt(4.0 * l6) + 2.0 * l6) /
                                 (0.05 * 1000.0 * 995.0));
  const double expected =
      (first + std::sqrt(2.0 * l3)) / std::sqrt(1.0 - 2.0 * std::sqrt(l6 / 996.0));
  EXPECT_NEAR(MetaBoPolicy::Zeta(4, 1000, 0.05), expected, 1e-12);
  // Every t up to G is defined at the smallest valid N and δ.
  for (int t = 0; t <= 81 + 1; ++t) {
    EXPECT_TRUE(std::isfinite(MetaBoPolicy::Zeta(t, MetaBoPrior::MinTasks(81), 1e-3))) << t;
  }
}

TEST(MetaBoTest, EstimateRecoversAKnownPrior) {
  // Tasks f ~ N(m, K) on 4 points, two sweeps with noise σ² = 0.09 each.
  Eigen::Vector4d m(0.5, 0.3, 0.0, -0.2);
  Eigen::Matrix4d k;
  k << 0.04, 0.03, 0.01, 0.0, 0.03, 0.05, 0.02, 0.01, 0.01, 0.02, 0.06, 0.03, 0.0, 0.01, 0.03, 0.05;
  const Eigen::Matrix4d l = k.llt().matrixL();
  const int n = 20000;
  std::mt19937_64 rng(11);
  std::normal_distribution<double> z(0.0, 1.0);
  std::vector<Eigen::MatrixXd> sweeps(2, Eigen::MatrixXd(n, 4));
  for (int i = 0; i < n; ++i) {
    Eigen::Vector4d e;
    for (int j = 0; j < 4; ++j) e(j) = z(rng);
    const Eigen::Vector4d f = m + l * e;
    for (Eigen::MatrixXd& s : sweeps) {
      for (int j = 0; j < 4; ++j) s(i, j) = f(j) + 0.3 * z(rng);
    }
  }
  const MetaBoPrior p = EstimateMetaBoPrior(Eigen::Vector4d(0, 1, 2, 3), sweeps, 1e-6);
  std::string why;
  EXPECT_TRUE(p.IsValid(&why)) << why;
  EXPECT_EQ(p.num_tasks, n);
  EXPECT_LT((p.mean - m).cwiseAbs().maxCoeff(), 0.01);
  EXPECT_LT((p.covariance - k).cwiseAbs().maxCoeff(), 0.006);
  EXPECT_LT((p.noise_variance.array() - 0.09).abs().maxCoeff(), 0.005);
}

TEST(MetaBoTest, JsonRoundTripIsBitExact) {
  MetaBoPrior p = TinyPrior();
  p.provenance = {{"source", "test"}};
  std::string why;
  const std::optional<MetaBoPrior> q = MetaBoPrior::FromJson(p.ToJson(), &why);
  ASSERT_TRUE(q) << why;
  EXPECT_EQ(q->grid, p.grid);
  EXPECT_EQ(q->mean, p.mean);
  EXPECT_EQ(q->covariance, p.covariance);
  EXPECT_EQ(q->noise_variance, p.noise_variance);
  EXPECT_EQ(q->num_tasks, p.num_tasks);
  EXPECT_EQ(q->provenance, p.provenance);
  nlohmann::json bad = p.ToJson();
  bad["num_tasks"] = 3;
  EXPECT_FALSE(MetaBoPrior::FromJson(bad, &why));
}

// An ADMETS-like prior (sigmoid DS curves) and GP-free grid models with random means and stds.
struct Scenario {
  std::shared_ptr<const MetaBoPrior> prior;
  Eigen::VectorXd grid = Eigen::VectorXd::LinSpaced(81, 0.0, 4.0);
};

Scenario MakeScenario() {
  Scenario s;
  const int n = 300;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> z(0.0, 0.3);
  std::vector<Eigen::MatrixXd> sweeps(2, Eigen::MatrixXd(n, s.grid.size()));
  for (int i = 0; i < n; ++i) {
    const double d0 = 0.3 + 0.55 * u(rng), thr = 1.2 + 3.8 * u(rng), w = 0.3 + 0.5 * u(rng);
    const double dinf = -0.6 + 0.7 * u(rng);
    for (Eigen::MatrixXd& sw : sweeps) {
      for (Eigen::Index g = 0; g < s.grid.size(); ++g) {
        const double mean = d0 - (d0 - dinf) / (1.0 + std::exp(-(s.grid(g) - thr) / w));
        sw(i, g) = std::clamp(mean + z(rng), -1.0, 1.0);
      }
    }
  }
  s.prior = std::make_shared<const MetaBoPrior>(EstimateMetaBoPrior(s.grid, sweeps, 1e-4));
  return s;
}

TEST(MetaBoTest, StaysInTheSafeSetAndIsDeterministic) {
  const Scenario s = MakeScenario();
  std::string why;
  ASSERT_TRUE(s.prior->IsValid(&why)) << why;
  const MetaBoPolicy metabo(s.prior, MetaBoPolicy::Options{});
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int ok = 0;
  for (int trial = 0; trial < 60; ++trial) {
    GridModel model;
    model.grid = s.grid;
    model.objective_scale = s.grid;
    model.mean.resize(81);
    model.std.resize(81);
    const double thr = 0.5 + 3.5 * u(rng);
    for (int g = 0; g < 81; ++g) {
      model.mean(g) = 0.5 * (1.0 - s.grid(g) / thr);
      model.std(g) = 0.05 + 0.3 * u(rng);
    }
    History h = {{0.0, 0.4}, {0.5, 0.3}, {1.0, 0.2}};
    for (int i = 0; i < trial % 10; ++i)
      h.push_back({0.05 * std::floor(80 * u(rng)), u(rng) - 0.3});
    SafetyLimits l;
    l.hard_max = 1.0 + 3.0 * u(rng);
    l.max_step = 0.3 + u(rng);
    const Proposal p = metabo.Propose(h, model, l, {});
    const Proposal again = metabo.Propose(h, model, l, {});
    const SafeSet safe = ComputeSafeSet(model, l, h);
    if (safe.allowed.empty()) {
      EXPECT_EQ(p.status, ProposalStatus::kNoSafeSetting);
      continue;
    }
    ASSERT_TRUE(p.IsUsable()) << p.BriefReport();
    EXPECT_TRUE(safe.IsAllowed(p.grid_index));
    EXPECT_LE(p.setting, l.hard_max);
    EXPECT_EQ(p.grid_index, again.grid_index);
    EXPECT_EQ(p.acquisition, again.acquisition);
    ++ok;
  }
  EXPECT_GT(ok, 30);
}

TEST(MetaBoTest, FailsClosedWhenNothingIsSafe) {
  const Scenario s = MakeScenario();
  const MetaBoPolicy metabo(s.prior, MetaBoPolicy::Options{});
  GridModel model;
  model.grid = s.grid;
  model.objective_scale = s.grid;
  model.mean = Eigen::VectorXd::Constant(81, -0.5);
  model.std = Eigen::VectorXd::Constant(81, 0.1);
  // No safe observation: no anchor for the step limit.
  Proposal p = metabo.Propose({{0.0, -0.2}}, model, SafetyLimits{}, {});
  EXPECT_EQ(p.status, ProposalStatus::kNoSafeSetting);
  EXPECT_EQ(p.reason, "no_safe_anchor");
  // An anchor, but the chance constraint excludes every point.
  p = metabo.Propose({{0.0, 0.2}}, model, SafetyLimits{}, {});
  EXPECT_EQ(p.status, ProposalStatus::kNoSafeSetting);
  EXPECT_EQ(p.reason, "chance");
}

}  // namespace
}  // namespace safetune::policy
