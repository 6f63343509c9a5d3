#include "engine/policy/baselines.h"

#include <cmath>
#include <map>
#include <random>

#include <gtest/gtest.h>

#include "engine/gp/gaussian_process.h"
#include "engine/safety/normal.h"

namespace safetune::policy {
namespace {

double Uniform(std::mt19937_64& rng, double lo, double hi) {
  return lo + (hi - lo) * static_cast<double>(rng() >> 11) * 0x1.0p-53;
}

// A GP (SAFE-OPT priors, prior-mean hyperparameters) on a history, and its grid model.
struct Fixture {
  gp::GaussianProcess gp{gp::AdmetsGpOptions()};
  GridModel model;
  History history;
};

void Condition(Fixture* f, const Eigen::VectorXd& grid) {
  const Eigen::Index n = static_cast<Eigen::Index>(f->history.size());
  Eigen::MatrixXd x(n, 1);
  Eigen::VectorXd y(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    x(i, 0) = f->history[static_cast<std::size_t>(i)].setting;
    y(i) = f->history[static_cast<std::size_t>(i)].outcome;
  }
  ASSERT_TRUE(f->gp.SetData(x, y).IsUsable());
  Eigen::MatrixXd g(grid.size(), 1);
  g.col(0) = grid;
  f->model = MakeGridModel(f->gp, f->gp.Predict(g), grid, grid);
}

Eigen::VectorXd AdmetsGrid() { return Eigen::VectorXd::LinSpaced(81, 0.0, 4.0); }

// Every policy, over many random histories and limits, proposes only allowed settings, and
// reports no safe setting only when brute force finds none.
TEST(BaselinesTest, NeverLeaveTheLimitsOrTheSafeSet) {
  std::mt19937_64 rng(20240607);
  const Eigen::VectorXd grid = AdmetsGrid();
  std::map<std::string, int> ok, none;
  for (int trial = 0; trial < 250; ++trial) {
    Fixture f;
    const double d0 = Uniform(rng, 0.2, 0.8), thr = Uniform(rng, 0.8, 4.5);
    const int n = 1 + static_cast<int>(rng() % 12);
    for (int i = 0; i < n; ++i) {
      const double a = i < 3 && trial % 2 == 0 ? 0.5 * i : Uniform(rng, 0.0, 4.0);
      const double mean = d0 * (1.0 - a / thr);
      std::normal_distribution<double> noise(0.0, 0.3);
      f.history.push_back({a, std::clamp(mean + noise(rng), -1.0, 1.0)});
    }
    Condition(&f, grid);
    SafetyLimits l;
    l.threshold = Uniform(rng, -0.2, 0.2);
    l.epsilon = std::vector<double>{0.01, 0.05, 0.2, 0.5}[rng() % 4];
    l.hard_min = trial % 5 == 0 ? Uniform(rng, 0.0, 1.0) : 0.0;
    l.hard_max = Uniform(rng, std::max(0.3, l.hard_min), 4.0);
    l.max_step = Uniform(rng, 0.05, 1.5);
    const double z = NormalQuantile(1.0 - l.epsilon);
    const std::optional<double> anchor = LastSafeSetting(f.history, l.threshold);
    // Brute force, written independently of ComputeSafeSet.
    bool any_allowed = false;
    for (int g = 0; g < grid.size(); ++g) {
      any_allowed = any_allowed || (anchor && grid(g) <= l.hard_max && grid(g) >= l.hard_min &&
                                    std::abs(grid(g) - *anchor) <= l.max_step + 1e-12 &&
                                    f.model.mean(g) - z * f.model.std(g) >= l.threshold);
    }
    for (std::string_view name : BaselinePolicyNames()) {
      SCOPED_TRACE(std::string(name) + " trial " + std::to_string(trial));
      const std::unique_ptr<Policy> p = MakeBaselinePolicy(name);
      ProposeOptions o;
      o.seed = rng();
      const Proposal q = p->Propose(f.history, f.model, l, o);
      ASSERT_NE(q.status, ProposalStatus::kInvalidInput) << q.message;
      EXPECT_EQ(q.policy, name);
      if (q.status == ProposalStatus::kNoSafeSetting) {
        ++none[std::string(name)];
        EXPECT_FALSE(any_allowed);
        EXPECT_FALSE(q.reason.empty());
        EXPECT_FALSE(q.message.empty());
        continue;
      }
      ++ok[std::string(name)];
      ASSERT_TRUE(any_allowed);
      ASSERT_GE(q.grid_index, 0);
      ASSERT_LT(q.grid_index, grid.size());
      EXPECT_EQ(q.setting, grid(q.grid_index));
      EXPECT_LE(q.setting, l.hard_max);
      EXPECT_GE(q.setting, l.hard_min);
      EXPECT_LE(std::abs(q.setting - *anchor), l.max_step + 1e-9);
      EXPECT_GE(q.predicted_mean - z * q.predicted_std, l.threshold);
      EXPECT_GE(q.probability_safe, 1.0 - l.epsilon - 1e-9);
      EXPECT_GT(q.safe_set_size, 0);
      EXPECT_FALSE(q.binding_constraint.empty());
    }
  }
  for (std::string_view name : BaselinePolicyNames()) {
    // The random limits exercise both outcomes for every policy.
    EXPECT_GT(ok[std::string(name)], 50) << name;
    EXPECT_GT(none[std::string(name)], 5) << name;
  }
}

struct Simple {
  Fixture f;
  SafetyLimits limits;
};

std::unique_ptr<Simple> ThreeSeeds() {
  auto s = std::make_unique<Simple>();
  s->f.history = {{0.0, 0.45}, {0.5, 0.5}, {1.0, 0.4}};
  Condition(&s->f, AdmetsGrid());
  s->limits.hard_max = 4.0;
  s->limits.max_step = 1.0;
  return s;
}

TEST(BaselinesTest, UncertaintyTakesTheWidestAllowedPoint) {
  const std::unique_ptr<Simple> s = ThreeSeeds();
  const Proposal q = UncertaintyPolicy().Propose(s->f.history, s->f.model, s->limits, {});
  ASSERT_TRUE(q.IsUsable()) << q.BriefReport();
  const SafeSet safe = ComputeSafeSet(s->f.model, s->limits, s->f.history);
  for (int g : safe.allowed) EXPECT_LE(s->f.model.std(g), q.predicted_std);
  EXPECT_GT(q.setting, 1.0);  // beyond the seeds, where the GP knows least
}

TEST(BaselinesTest, DiversityTakesTheFarthestAllowedPoint) {
  const std::unique_ptr<Simple> s = ThreeSeeds();
  const Proposal q = DiversityPolicy().Propose(s->f.history, s->f.model, s->limits, {});
  ASSERT_TRUE(q.IsUsable());
  const SafeSet safe = ComputeSafeSet(s->f.model, s->limits, s->f.history);
  EXPECT_EQ(q.grid_index, safe.allowed.back());  // farthest from {0, 0.5, 1} upwards
  EXPECT_NEAR(q.acquisition, q.setting - 1.0, 1e-12);
}

TEST(BaselinesTest, BaoMaximizesTheUpperConfidenceBoundOfTheObjective) {
  const std::unique_ptr<Simple> s = ThreeSeeds();
  const Proposal q = BaoPolicy().Propose(s->f.history, s->f.model, s->limits, {});
  ASSERT_TRUE(q.IsUsable());
  EXPECT_NEAR(BaoPolicy::Beta(3), 2.0 * std::log(9.0 * M_PI * M_PI / 6.0), 1e-12);
  const double root = std::sqrt(1.8 * BaoPolicy::Beta(3));
  const SafeSet safe = ComputeSafeSet(s->f.model, s->limits, s->f.history);
  const GridModel& m = s->f.model;
  for (int g : safe.allowed) {
    EXPECT_LE(m.ObjectiveMean(g) + root * m.ObjectiveStd(g), q.acquisition + 1e-12);
  }
  EXPECT_NEAR(q.acquisition, m.ObjectiveMean(q.grid_index) + root * m.ObjectiveStd(q.grid_index),
              1e-12);
  // A larger η explores more: the UCB weight on the std grows.
  BaoPolicy::Options wide;
  wide.eta = 50.0;
  const Proposal w = BaoPolicy(wide).Propose(s->f.history, s->f.model, s->limits, {});
  EXPECT_GE(w.predicted_std, q.predicted_std - 1e-12);
}

TEST(BaselinesTest, SafeOptSamplesAMaximizerOrExpanderOfMaximalWidth) {
  const std::unique_ptr<Simple> s = ThreeSeeds();
  const Proposal q = SafeOptPolicy().Propose(s->f.history, s->f.model, s->limits, {});
  ASSERT_TRUE(q.IsUsable());
  const SafeSet safe = ComputeSafeSet(s->f.model, s->limits, s->f.history);
  const GridModel& m = s->f.model;
  double best_lower = -1e9;
  for (int g : safe.allowed)
    best_lower = std::max(best_lower, m.ObjectiveMean(g) - safe.z * m.ObjectiveStd(g));
  double widest_maximizer = 0.0;
  for (int g : safe.allowed) {
    if (m.ObjectiveMean(g) + safe.z * m.ObjectiveStd(g) >= best_lower) {
      widest_maximizer = std::max(widest_maximizer, m.std(g));
    }
  }
  EXPECT_GE(q.predicted_std, widest_maximizer - 1e-12);
  EXPECT_NEAR(q.acquisition, 2.0 * safe.z * q.predicted_std, 1e-12);
  // Without a GP it cannot look for expanders: invalid input, not a guess.
  GridModel no_gp = m;
  no_gp.gp = nullptr;
  const Proposal r = SafeOptPolicy().Propose(s->f.history, no_gp, s->limits, {});
  EXPECT_EQ(r.status, ProposalStatus::kInvalidInput);
}

TEST(BaselinesTest, SafeOptChoosesOnlyMaximizersOrExpanders) {
  // Many random histories: the choice is a maximizer, or else an expander — checked here by
  // conditioning a copy of the GP on the optimistic value and finding a newly safe point.
  std::mt19937_64 rng(99);
  const Eigen::VectorXd grid = AdmetsGrid();
  int expanders = 0, maximizers = 0;
  for (int trial = 0; trial < 60; ++trial) {
    Fixture f;
    const int n = 2 + static_cast<int>(rng() % 5);
    for (int i = 0; i < n; ++i) {
      const double a = Uniform(rng, 0.0, 1.5);
      f.history.push_back({a, Uniform(rng, 0.1, 0.6)});
    }
    Condition(&f, grid);
    SafetyLimits l;
    l.max_step = Uniform(rng, 0.3, 1.5);
    const Proposal q = SafeOptPolicy().Propose(f.history, f.model, l, {});
    if (!q.IsUsable()) continue;
    const SafeSet safe = ComputeSafeSet(f.model, l, f.history);
    const GridModel& m = f.model;
    double best_lower = -1e9;
    for (int g : safe.allowed) {
      best_lower = std::max(best_lower, m.ObjectiveMean(g) - safe.z * m.ObjectiveStd(g));
    }
    const int g = q.grid_index;
    if (m.ObjectiveMean(g) + safe.z * m.ObjectiveStd(g) >= best_lower) {
      ++maximizers;
      continue;
    }
    gp::GaussianProcess copy = f.gp;
    ASSERT_TRUE(
        copy.AddObservation(Eigen::VectorXd::Constant(1, grid(g)), m.mean(g) + safe.z * m.std(g))
            .IsUsable());
    Eigen::MatrixXd pts(grid.size(), 1);
    pts.col(0) = grid;
    const gp::Posterior after = copy.Predict(pts);
    bool expands = false;
    for (int k = 0; k < grid.size(); ++k) {
      const double lower = after.mean(k) - safe.z * std::sqrt(after.latent_variance(k));
      expands = expands || (!safe.chance_ok[k] && safe.hard_ok[k] && lower >= l.threshold);
    }
    EXPECT_TRUE(expands) << "trial " << trial << " chose " << grid(g);
    ++expanders;
  }
  EXPECT_GT(maximizers + expanders, 40);
  EXPECT_GT(expanders, 0);  // the expander path is exercised (5 of 48 choices with this seed)
}

TEST(BaselinesTest, RandomIsSeededAndCoversTheSafeSet) {
  const std::unique_ptr<Simple> s = ThreeSeeds();
  const SafeSet safe = ComputeSafeSet(s->f.model, s->limits, s->f.history);
  std::map<int, int> counts;
  const int draws = 4000;
  for (int i = 0; i < draws; ++i) {
    ProposeOptions o;
    o.seed = static_cast<std::uint64_t>(i);
    const Proposal a = RandomPolicy().Propose(s->f.history, s->f.model, s->limits, o);
    const Proposal b = RandomPolicy().Propose(s->f.history, s->f.model, s->limits, o);
    ASSERT_TRUE(a.IsUsable());
    EXPECT_EQ(a.grid_index, b.grid_index);
    ++counts[a.grid_index];
  }
  EXPECT_EQ(counts.size(), safe.allowed.size());
  const double expected = static_cast<double>(draws) / static_cast<double>(safe.allowed.size());
  for (const auto& [g, c] : counts) EXPECT_NEAR(c, expected, 5.0 * std::sqrt(expected)) << g;
}

TEST(BaselinesTest, InvalidInputIsReportedNotAsserted) {
  const std::unique_ptr<Simple> s = ThreeSeeds();
  SafetyLimits bad = s->limits;
  bad.epsilon = 0.9;
  for (std::string_view name : BaselinePolicyNames()) {
    const Proposal q = MakeBaselinePolicy(name)->Propose(s->f.history, s->f.model, bad, {});
    EXPECT_EQ(q.status, ProposalStatus::kInvalidInput) << name;
    EXPECT_NE(q.message.find("epsilon"), std::string::npos);
  }
  History nan_history = s->f.history;
  nan_history.push_back({std::nan(""), 0.1});
  EXPECT_EQ(UncertaintyPolicy().Propose(nan_history, s->f.model, s->limits, {}).status,
            ProposalStatus::kInvalidInput);
  EXPECT_EQ(MakeBaselinePolicy("meta"), nullptr);
  EXPECT_EQ(ProposalStatusFromString("no_safe_setting"), ProposalStatus::kNoSafeSetting);
  EXPECT_FALSE(ProposalStatusFromString("maybe").has_value());
}

TEST(BaselinesTest, NoSafeSettingCarriesTheReason) {
  const std::unique_ptr<Simple> s = ThreeSeeds();
  History unsafe_only = {{0.0, -0.3}, {0.5, -0.2}};
  for (std::string_view name : BaselinePolicyNames()) {
    const Proposal q = MakeBaselinePolicy(name)->Propose(unsafe_only, s->f.model, s->limits, {});
    EXPECT_EQ(q.status, ProposalStatus::kNoSafeSetting) << name;
    EXPECT_EQ(q.reason, "no_safe_anchor");
    EXPECT_EQ(q.safe_set_size, 0);
    EXPECT_NE(q.BriefReport().find("no_safe_setting"), std::string::npos);
  }
  SafetyLimits strict = s->limits;
  strict.threshold = 0.9;  // nowhere is DS >= 0.9 credible
  History anchored = s->f.history;
  anchored.push_back({0.5, 0.95});
  const Proposal q = BaoPolicy().Propose(anchored, s->f.model, strict, {});
  EXPECT_EQ(q.status, ProposalStatus::kNoSafeSetting);
  EXPECT_EQ(q.reason, "chance");
}

}  // namespace
}  // namespace safetune::policy
