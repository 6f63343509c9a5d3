#include "engine/milp/relu_encoding.h"

#include <random>

#include <gtest/gtest.h>

#include "engine/milp/cbc_solver.h"
#include "engine/milp/milp_bench.h"

namespace safetune {
namespace {

struct Built {
  MilpModel model;
  std::vector<int> u;
  ReluEncoding enc;
  ReluEncodingSummary summary;
};

Built Build(const ReluNetwork& net, double box, bool lp, bool with_row) {
  Built b;
  for (int j = 0; j < net.input_size(); ++j)
    b.u.push_back(b.model.AddVariable(-box, box, false, "u" + std::to_string(j)));
  if (with_row) {
    std::vector<std::pair<int, double>> t;
    for (int c : b.u) t.push_back({c, 1.0});
    b.model.AddRow(t, -kMilpInfinity, 0.3 * box, "sum_u");
  }
  ReluEncodingOptions o;
  o.lp_bound_tightening = lp;
  b.summary = EncodeReluNetwork(net, b.u, o, &b.model, &b.enc);
  return b;
}

void SetQObjective(double sign, Built* b) {
  for (const auto& [j, c] : b->enc.output_terms) b->model.AddCost(j, sign * c);
  b->model.set_objective_offset(sign * b->enc.output_constant);
}

TEST(ReluEncoding, BoundsContainEveryReachablePreActivation) {
  std::mt19937_64 rng(1);
  for (int seed = 0; seed < 10; ++seed) {
    const ReluNetwork net = RandomQNetwork(3, {16, 16}, 8, seed);
    for (bool with_row : {false, true}) {
      const Built b = Build(net, 1.0, true, with_row);
      ASSERT_TRUE(b.summary.IsUsable()) << b.summary.message;
      std::uniform_real_distribution<double> U(-1.0, 1.0);
      for (int i = 0; i < 2000; ++i) {
        Eigen::VectorXd u(3);
        for (int j = 0; j < 3; ++j) u(j) = U(rng);
        if (with_row && u.sum() > 0.3) continue;
        const std::vector<Eigen::VectorXd> pre = net.HiddenPreActivations(u);
        for (std::size_t k = 0; k < pre.size(); ++k) {
          EXPECT_TRUE((pre[k].array() >= b.enc.lower[k].array()).all()) << seed << " " << k;
          EXPECT_TRUE((pre[k].array() <= b.enc.upper[k].array()).all()) << seed << " " << k;
        }
      }
    }
  }
}

TEST(ReluEncoding, LpTighteningNeverLoosensAndRemovesBinaries) {
  int ia_total = 0, lp_total = 0;
  for (int seed = 0; seed < 10; ++seed) {
    const ReluNetwork net = RandomQNetwork(4, {32, 32}, 16, 100 + seed);
    const Built ia = Build(net, 1.0, false, false);
    const Built lp = Build(net, 1.0, true, false);
    for (std::size_t k = 0; k < ia.enc.lower.size(); ++k) {
      EXPECT_TRUE((lp.enc.lower[k].array() >= ia.enc.lower[k].array() - 1e-9).all());
      EXPECT_TRUE((lp.enc.upper[k].array() <= ia.enc.upper[k].array() + 1e-9).all());
    }
    ia_total += ia.summary.num_unstable;
    lp_total += lp.summary.num_unstable;
    EXPECT_EQ(lp.model.num_integer_variables(), lp.summary.num_unstable);
  }
  EXPECT_LT(lp_total, ia_total);
}

// With the inputs fixed, the encoding leaves exactly one value of Q: minimising and maximising Q
// both give the forward pass.
TEST(ReluEncoding, IsExactAtFixedInputs) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  CbcMilpSolver cbc;
  for (int seed = 0; seed < 12; ++seed) {
    const ReluNetwork net = RandomQNetwork(2, {12, 12}, 6, 200 + seed);
    for (double sign : {1.0, -1.0}) {
      Built b = Build(net, 1.0, true, false);
      SetQObjective(sign, &b);
      Eigen::VectorXd u(2);
      for (int j = 0; j < 2; ++j) {
        u(j) = U(rng);
        b.model.mutable_variable(b.u[j]).lower = u(j);
        b.model.mutable_variable(b.u[j]).upper = u(j);
      }
      const MilpResult r = cbc.Solve(b.model, MilpSolver::Options{});
      ASSERT_EQ(r.model_status, MilpModelStatus::kOptimal) << r.BriefReport();
      EXPECT_NEAR(sign * r.objective, net.Evaluate(u), 1e-7) << seed;
    }
  }
}

TEST(ReluEncoding, CompletedPointsAreFeasibleAndExact) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  for (int seed = 0; seed < 5; ++seed) {
    const ReluNetwork net = RandomQNetwork(3, {16, 16}, 8, 300 + seed);
    Built b = Build(net, 1.0, true, false);
    SetQObjective(-1.0, &b);
    for (int i = 0; i < 200; ++i) {
      Eigen::VectorXd u(3), x = Eigen::VectorXd::Zero(b.model.num_variables());
      for (int j = 0; j < 3; ++j) x(b.u[j]) = u(j) = U(rng);
      CompleteReluPoint(net, b.enc, u, &x);
      EXPECT_LE(b.model.MaxViolation(x, nullptr), 1e-9);
      EXPECT_NEAR(-b.model.Objective(x), net.Evaluate(u), 1e-12);
    }
  }
}

// Optimality-based tightening with an incumbent cutoff keeps the optimum.
TEST(ReluEncoding, CutoffTighteningKeepsTheOptimum) {
  CbcMilpSolver cbc;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  for (int seed = 0; seed < 6; ++seed) {
    const ReluNetwork net = RandomQNetwork(3, {16, 16}, 8, 400 + seed);
    Built plain = Build(net, 1.0, true, false);
    SetQObjective(-1.0, &plain);
    // Both solves must reach a proven optimum to be compared: the default 10 s wall limit ran out
    // under ASan + UBSan on a loaded machine (kTimeLimit), so the limit is no part of this test.
    MilpSolver::Options proven;
    proven.time_limit_seconds = 600.0;
    const MilpResult r0 = cbc.Solve(plain.model, proven);
    ASSERT_EQ(r0.model_status, MilpModelStatus::kOptimal);
    // Incumbent: best of 50 random points.
    double best = -1e300;
    for (int i = 0; i < 50; ++i) {
      Eigen::VectorXd u(3);
      for (int j = 0; j < 3; ++j) u(j) = U(rng);
      best = std::max(best, net.Evaluate(u));
    }
    Built cut = Build(net, 1.0, true, false);
    SetQObjective(-1.0, &cut);
    std::vector<std::pair<int, double>> obj;
    for (int j = 0; j < cut.model.num_variables(); ++j)
      if (cut.model.variable(j).cost != 0.0) obj.push_back({j, cut.model.variable(j).cost});
    cut.model.AddRow(obj, -kMilpInfinity, -best + 1e-7 - cut.model.objective_offset(), "cutoff");
    const ReluEncodingSummary t = TightenReluEncodingWithCutoff(net, 2, &cut.model, &cut.enc);
    EXPECT_LE(t.num_unstable, cut.summary.num_unstable);
    const MilpResult r1 = cbc.Solve(cut.model, proven);
    ASSERT_EQ(r1.model_status, MilpModelStatus::kOptimal) << r1.BriefReport();
    EXPECT_NEAR(r1.objective, r0.objective, 1e-7) << seed;
    Eigen::VectorXd u(3);
    for (int j = 0; j < 3; ++j) u(j) = r1.x(cut.u[j]);
    EXPECT_NEAR(-r1.objective, net.Evaluate(u), 1e-7);
  }
}

TEST(ReluEncoding, RejectsBadInput) {
  const ReluNetwork net = RandomQNetwork(2, {4}, 0, 1);
  MilpModel m;
  int a = m.AddVariable(-1, 1, false, "a");
  ReluEncoding enc;
  EXPECT_EQ(EncodeReluNetwork(net, {a}, ReluEncodingOptions{}, &m, &enc).status,
            ReluEncodingStatus::kInvalidInput);
  int b = m.AddVariable(-kMilpInfinity, 1, false, "b");
  const ReluEncodingSummary s = EncodeReluNetwork(net, {a, b}, ReluEncodingOptions{}, &m, &enc);
  EXPECT_EQ(s.status, ReluEncodingStatus::kInvalidInput);
  EXPECT_NE(s.message.find("finite bounds"), std::string::npos);
}

}  // namespace
}  // namespace safetune
