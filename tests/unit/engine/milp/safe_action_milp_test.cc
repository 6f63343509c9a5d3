#include "engine/milp/safe_action_milp.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "engine/milp/cbc_solver.h"
#include "engine/milp/milp_bench.h"
#include "engine/safety/normal.h"
#include "tests/testing/chance_problems.h"

namespace safetune {
namespace {

GridSafetySpec RandomGrid(std::mt19937_64* rng) {
  std::uniform_real_distribution<double> U(0.0, 1.0);
  GridSafetySpec s;
  const int G = 41;
  s.grid = Eigen::VectorXd::LinSpaced(G, 0.0, 2.0);
  const double c = 0.6 + 1.2 * U(*rng), w = 0.2 + 0.4 * U(*rng);
  s.mu.resize(G);
  s.sigma.resize(G);
  for (int g = 0; g < G; ++g) {
    s.mu(g) = 1.0 / (1.0 + std::exp((s.grid(g) - c) / w));
    s.sigma(g) = 0.03 + 0.1 * U(*rng);
  }
  s.threshold = 0.3;
  s.epsilon = 0.02 + 0.2 * U(*rng);
  s.hard_max = 1.5 + 0.5 * U(*rng);
  s.last_safe = 0.1 * std::floor(6.0 * U(*rng));
  s.max_step = 0.3 + 0.7 * U(*rng);
  return s;
}

// 11 points on [0, 1], all safe with certainty (μ 1, σ 0.1 against threshold 0).
GridSafetySpec SmallSafeGrid() {
  GridSafetySpec s;
  s.grid = Eigen::VectorXd::LinSpaced(11, 0.0, 1.0);
  s.mu = Eigen::VectorXd::Ones(11);
  s.sigma = Eigen::VectorXd::Constant(11, 0.1);
  return s;
}

// 200 random Q-networks, 1-D grid: the MILP optimum, solved by CBC from scratch (no incumbent),
// equals exact enumeration of the grid.
TEST(ProposeGridSetting, EqualsEnumerationOn200RandomNetworks) {
  CbcMilpSolver cbc;
  SafeMilpOptions opt;
  opt.grid_incumbent = false;
  std::mt19937_64 rng(2024);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  int feasible = 0;
  for (int i = 0; i < 200; ++i) {
    const ReluNetwork net = RandomQNetwork(1, {16, 16}, 8, 10000 + i);
    const GridSafetySpec s = RandomGrid(&rng);
    const double lambda1 = 0.5 + 2.5 * U(rng);
    const GridProposal p = ProposeGridSetting(net, s, lambda1, cbc, opt);
    const GridSafetyTable t = EvaluateGridSafety(s);
    if (t.allowed.empty()) {
      EXPECT_EQ(p.status, ProposalStatus::kInfeasible) << i;
      EXPECT_FALSE(p.binding.empty());
      continue;
    }
    ++feasible;
    ASSERT_EQ(p.status, ProposalStatus::kOptimal) << i << ": " << p.BriefReport();
    double q_bar = 0.0, best = -1e300;
    Eigen::VectorXd a(1);
    for (int g : t.allowed) {
      a(0) = s.grid(g);
      q_bar += net.Evaluate(a) / static_cast<double>(t.allowed.size());
    }
    for (int g : t.allowed) {
      a(0) = s.grid(g);
      best = std::max(best, lambda1 * (net.Evaluate(a) - q_bar) + t.prob_safe(g));
    }
    EXPECT_NEAR(p.q_bar, q_bar, 1e-12);
    EXPECT_NEAR(p.objective, best, 1e-6) << i;
    EXPECT_TRUE(t.chance_ok[p.grid_index] && t.hard_ok[p.grid_index] && t.step_ok[p.grid_index]);
    EXPECT_LE(p.setting, s.hard_max);
    EXPECT_LE(std::abs(p.setting - s.last_safe), s.max_step + 1e-12);
  }
  EXPECT_GT(feasible, 150);
}

// Networks over several per-grid-point inputs (a setting and features of a model there): the
// MILP, from scratch and with the default incumbent cutoff, equals brute-force enumeration; only
// allowed points get a binary.
TEST(ProposeGridSetting, MultiInputGridEqualsEnumeration) {
  CbcMilpSolver cbc;
  std::mt19937_64 rng(77);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  int feasible = 0;
  for (int i = 0; i < 60; ++i) {
    const int n_in = 2 + i % 4;
    const ReluNetwork net = RandomQNetwork(n_in, {16, 16}, 8, 20000 + i);
    const GridSafetySpec s = RandomGrid(&rng);
    const int G = static_cast<int>(s.grid.size());
    Eigen::MatrixXd inputs(n_in, G);
    inputs.row(0) = s.grid.transpose();
    for (int r = 1; r < n_in; ++r)
      for (int g = 0; g < G; ++g) inputs(r, g) = 2.0 * U(rng) - 1.0;
    const double lambda1 = 0.5 + 2.5 * U(rng);
    const GridSafetyTable t = EvaluateGridSafety(s);
    double q_bar = 0.0, best = -1e300;
    for (int g : t.allowed)
      q_bar += net.Evaluate(inputs.col(g)) / static_cast<double>(t.allowed.size());
    for (int g : t.allowed)
      best = std::max(best, lambda1 * (net.Evaluate(inputs.col(g)) - q_bar) + t.prob_safe(g));
    for (bool incumbent : {false, true}) {
      SafeMilpOptions opt = GridMilpDefaults();
      opt.grid_incumbent = incumbent;
      const GridProposal p = ProposeGridSetting(net, s, inputs, lambda1, cbc, opt);
      if (t.allowed.empty()) {
        EXPECT_EQ(p.status, ProposalStatus::kInfeasible) << i;
        continue;
      }
      ASSERT_EQ(p.status, ProposalStatus::kOptimal) << i << ": " << p.BriefReport();
      EXPECT_NEAR(p.q_bar, q_bar, 1e-12);
      EXPECT_NEAR(p.objective, best, 1e-6) << i << " incumbent=" << incumbent;
      EXPECT_EQ(p.num_binaries, static_cast<int>(t.allowed.size()));
      EXPECT_TRUE(t.chance_ok[p.grid_index] && t.hard_ok[p.grid_index] && t.step_ok[p.grid_index]);
    }
    if (!t.allowed.empty()) ++feasible;
  }
  EXPECT_GT(feasible, 40);
}

TEST(ProposeGridSetting, RejectsInputsOfTheWrongShape) {
  CbcMilpSolver cbc;
  GridSafetySpec s = SmallSafeGrid();
  const ReluNetwork net = RandomQNetwork(3, {8}, 2, 6);
  GridProposal p =
      ProposeGridSetting(net, s, Eigen::MatrixXd::Zero(3, 10), 1.0, cbc, SafeMilpOptions{});
  EXPECT_EQ(p.status, ProposalStatus::kInvalidInput);
  EXPECT_NE(p.message.find("one column per grid point"), std::string::npos) << p.message;
  Eigen::MatrixXd bad = Eigen::MatrixXd::Zero(3, 11);
  bad(1, 4) = std::nan("");
  p = ProposeGridSetting(net, s, bad, 1.0, cbc, SafeMilpOptions{});
  EXPECT_EQ(p.status, ProposalStatus::kInvalidInput);
  EXPECT_NE(p.message.find("finite"), std::string::npos) << p.message;
}

double PatternSearch(const ReluNetwork& net, const ActionLimits& lim, Eigen::VectorXd x,
                     double q_bar) {
  double f = net.Evaluate(x) - q_bar;
  double step = 0.02;
  while (step > 1e-9) {
    bool improved = false;
    for (int j = 0; j < x.size(); ++j) {
      for (double d : {step, -step}) {
        Eigen::VectorXd y = x;
        y(j) = std::clamp(y(j) + d, lim.lower(j % lim.num_controls()),
                          lim.upper(j % lim.num_controls()));
        if (ActionLimitsViolation(lim, y, nullptr) > 0.0) continue;
        const double g = net.Evaluate(y) - q_bar;
        if (g > f) {
          f = g;
          x = y;
          improved = true;
        }
      }
    }
    if (!improved) step *= 0.5;
  }
  return f;
}

// 200 random Q-networks, continuous 2-D box: the MILP optimum is >= the best of a fine grid
// refined by pattern search (minus 1e-6), and the brute force finds the same value.
TEST(ProposeActionSequence, MatchesFineGridIn2dOn200RandomNetworks) {
  CbcMilpSolver cbc;
  SafeMilpOptions opt;
  opt.q_bar_samples = 64;
  opt.incumbent_samples = 64;
  double worst_gap = 0.0;
  for (int i = 0; i < 200; ++i) {
    const ReluNetwork net = RandomQNetwork(2, {8, 8}, 4, 20000 + i);
    ActionLimits lim;
    lim.lower = Eigen::Vector2d(-1.0, -1.0);
    lim.upper = Eigen::Vector2d(1.0, 1.0);
    if (i % 2 == 1) {
      lim.last_safe = Eigen::Vector2d(0.3, -0.2);
      lim.max_step = Eigen::Vector2d(0.5, 0.8);
    }
    const SequenceProposal p = ProposeActionSequence(net, lim, nullptr, 1.0, cbc, opt);
    ASSERT_EQ(p.status, ProposalStatus::kOptimal) << i << ": " << p.BriefReport();
    EXPECT_NEAR(p.q, net.Evaluate(p.action), 1e-12);
    EXPECT_LE(ActionLimitsViolation(lim, p.action, nullptr), 1e-9);
    // Fine grid over the feasible box, then pattern search from the 3 best grid points.
    const int n = 101;
    std::vector<std::pair<double, Eigen::VectorXd>> top;
    for (int a = 0; a < n; ++a) {
      for (int b = 0; b < n; ++b) {
        Eigen::VectorXd u(2);
        u(0) = -1.0 + 2.0 * a / (n - 1);
        u(1) = -1.0 + 2.0 * b / (n - 1);
        if (ActionLimitsViolation(lim, u, nullptr) > 0.0) continue;
        top.push_back({net.Evaluate(u) - p.q_bar, u});
      }
    }
    std::partial_sort(top.begin(), top.begin() + 3, top.end(),
                      [](const auto& x, const auto& y) { return x.first > y.first; });
    double best = top[0].first;
    for (int k = 0; k < 3; ++k)
      best = std::max(best, PatternSearch(net, lim, top[k].second, p.q_bar));
    EXPECT_GE(p.objective, best - 1e-6) << i;
    worst_gap = std::max(worst_gap, p.objective - best);
  }
  // Brute force finds the same optimum in (almost) every case: a documented sanity bound.
  EXPECT_LT(worst_gap, 0.05);
}

// Random feasible samples of the constrained set (box, rates, max step, linear rows, chance).
double SamplingBound(const ReluNetwork& net, const ActionLimits& lim,
                     const LinearizedChanceSpec* chance, double q_bar, int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  double best = -1e300;
  Eigen::VectorXd U;
  for (int i = 0; i < n; ++i) {
    if (!SampleWithinLimits(lim, &rng, &U)) break;
    if (lim.A.rows() > 0 && (lim.A * U - lim.c).maxCoeff() > 0.0) continue;
    double reward = -1e300;
    if (chance == nullptr) {
      reward = 0.0;
    } else {
      for (double p : chance->confidence_levels)
        if (chance->Margin(U, p, nullptr) >= 0.0)
          reward = std::max(reward, chance->lambda * NormalQuantile(p));
      if (reward == -1e300) continue;
    }
    best = std::max(best, net.Evaluate(U) - q_bar + reward);
  }
  return best;
}

TEST(ProposeActionSequence, BeatsOneHundredThousandSamplesIn4d) {
  CbcMilpSolver cbc;
  SafeMilpOptions opt;
  for (int i = 0; i < 4; ++i) {
    const ReluNetwork net = RandomQNetwork(4, {16, 16}, 8, 30000 + i);
    ActionLimits lim;
    lim.lower = -Eigen::VectorXd::Ones(4);
    lim.upper = Eigen::VectorXd::Ones(4);
    lim.last_safe = Eigen::VectorXd::Constant(4, 0.2);
    lim.max_step = Eigen::VectorXd::Constant(4, 0.9);
    lim.A = Eigen::MatrixXd::Ones(1, 4);
    lim.c = Eigen::VectorXd::Constant(1, 0.5);
    const SequenceProposal p = ProposeActionSequence(net, lim, nullptr, 1.0, cbc, opt);
    ASSERT_EQ(p.status, ProposalStatus::kOptimal) << p.BriefReport();
    const double bound = SamplingBound(net, lim, nullptr, p.q_bar, 100000, 31000 + i);
    EXPECT_GE(p.objective, bound - 1e-9) << i;
    EXPECT_LE(ActionLimitsViolation(lim, p.action, nullptr), 1e-9);
  }
}

LinearizedChanceSpec AircraftLikeChance(int nu, double eps, std::mt19937_64* rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  LinearizedChanceSpec s;
  const int nx = 4;
  s.A_bar = Eigen::MatrixXd::Identity(nx, nx);
  s.sigma_A = Eigen::MatrixXd::Constant(nx, nx, 0.01);
  s.B_bar.resize(nx, nu);
  s.sigma_B.resize(nx, nu);
  for (Eigen::Index i = 0; i < s.B_bar.size(); ++i) {
    s.B_bar.data()[i] = 0.3 * n01(*rng);
    s.sigma_B.data()[i] = 0.02 + 0.03 * std::abs(n01(*rng));
  }
  s.x_t = Eigen::VectorXd::Zero(nx);
  for (int d = 0; d < nx; ++d) s.x_t(d) = 0.2 * n01(*rng);
  s.x_ref = Eigen::VectorXd::Zero(nx);
  s.radius = Eigen::VectorXd::Constant(nx, std::numeric_limits<double>::infinity());
  s.radius(0) = s.radius(2) = 0.6;
  s.epsilon = Eigen::VectorXd::Constant(nx, eps);
  s.lambda = 0.2;
  return s;
}

// 8-D (two aircraft steps of 4 controls): rates, chance constraints with confidence levels at
// several ε; the MILP beats 10⁵ feasible samples and its answer is safe by Monte Carlo.
TEST(ProposeActionSequence, BeatsSamplesAndIsSafeIn8dWithChanceConstraints) {
  CbcMilpSolver cbc;
  SafeMilpOptions opt;
  std::mt19937_64 rng(8);
  const double eps_list[] = {0.05, 0.2, 0.4};
  for (int i = 0; i < 3; ++i) {
    const ReluNetwork net = RandomQNetwork(8, {12, 12}, 8, 40000 + i);
    ActionLimits lim;
    lim.steps = 2;
    lim.lower = -Eigen::VectorXd::Ones(4);
    lim.upper = Eigen::VectorXd::Ones(4);
    lim.max_rate = Eigen::VectorXd::Constant(4, 0.5);
    lim.previous = Eigen::VectorXd::Zero(4);
    const LinearizedChanceSpec c = AircraftLikeChance(8, eps_list[i], &rng);
    const SequenceProposal p = ProposeActionSequence(net, lim, &c, 1.0, cbc, opt);
    ASSERT_EQ(p.status, ProposalStatus::kOptimal) << p.BriefReport();
    const double bound = SamplingBound(net, lim, &c, p.q_bar, 100000, 41000 + i);
    EXPECT_GE(p.objective, bound - 1e-9) << i;
    EXPECT_GE(c.Margin(p.action, p.confidence_level, nullptr), -1e-7);
    const double target = std::max(p.confidence_level, 1.0 - eps_list[i]);
    for (int d : {0, 2}) {
      const double mc = fixtures::MonteCarloChanceProbability(c, p.action, d, 50000, &rng);
      EXPECT_GE(mc, target - 4 * std::sqrt(target * (1 - target) / 5e4)) << i << " " << d;
    }
  }
}

// A backend stopped by its time limit before it found any solution (what CBC reports when the
// limit falls inside the root, deterministically here).
class TimeLimitWithoutSolution final : public MilpSolver {
 public:
  std::string name() const override { return "time_limit"; }
  MilpResult Solve(const MilpModel&, const Options&) const override {
    MilpResult r;
    r.model_status = MilpModelStatus::kTimeLimit;
    r.message = "time limit before any solution was found";
    return r;
  }
};

// Input-domain splitting and the warm start are exact: on random networks, with a box, rates,
// a max step and chance constraints, the optimum over the sub-boxes equals the one MILP over the
// whole domain, with and without a sampled incumbent (which decides the order of the sub-boxes
// and whether CBC gets a first solution).
TEST(ProposeActionSequence, DomainSplittingAndWarmStartKeepTheOptimum) {
  CbcMilpSolver cbc;
  std::mt19937_64 rng(77);
  for (int i = 0; i < 24; ++i) {
    const bool seq = i % 3 == 2;
    const int dim = seq ? 4 : 3;
    const ReluNetwork net = RandomQNetwork(dim, {10, 10}, 4, 50000 + i);
    ActionLimits lim;
    lim.steps = seq ? 2 : 1;
    lim.lower = -Eigen::VectorXd::Ones(seq ? 2 : 3);
    lim.upper = Eigen::VectorXd::Ones(seq ? 2 : 3);
    if (seq) lim.max_rate = Eigen::VectorXd::Constant(2, 0.5);
    if (i % 3 == 1) {
      lim.last_safe = Eigen::VectorXd::Constant(3, 0.2);
      lim.max_step = Eigen::VectorXd::Constant(3, 0.7);
    }
    LinearizedChanceSpec c;
    if (seq) c = AircraftLikeChance(dim, 0.2, &rng);
    const LinearizedChanceSpec* chance = seq ? &c : nullptr;
    SafeMilpOptions plain;
    if (i % 2 == 1) plain.incumbent_samples = 0;
    const SequenceProposal ref = ProposeActionSequence(net, lim, chance, 1.0, cbc, plain);
    ASSERT_EQ(ref.status, ProposalStatus::kOptimal) << i << ": " << ref.BriefReport();
    for (int depth : {0, 1, 3}) {
      SafeMilpOptions o = plain;
      o.domain_split_depth = depth;
      o.warm_start = depth != 1;
      const SequenceProposal p = ProposeActionSequence(net, lim, chance, 1.0, cbc, o);
      ASSERT_EQ(p.status, ProposalStatus::kOptimal)
          << i << " depth " << depth << ": " << p.BriefReport();
      EXPECT_TRUE(p.IsUsable());
      EXPECT_EQ(p.domain_boxes, depth == 0 ? 1 : 1 << depth) << i;
      EXPECT_NEAR(p.objective, ref.objective, 1e-7 * (1.0 + std::abs(ref.objective)))
          << i << " depth " << depth;
      EXPECT_NEAR(p.q, net.Evaluate(p.action), 1e-12);
      EXPECT_LE(ActionLimitsViolation(lim, p.action, nullptr), 1e-6);
      if (chance != nullptr) {
        EXPECT_GE(c.Margin(p.action, p.confidence_level, nullptr), -1e-6);
      }
    }
  }
}

// Splitting keeps the fail-closed paths: a contradictory request is still infeasible with the
// family named, and a time limit without any verified action is not usable.
TEST(ProposeActionSequence, DomainSplittingKeepsInfeasibilityAndTimeLimits) {
  CbcMilpSolver cbc;
  const ReluNetwork net = RandomQNetwork(4, {8, 8}, 2, 2);
  ActionLimits lim;
  lim.lower = -Eigen::VectorXd::Ones(4);
  lim.upper = Eigen::VectorXd::Ones(4);
  lim.A = Eigen::MatrixXd::Ones(1, 4);
  lim.c = Eigen::VectorXd::Constant(1, -5.0);
  SafeMilpOptions o;
  o.domain_split_depth = 2;
  const SequenceProposal p = ProposeActionSequence(net, lim, nullptr, 1.0, cbc, o);
  EXPECT_EQ(p.status, ProposalStatus::kInfeasible) << p.BriefReport();
  EXPECT_EQ(p.binding, "hard_limit");
  lim.A.resize(0, 4);
  lim.c.resize(0);
  o.incumbent_samples = 0;
  o.local_search_evaluations = 0;
  const SequenceProposal t =
      ProposeActionSequence(net, lim, nullptr, 1.0, TimeLimitWithoutSolution(), o);
  EXPECT_EQ(t.status, ProposalStatus::kTimeLimit) << t.BriefReport();
  EXPECT_FALSE(t.IsUsable());
}

TEST(ProposeGridSetting, InfeasibleNamesTheFamily) {
  CbcMilpSolver cbc;
  GridSafetySpec s;
  s.grid = Eigen::VectorXd::LinSpaced(21, 0.0, 2.0);
  s.mu = 1.0 - 1.0 * s.grid.array();
  s.sigma = Eigen::VectorXd::Constant(21, 0.05);
  s.threshold = 0.5;
  s.last_safe = 1.8;
  s.max_step = 0.2;
  const GridProposal p =
      ProposeGridSetting(RandomQNetwork(1, {8}, 2, 1), s, 1.0, cbc, SafeMilpOptions{});
  EXPECT_EQ(p.status, ProposalStatus::kInfeasible);
  EXPECT_EQ(p.binding, "chance+max_step");
  EXPECT_EQ(p.message,
            "no grid point satisfies the chance constraint within max_step of the last safe "
            "setting; no setting is declared safe (safety.safe_settings is empty and "
            "safety.safe_below is null)");
  EXPECT_FALSE(p.IsUsable());
  // A declared-safe point within max_step is allowed without the chance constraint, and the
  // MILP picks it (its only binary), verified like any other answer.
  s.declared_safe.assign(21, 0);
  s.declared_safe[17] = 1;  // 1.7 V: within 0.2 of 1.8, far outside the certified range
  const GridProposal d =
      ProposeGridSetting(RandomQNetwork(1, {8}, 2, 1), s, 1.0, cbc, SafeMilpOptions{});
  ASSERT_TRUE(d.IsUsable()) << d.BriefReport();
  EXPECT_EQ(d.grid_index, 17);
  EXPECT_EQ(d.num_binaries, 1);
  EXPECT_LT(d.prob_safe, 0.5) << "the probability term keeps the model's probability";
}

TEST(ProposeActionSequence, InfeasibleNamesTheFamily) {
  CbcMilpSolver cbc;
  const ReluNetwork net = RandomQNetwork(4, {8, 8}, 2, 2);
  ActionLimits lim;
  lim.lower = -Eigen::VectorXd::Ones(4);
  lim.upper = Eigen::VectorXd::Ones(4);
  // Hard limits contradict each other: Σu <= −5 in [−1, 1]^4.
  ActionLimits bad = lim;
  bad.A = Eigen::MatrixXd::Ones(1, 4);
  bad.c = Eigen::VectorXd::Constant(1, -5.0);
  SequenceProposal p = ProposeActionSequence(net, bad, nullptr, 1.0, cbc, SafeMilpOptions{});
  EXPECT_EQ(p.status, ProposalStatus::kInfeasible) << p.BriefReport();
  EXPECT_EQ(p.binding, "hard_limit");
  // Chance constraint of dimension 1 cannot hold: the state starts far outside the radius.
  std::mt19937_64 rng(1);
  LinearizedChanceSpec c = AircraftLikeChance(4, 0.1, &rng);
  c.radius(1) = 0.1;
  c.x_t(1) = 5.0;
  p = ProposeActionSequence(net, lim, &c, 1.0, cbc, SafeMilpOptions{});
  EXPECT_EQ(p.status, ProposalStatus::kInfeasible) << p.BriefReport();
  EXPECT_EQ(p.binding, "chance");
  EXPECT_NE(p.message.find("dimension(s) 1"), std::string::npos) << p.message;
}

TEST(ProposeActionSequence, TimeLimitReturnsAVerifiedFeasibleAction) {
  CbcMilpSolver cbc;
  SafeMilpOptions opt;
  opt.solver.time_limit_seconds = 0.05;
  opt.lp_bound_tightening = false;
  const ReluNetwork net = RandomQNetwork(8, {64, 64}, 16, 4242);
  ActionLimits lim;
  lim.steps = 2;
  lim.lower = -Eigen::VectorXd::Ones(4);
  lim.upper = Eigen::VectorXd::Ones(4);
  const SequenceProposal p = ProposeActionSequence(net, lim, nullptr, 1.0, cbc, opt);
  ASSERT_EQ(p.status, ProposalStatus::kTimeLimit) << p.BriefReport();
  EXPECT_TRUE(p.IsUsable());
  EXPECT_LE(ActionLimitsViolation(lim, p.action, nullptr), 1e-9);
  EXPECT_NEAR(p.q, net.Evaluate(p.action), 1e-12);
}

// A backend whose answer is corrupted: the verification must catch it (fail closed).
class CorruptingSolver final : public MilpSolver {
 public:
  explicit CorruptingSolver(int column) : column_(column) {}
  std::string name() const override { return "corrupt"; }
  MilpResult Solve(const MilpModel& model, const Options& options) const override {
    MilpResult r = CbcMilpSolver().Solve(model, options);
    if (r.has_solution) r.x(column_) += 0.25;  // moves u (column 0) without the network
    return r;
  }

 private:
  int column_;
};

TEST(ProposeActionSequence, CorruptedSolverAnswerIsASolverError) {
  const ReluNetwork net = RandomQNetwork(2, {8, 8}, 2, 5);
  ActionLimits lim;
  lim.lower = -Eigen::VectorXd::Ones(2);
  lim.upper = Eigen::VectorXd::Ones(2);
  SafeMilpOptions opt;
  opt.incumbent_samples = 0;  // CBC's own answer is used
  const SequenceProposal p =
      ProposeActionSequence(net, lim, nullptr, 1.0, CorruptingSolver(0), opt);
  EXPECT_EQ(p.status, ProposalStatus::kSolverError) << p.BriefReport();
  EXPECT_NE(p.message.find("verification"), std::string::npos) << p.message;
  EXPECT_FALSE(p.IsUsable());
}

TEST(ProposeGridSetting, CorruptedSolverAnswerIsASolverError) {
  GridSafetySpec s = SmallSafeGrid();
  const GridProposal p = ProposeGridSetting(RandomQNetwork(1, {8, 8}, 2, 6), s, 1.0,
                                            CorruptingSolver(0), SafeMilpOptions{});
  EXPECT_EQ(p.status, ProposalStatus::kSolverError) << p.BriefReport();
}

// A time-limited solve is usable with a verified incumbent (the best sampled action) and not
// usable without one: until this test, IsUsable() was true for every kTimeLimit.
TEST(SequenceProposal, IsUsableOnATimeLimitOnlyWithAVerifiedIncumbent) {
  const ReluNetwork net = RandomQNetwork(4, {8, 8}, 2, 7);
  ActionLimits lim;
  lim.lower = -Eigen::VectorXd::Ones(4);
  lim.upper = Eigen::VectorXd::Ones(4);
  SafeMilpOptions opt;
  const SequenceProposal with =
      ProposeActionSequence(net, lim, nullptr, 1.0, TimeLimitWithoutSolution(), opt);
  EXPECT_EQ(with.status, ProposalStatus::kTimeLimit) << with.BriefReport();
  EXPECT_TRUE(with.verified);
  EXPECT_TRUE(with.IsUsable());
  ASSERT_EQ(with.action.size(), 4);
  EXPECT_LE(ActionLimitsViolation(lim, with.action, nullptr), 1e-9);
  EXPECT_NEAR(with.q, net.Evaluate(with.action), 1e-12);

  opt.incumbent_samples = 0;
  opt.local_search_evaluations = 0;
  const SequenceProposal without =
      ProposeActionSequence(net, lim, nullptr, 1.0, TimeLimitWithoutSolution(), opt);
  EXPECT_EQ(without.status, ProposalStatus::kTimeLimit) << without.BriefReport();
  EXPECT_FALSE(without.verified);
  EXPECT_FALSE(without.IsUsable());
  EXPECT_EQ(without.action.size(), 0);
}

// The binding families of a grid answer use the table's own safety test: a declared-safe
// neighbour is safe even where the chance constraint fails there, so only max_step binds.
TEST(ProposeGridSetting, BindingCountsADeclaredNeighbourAsSafe) {
  CbcMilpSolver cbc;
  GridSafetySpec s;
  s.grid = Eigen::VectorXd::LinSpaced(11, 0.0, 1.0);
  s.mu = Eigen::VectorXd::Zero(11);
  s.mu.head(6).setOnes();  // certified up to 0.5 V
  s.sigma = Eigen::VectorXd::Constant(11, 0.1);
  s.threshold = 0.5;
  s.last_safe = 0.5;
  s.max_step = 0.05;  // only 0.5 V itself is within the step
  s.declared_safe.assign(11, 0);
  s.declared_safe[6] = 1;  // 0.6 V: declared, not certified
  const GridSafetyTable t = EvaluateGridSafety(s);
  ASSERT_FALSE(t.chance_ok[6]);
  ASSERT_TRUE(t.IsSafe(6));
  const GridProposal p =
      ProposeGridSetting(RandomQNetwork(1, {8}, 2, 3), s, 1.0, cbc, SafeMilpOptions{});
  ASSERT_TRUE(p.IsUsable()) << p.BriefReport();
  EXPECT_EQ(p.grid_index, 5);
  EXPECT_EQ(p.binding, "max_step");
}

TEST(ProposeGridSetting, RejectsInvalidRequests) {
  CbcMilpSolver cbc;
  GridSafetySpec s = SmallSafeGrid();
  GridProposal p = ProposeGridSetting(RandomQNetwork(2, {8}, 2, 6), s, 1.0, cbc, SafeMilpOptions{});
  EXPECT_EQ(p.status, ProposalStatus::kInvalidInput);
  s.sigma(0) = -1.0;
  p = ProposeGridSetting(RandomQNetwork(1, {8}, 2, 6), s, 1.0, cbc, SafeMilpOptions{});
  EXPECT_EQ(p.status, ProposalStatus::kInvalidInput);
  EXPECT_NE(p.message.find("sigma"), std::string::npos);
}

}  // namespace
}  // namespace safetune
