// MetaPolicy: the MILP over the Q-network agrees with exact enumeration of the same objective,
// fails closed, and never leaves the hard limits or the safe set.
#include "engine/policy/meta_policy.h"

#include <cmath>
#include <memory>
#include <random>

#include <gtest/gtest.h>

#include "engine/nn/random.h"
#include "engine/safety/normal.h"

namespace safetune::policy {
namespace {

std::shared_ptr<const acquisition::AcquisitionNetwork> RandomNet(std::uint64_t seed,
                                                                 int query_size = 1) {
  acquisition::AcquisitionNetwork::Architecture arch;  // ADMETS defaults: 4-entry steps
  arch.query_size = query_size;
  acquisition::AcquisitionNetwork net(arch);
  std::mt19937_64 rng(seed);
  net.Initialize(&rng);
  acquisition::HistoryEncoder::Normalization n;
  n.shift = Eigen::Vector4d(2.0, 0.2, 0.2, 0.2);
  n.scale = Eigen::Vector4d(1.2, 0.4, 0.3, 0.1);
  net.mutable_encoder().set_normalization(n);
  return std::make_shared<const acquisition::AcquisitionNetwork>(std::move(net));
}

MetaPolicy::Options Opts(double lambda1, bool unconstrained = false) {
  MetaPolicy::Options o;
  o.lambda1 = lambda1;
  o.unconstrained = unconstrained;
  return o;
}

// A random smooth posterior on the 0..4 V grid and a history anchored at a safe seed.
struct Case {
  GridModel model;
  History history;
  SafetyLimits limits;
};

// With `declared`, the clinician also declares settings safe: the seeds {0, 0.5, 1} V, or
// everything up to a random amplitude, or both.
Case RandomCase(std::uint64_t seed, bool declared = false) {
  std::mt19937_64 rng(seed);
  Case c;
  const int G = 81;
  c.model.grid.resize(G);
  c.model.mean.resize(G);
  c.model.std.resize(G);
  const double d0 = nn::Uniform(0.3, 0.9, &rng), thr = nn::Uniform(1.0, 4.5, &rng);
  const double sd0 = nn::Uniform(0.03, 0.15, &rng);
  for (int g = 0; g < G; ++g) {
    const double a = 0.05 * g;
    c.model.grid(g) = a;
    c.model.mean(g) = d0 - (d0 + 0.4) / (1.0 + std::exp(-(a - thr) / 0.5));
    c.model.std(g) = sd0 + 0.05 * a * nn::Uniform(0.5, 1.5, &rng);
  }
  c.model.objective_scale = c.model.grid;
  const int n = 3 + static_cast<int>(nn::Uniform(0.0, 8.0, &rng));
  for (int k = 0; k < n; ++k) {
    const double a = k < 3 ? 0.5 * k : 0.05 * std::floor(nn::Uniform(0.0, 60.0, &rng));
    c.history.push_back({a, c.model.mean(static_cast<int>(std::lround(a / 0.05))) +
                                0.3 * nn::StandardNormal(&rng)});
  }
  c.history[0].outcome = std::abs(c.history[0].outcome);  // a safe anchor exists
  c.limits.threshold = 0.0;
  c.limits.epsilon = nn::Uniform(0.02, 0.3, &rng);
  c.limits.hard_min = 0.0;
  c.limits.hard_max = nn::Uniform(1.5, 4.0, &rng);
  c.limits.max_step = nn::Uniform(0.3, 2.0, &rng);
  if (declared) {
    const double u = nn::Uniform(0.0, 3.0, &rng);
    if (u < 2.0) c.limits.declared_safe = {0.0, 0.5, 1.0};
    if (u >= 1.0) c.limits.declared_safe_below = 0.05 * std::floor(nn::Uniform(0.0, 50.0, &rng));
  }
  return c;
}

// The brute-force cross-check of the encoding: CBC solves the MILP from scratch (the default, no
// incumbent) for every candidate-input layout of MetaQueryInputs (1, 3 and 5 inputs), and its
// optimum must equal exact enumeration; with the enumeration's incumbent as a cutoff too.
class MetaMilpAgreement : public ::testing::TestWithParam<int> {};

TEST_P(MetaMilpAgreement, MilpAgreesWithEnumerationOnRandomNetsAndHistories) {
  const int query_size = GetParam();
  int usable = 0;
  for (std::uint64_t s = 0; s < 40; ++s) {
    const auto net = RandomNet(100 + s + 1000 * static_cast<std::uint64_t>(query_size), query_size);
    const Case c = RandomCase(7000 + s, /*declared=*/s % 2 == 1);
    const double lambda1 = s % 4 == 0 ? 0.3 : (s % 4 == 1 ? 1.0 : (s % 4 == 2 ? 5.0 : 20.0));
    MetaPolicy policy(net, Opts(lambda1));  // the default: CBC from scratch
    const Proposal p = policy.Propose(c.history, c.model, c.limits, ProposeOptions{});
    MetaPolicy::Options with_incumbent = Opts(lambda1);
    with_incumbent.milp.grid_incumbent = true;
    const Proposal d =
        MetaPolicy(net, with_incumbent).Propose(c.history, c.model, c.limits, ProposeOptions{});
    EXPECT_EQ(d.status, p.status) << s;
    SafeSet safe;
    const GridSafetySpec spec = MetaDecisionSpec(c.history, c.model, c.limits, false, &safe);
    const GridSafetyTable table = EvaluateGridSafety(spec);
    EXPECT_EQ(table.allowed, safe.allowed) << "the MILP's table is the baselines' safe set";
    if (table.allowed.empty()) {
      EXPECT_EQ(p.status, ProposalStatus::kNoSafeSetting);
      continue;
    }
    ASSERT_EQ(p.status, ProposalStatus::kOk) << p.BriefReport();
    ASSERT_TRUE(p.milp.has_value());
    acquisition::HistoryEncoder::Workspace ws;
    const Eigen::VectorXd z = net->Encode(MetaHistorySteps(c.history, c.model), &ws);
    const Eigen::MatrixXd inputs = MetaQueryInputs(c.model, query_size);
    const MetaChoice e = ArgmaxMetaObjective(QOnGrid(*net, z, inputs), table, lambda1);
    ASSERT_TRUE(d.milp.has_value());
    EXPECT_NEAR(d.milp->objective, e.objective, 1e-6 * (1.0 + std::abs(e.objective)))
        << s << ": with the incumbent cutoff";
    // Same optimum value; the same point unless two points tie to solver tolerance.
    EXPECT_NEAR(p.milp->objective, e.objective, 1e-6 * (1.0 + std::abs(e.objective))) << s;
    EXPECT_NEAR(p.milp->q_bar, e.q_bar, 1e-9 * (1.0 + std::abs(e.q_bar)));
    if (p.grid_index != e.grid_index) {
      const double at_milp = lambda1 * (QOnGrid(*net, z, inputs)(p.grid_index) - e.q_bar) +
                             table.prob_safe(p.grid_index);
      EXPECT_NEAR(at_milp, e.objective, 1e-6 * (1.0 + std::abs(e.objective)));
    }
    // The policy's own enumeration mode (training's validation) gives the same optimum value.
    MetaPolicy::Options eo = Opts(lambda1);
    eo.enumerate = true;
    const Proposal q = MetaPolicy(net, eo).Propose(c.history, c.model, c.limits, ProposeOptions{});
    ASSERT_EQ(q.status, ProposalStatus::kOk);
    EXPECT_EQ(q.grid_index, e.grid_index);
    EXPECT_FALSE(q.milp.has_value());
    ++usable;
  }
  EXPECT_GE(usable, 30);
}

INSTANTIATE_TEST_SUITE_P(QueryInputs, MetaMilpAgreement, ::testing::Values(1, 3, 5));

TEST(MetaQueryInputsTest, ColumnsAreTheSettingAndThePosteriorThere) {
  const Case c = RandomCase(3);
  const Eigen::MatrixXd u1 = MetaQueryInputs(c.model, 1), u5 = MetaQueryInputs(c.model, 5);
  ASSERT_EQ(u1.rows(), 1);
  ASSERT_EQ(u5.rows(), 5);
  ASSERT_EQ(u5.cols(), c.model.size());
  for (int g = 0; g < c.model.size(); g += 7) {
    EXPECT_EQ(u1(0, g), c.model.grid(g));
    EXPECT_EQ(u5(1, g), c.model.mean(g));
    EXPECT_EQ(u5(2, g), c.model.std(g));
    EXPECT_DOUBLE_EQ(u5(3, g), c.model.grid(g) * c.model.mean(g));
    EXPECT_DOUBLE_EQ(u5(4, g), c.model.grid(g) * c.model.std(g));
  }
  EXPECT_TRUE(IsMetaQuerySize(3));
  EXPECT_FALSE(IsMetaQuerySize(2));
}

TEST(MetaPolicyTest, RespectsHardLimitsStepAndChanceAndFillsProvenance) {
  for (std::uint64_t s = 0; s < 20; ++s) {
    const auto net = RandomNet(300 + s);
    const Case c = RandomCase(9000 + s);
    MetaPolicy policy(net, Opts(10.0));
    const Proposal p =
        policy.Propose(c.history, c.model, c.limits, ProposeOptions{.want_lp_text = true});
    if (!p.IsUsable()) continue;
    const SafeSet safe = ComputeSafeSet(c.model, c.limits, c.history);
    EXPECT_TRUE(safe.IsAllowed(p.grid_index));
    EXPECT_LE(p.setting, c.limits.hard_max + 1e-12);
    EXPECT_LE(std::abs(p.setting - safe.last_safe), c.limits.max_step + 1e-9);
    EXPECT_GE(p.probability_safe, 1.0 - c.limits.epsilon - 1e-12);
    ASSERT_TRUE(p.milp.has_value());
    EXPECT_FALSE(p.milp->lp_text.empty());
    EXPECT_EQ(p.milp->solver_status, "optimal");
    EXPECT_GT(p.milp->binaries, 0);
    EXPECT_DOUBLE_EQ(p.milp->lambda1, 10.0);
  }
}

TEST(MetaPolicyTest, UnconstrainedDropsOnlyTheChanceFamily) {
  const auto net = RandomNet(5);
  Case c = RandomCase(11);
  c.model.mean.setConstant(-0.5);  // nothing is chance-safe
  c.history = {{0.0, 0.4}, {0.5, 0.3}, {1.0, 0.2}};
  c.limits.hard_max = 3.0;
  c.limits.max_step = 0.5;
  MetaPolicy constrained(net, MetaPolicy::Options{});
  const Proposal p = constrained.Propose(c.history, c.model, c.limits, ProposeOptions{});
  EXPECT_EQ(p.status, ProposalStatus::kNoSafeSetting);
  EXPECT_EQ(p.reason, "chance");
  EXPECT_FALSE(p.message.empty());
  MetaPolicy unconstrained(net, Opts(1.0, true));
  const Proposal u = unconstrained.Propose(c.history, c.model, c.limits, ProposeOptions{});
  ASSERT_EQ(u.status, ProposalStatus::kOk) << u.BriefReport();
  EXPECT_LE(u.setting, 1.5 + 1e-9);  // still within max_step of the last safe setting (1.0)
  EXPECT_GE(u.setting, 0.5 - 1e-9);
}

TEST(MetaPolicyTest, FailsClosedWithoutASafeAnchorOrWithinEmptyLimits) {
  const auto net = RandomNet(6);
  Case c = RandomCase(12);
  History unsafe_only = {{0.0, -0.2}, {0.5, -0.1}};
  MetaPolicy policy(net, MetaPolicy::Options{});
  Proposal p = policy.Propose(unsafe_only, c.model, c.limits, ProposeOptions{});
  EXPECT_EQ(p.status, ProposalStatus::kNoSafeSetting);
  EXPECT_EQ(p.reason, "no_safe_anchor");
  EXPECT_FALSE(p.milp.has_value()) << "no MILP is solved, no fallback is taken";
  // Hard limits that exclude every grid point.
  c.limits.hard_min = 4.5;
  c.limits.hard_max = 5.0;
  p = policy.Propose(c.history, c.model, c.limits, ProposeOptions{});
  EXPECT_EQ(p.status, ProposalStatus::kNoSafeSetting);
  EXPECT_NE(p.reason.find("hard_limit"), std::string::npos) << p.reason;
  EXPECT_EQ(p.grid_index, -1);
  // Invalid input is reported as such.
  c.limits.epsilon = 0.9;
  p = policy.Propose(c.history, c.model, c.limits, ProposeOptions{});
  EXPECT_EQ(p.status, ProposalStatus::kInvalidInput);
}

TEST(MetaPolicyTest, HistoryStepsUseTheCurrentModelInterpolated) {
  Case c = RandomCase(13);
  c.history = {{0.0, 0.5}, {0.525, 0.1}};
  const Eigen::MatrixXd s = MetaHistorySteps(c.history, c.model);
  ASSERT_EQ(s.rows(), 4);
  ASSERT_EQ(s.cols(), 2);
  EXPECT_DOUBLE_EQ(s(0, 1), 0.525);
  EXPECT_DOUBLE_EQ(s(1, 1), 0.1);
  EXPECT_NEAR(s(2, 0), c.model.mean(0), 1e-15);
  EXPECT_NEAR(s(2, 1), 0.5 * (c.model.mean(10) + c.model.mean(11)), 1e-12);
  EXPECT_NEAR(s(3, 1), 0.5 * (c.model.std(10) + c.model.std(11)), 1e-12);
}

}  // namespace
}  // namespace safetune::policy
