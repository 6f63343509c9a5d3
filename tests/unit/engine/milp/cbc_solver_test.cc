#include "engine/milp/cbc_solver.h"

#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "engine/milp/milp_bench.h"
#include "engine/milp/relu_encoding.h"

namespace safetune {
namespace {

// maximise 5a + 4b + 3c s.t. 2a + 3b + c <= 5, 4a + b + 2c <= 11, 3a + 4b + 2c <= 8, integer
// in [0, 10]: optimum 13 at (2, 0, 1).
MilpModel Knapsack() {
  MilpModel m;
  int a = m.AddVariable(0, 10, true, "a", -5);
  int b = m.AddVariable(0, 10, true, "b", -4);
  int c = m.AddVariable(0, 10, true, "c", -3);
  m.AddRow({{a, 2}, {b, 3}, {c, 1}}, -kMilpInfinity, 5, "r1");
  m.AddRow({{a, 4}, {b, 1}, {c, 2}}, -kMilpInfinity, 11, "r2");
  m.AddRow({{a, 3}, {b, 4}, {c, 2}}, -kMilpInfinity, 8, "r3");
  return m;
}

// A ReLU argmax model with interval bounds only, big enough not to finish in a few ms.
MilpModel HardReluModel(std::uint64_t seed) {
  const ReluNetwork net = RandomQNetwork(8, {64, 64}, 16, seed);
  MilpModel m;
  std::vector<int> u;
  for (int j = 0; j < 8; ++j) u.push_back(m.AddVariable(-1, 1, false, "u" + std::to_string(j)));
  ReluEncodingOptions o;
  o.lp_bound_tightening = false;
  ReluEncoding enc;
  EXPECT_TRUE(EncodeReluNetwork(net, u, o, &m, &enc).IsUsable());
  for (const auto& [j, c] : enc.output_terms) m.AddCost(j, -c);
  m.set_objective_offset(-enc.output_constant);
  return m;
}

MilpModel ReluModel(std::uint64_t seed) {
  const ReluNetwork net = RandomQNetwork(3, {16, 16}, 8, seed);
  MilpModel m;
  std::vector<int> u;
  for (int j = 0; j < 3; ++j) u.push_back(m.AddVariable(-1, 1, false, "u" + std::to_string(j)));
  ReluEncoding enc;
  EXPECT_TRUE(EncodeReluNetwork(net, u, ReluEncodingOptions{}, &m, &enc).IsUsable());
  for (const auto& [j, c] : enc.output_terms) m.AddCost(j, -c);
  m.set_objective_offset(-enc.output_constant);
  return m;
}

TEST(CbcMilpSolver, SolvesToProvenOptimality) {
  const MilpResult r = CbcMilpSolver().Solve(Knapsack(), MilpSolver::Options{});
  ASSERT_TRUE(r.HasSolution()) << r.BriefReport();
  EXPECT_EQ(r.model_status, MilpModelStatus::kOptimal);
  EXPECT_NEAR(r.objective, -13.0, 1e-9);
  EXPECT_NEAR(r.dual_bound, -13.0, 1e-6);
  EXPECT_NEAR(r.x(0), 2.0, 1e-9);
  EXPECT_NEAR(r.x(2), 1.0, 1e-9);
  EXPECT_LE(r.gap, 1e-9);
}

TEST(CbcMilpSolver, ReportsInfeasible) {
  MilpModel m = Knapsack();
  m.AddRow({{0, 1.0}}, 3.0, kMilpInfinity, "a_ge_3");  // 2a <= 5 contradicts a >= 3 with a integer
  const MilpResult r = CbcMilpSolver().Solve(m, MilpSolver::Options{});
  EXPECT_EQ(r.call_status, MilpCallStatus::kOk);
  EXPECT_EQ(r.model_status, MilpModelStatus::kInfeasible) << r.BriefReport();
  EXPECT_FALSE(r.HasSolution());
  MilpModel lp_infeasible = Knapsack();
  lp_infeasible.AddRow({{0, 1.0}}, 20.0, kMilpInfinity, "a_ge_20");
  EXPECT_EQ(CbcMilpSolver().Solve(lp_infeasible, MilpSolver::Options{}).model_status,
            MilpModelStatus::kInfeasible);
}

TEST(CbcMilpSolver, CutoffExcludesWorseSolutions) {
  MilpSolver::Options o;
  o.cutoff = -13.0 + 1e-7;  // the optimum is still below
  EXPECT_EQ(CbcMilpSolver().Solve(Knapsack(), o).model_status, MilpModelStatus::kOptimal);
  o.cutoff = -13.5;  // nothing is better
  EXPECT_EQ(CbcMilpSolver().Solve(Knapsack(), o).model_status, MilpModelStatus::kInfeasible);
}

// A warm start (a feasible, suboptimal point) leaves the optimum unchanged; with the optimum
// itself CBC returns it as proven optimal; an infeasible start is rejected, never trusted.
TEST(CbcMilpSolver, WarmStartKeepsTheOptimumAndRejectsAnInfeasibleStart) {
  MilpSolver::Options o;
  o.initial_solution = Eigen::Vector3d(1, 0, 0);  // value 5
  MilpResult r = CbcMilpSolver().Solve(Knapsack(), o);
  ASSERT_EQ(r.model_status, MilpModelStatus::kOptimal) << r.BriefReport();
  EXPECT_NEAR(r.objective, -13.0, 1e-9);
  o.initial_solution = Eigen::Vector3d(2, 0, 1);
  r = CbcMilpSolver().Solve(Knapsack(), o);
  ASSERT_EQ(r.model_status, MilpModelStatus::kOptimal) << r.BriefReport();
  EXPECT_NEAR(r.objective, -13.0, 1e-9);
  for (std::uint64_t seed : {11, 12, 13, 14}) {
    const MilpModel m = ReluModel(seed);
    const MilpResult cold = CbcMilpSolver().Solve(m, MilpSolver::Options{});
    ASSERT_EQ(cold.model_status, MilpModelStatus::kOptimal);
    MilpSolver::Options w;
    w.initial_solution = cold.x;
    const MilpResult warm = CbcMilpSolver().Solve(m, w);
    ASSERT_EQ(warm.model_status, MilpModelStatus::kOptimal) << seed;
    EXPECT_NEAR(warm.objective, cold.objective, 1e-9) << seed;
  }
  o.initial_solution = Eigen::Vector3d(3, 3, 3);  // violates every row
  r = CbcMilpSolver().Solve(Knapsack(), o);
  EXPECT_EQ(r.call_status, MilpCallStatus::kInvalidInput);
  EXPECT_NE(r.message.find("initial_solution"), std::string::npos) << r.message;
  o.initial_solution = Eigen::Vector2d(1, 0);
  EXPECT_EQ(CbcMilpSolver().Solve(Knapsack(), o).call_status, MilpCallStatus::kInvalidInput);
}

TEST(CbcMilpSolver, RejectsInvalidInput) {
  MilpModel m = Knapsack();
  m.mutable_variable(0).lower = 20.0;
  MilpResult r = CbcMilpSolver().Solve(m, MilpSolver::Options{});
  EXPECT_EQ(r.call_status, MilpCallStatus::kInvalidInput);
  MilpSolver::Options o;
  o.time_limit_seconds = 0.0;
  r = CbcMilpSolver().Solve(Knapsack(), o);
  EXPECT_EQ(r.call_status, MilpCallStatus::kInvalidInput);
  EXPECT_NE(r.message.find("time_limit_seconds"), std::string::npos);
}

TEST(CbcMilpSolver, TimeLimitIsReportedAndTheIncumbentIsFeasible) {
  const MilpModel m = HardReluModel(4242);
  MilpSolver::Options o;
  o.time_limit_seconds = 0.2;
  const MilpResult r = CbcMilpSolver().Solve(m, o);
  EXPECT_EQ(r.call_status, MilpCallStatus::kOk) << r.BriefReport();
  EXPECT_EQ(r.model_status, MilpModelStatus::kTimeLimit) << r.BriefReport();
  EXPECT_LT(r.seconds, 5.0);  // CBC overshoots by ~0.1 s; generous for loaded CI machines
  if (r.HasSolution()) {
    EXPECT_LE(m.MaxViolation(r.x, nullptr), 1e-6);
    EXPECT_LE(r.dual_bound, r.objective + 1e-9);
  }
}

// Several std::threads solving different models at the same time give exactly the sequential
// answers (CbcModel is driven directly; no CbcMain1 / Cbc_solve global state). This test is also
// run under ThreadSanitizer (-DSAFETUNE_TSAN=ON), see docs/performance/milp.md.
TEST(CbcMilpSolver, ConcurrentSolvesMatchSequential) {
  const int kThreads = 4, kPerThread = 3;
  std::vector<MilpModel> models;
  for (int i = 0; i < kThreads * kPerThread; ++i) models.push_back(ReluModel(500 + i));
  std::vector<double> sequential;
  const CbcMilpSolver solver;
  MilpSolver::Options options;
  options.time_limit_seconds = 600.0;  // the answers must be proven optimal, also under TSan
  for (const MilpModel& m : models) {
    const MilpResult r = solver.Solve(m, options);
    ASSERT_EQ(r.model_status, MilpModelStatus::kOptimal);
    sequential.push_back(r.objective);
  }
  std::vector<double> concurrent(models.size(), 0.0);
  std::vector<int> status(models.size(), -1);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int k = 0; k < kPerThread; ++k) {
        const int i = t + kThreads * k;
        const MilpResult r = solver.Solve(models[i], options);
        status[i] = static_cast<int>(r.model_status);
        concurrent[i] = r.objective;
      }
    });
  }
  for (std::thread& th : threads) th.join();
  for (std::size_t i = 0; i < models.size(); ++i) {
    EXPECT_EQ(status[i], static_cast<int>(MilpModelStatus::kOptimal)) << i;
    EXPECT_NEAR(concurrent[i], sequential[i], 1e-9) << i;
  }
}

TEST(MilpStatus, StringsRoundTrip) {
  for (MilpModelStatus s :
       {MilpModelStatus::kNotSolved, MilpModelStatus::kOptimal, MilpModelStatus::kFeasible,
        MilpModelStatus::kInfeasible, MilpModelStatus::kTimeLimit, MilpModelStatus::kError}) {
    MilpModelStatus back;
    ASSERT_TRUE(FromString(ToString(s), &back));
    EXPECT_EQ(back, s);
  }
  MilpCallStatus c;
  EXPECT_TRUE(FromString("solver_error", &c));
  EXPECT_EQ(c, MilpCallStatus::kSolverError);
  EXPECT_FALSE(FromString("nonsense", &c));
}

}  // namespace
}  // namespace safetune
