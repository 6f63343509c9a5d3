#include "models/aircraft/aircraft_decision.h"

#include <cmath>
#include <memory>
#include <random>
#include <string>

#include <gtest/gtest.h>

#include "engine/milp/cbc_solver.h"
#include "models/aircraft/learning_frame.h"
#include "tests/testing/aircraft_setups.h"

namespace safetune::aircraft {
namespace {

const LearningFrame& Frame() { return fixtures::DefaultFrame(); }

DamageVector LeftTip(double eta) {
  DamageVector d;
  d.wing_tip_fraction = eta;
  return d;
}

// A short flight of `n` small seeded excitation actions about the damaged aircraft's own trim
// (what the bench's initial set does), logged as transitions.
TransitionLog Excite(const LearningFrame& frame, const DamageVector& damage, int n,
                     std::uint64_t seed, Eigen::VectorXd* x_end, Eigen::VectorXd* u_end) {
  GtmAircraft damaged(damage);
  TrimOptions t;
  const TrimResult trim = TrimLevelFlight(damaged, t);
  EXPECT_TRUE(trim.summary.IsUsable());
  damaged.ResolveOnsetJams(trim.state);
  const Eigen::VectorXd hold =
      (trim.controls - frame.trim().controls).cwiseQuotient(frame.options().control_half_range);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> small(-0.1, 0.1);
  TransitionLog log;
  Eigen::VectorXd x = frame.StateOf(trim.state);
  Eigen::VectorXd u(4);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < 4; ++j) u(j) = hold(j) + small(rng);
    const Eigen::VectorXd next = frame.Step(damaged, x, u);
    log.Add(x, u, next, frame.NominalNext(x, u));
    x = next;
  }
  *x_end = x;
  *u_end = u;
  return log;
}

TEST(LearningFrame, TrimIsTheOriginAndIsHeld) {
  const LearningFrame& f = Frame();
  // The centre is wings level with β = 0; the nominal trim is within 0.02 deg of that.
  const Eigen::VectorXd x0 = f.StateOf(f.trim().state);
  EXPECT_LT(x0.cwiseAbs().maxCoeff(), 0.02);
  EXPECT_LT(f.L1Distance(x0), 0.005);
  EXPECT_NEAR(f.hold_seconds(), 0.2, 1e-12);
  // The undamaged aircraft at trim with u = 0 stays at trim (engine rate reconstructed as 0).
  const Eigen::VectorXd next = f.NominalNext(x0, Eigen::VectorXd::Zero(4));
  EXPECT_LT((next - x0).cwiseAbs().maxCoeff(), 1e-6) << next.transpose();
  // The reconstruction round-trips.
  Eigen::VectorXd x(13);
  x << 3, 1, -0.5, 4, -2, 1, 5, -2, 10, 1, -2, 3, 4;
  EXPECT_LT((f.StateOf(f.SimulatorState(x)) - x).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_NEAR(3.0 * f.L1Distance(x),
              3 / (0.2 * f.trim().tas_fps) + 1 / 5.0 + 0.5 / 5 + 4 / 60.0 + 2 / 30.0 + 1 / 30.0 +
                  5 / 30.0 + 2 / 10.0 + 10 / 100.0,
              1e-12);
}

// The nominal Jacobians (central differences of the simulator) predict small perturbations of
// the simulator to second order: halving the perturbation quarters the linearization error.
TEST(LearningFrame, NominalJacobiansPredictTheSimulatorToSecondOrder) {
  const LearningFrame& f = Frame();
  Eigen::VectorXd x(13), u(4), dx(13), du(4);
  x << 2, 0.5, 1, 5, -3, 2, 4, 1, -5, 0.5, -1, 1, 2;
  u << 0.1, -0.2, 0.05, 0.1;
  dx << 0.5, 0.2, -0.2, 1, 0.5, -0.5, 1, -0.3, 2, 0.2, 0.3, -0.2, 0.5;
  du << 0.02, -0.03, 0.02, 0.01;
  const ensemble::NominalStep n = f.Nominal(x, u);
  double previous = 0.0;
  for (double s : {1.0, 0.5, 0.25}) {
    const Eigen::VectorXd exact = f.NominalNext(x + s * dx, u + s * du);
    const Eigen::VectorXd lin = n.value + n.state * (s * dx) + n.action * (s * du);
    const double err = (exact - lin).cwiseAbs().maxCoeff();
    const double change = (exact - n.value).cwiseAbs().maxCoeff();
    EXPECT_LT(err, 0.05 * change) << s;
    if (previous > 0.0) {
      EXPECT_LT(err, 0.4 * previous) << s;  // ~ s²
    }
    previous = err;
  }
}

TEST(LearningFrame, HeldOutSetIsSeededAndInsideTheSphere) {
  const LearningFrame& f = Frame();
  const HeldOutTransitions a = MakeHeldOutTransitions(f, LeftTip(0.2), 50, 9);
  const HeldOutTransitions b = MakeHeldOutTransitions(f, LeftTip(0.2), 50, 9);
  EXPECT_EQ(a.next_states, b.next_states);
  for (int i = 0; i < a.size(); ++i)
    EXPECT_LE(f.L2Distance(a.states.row(i).transpose()), 1.0 + 1e-12);
  EXPECT_EQ(a.actions.cwiseAbs().maxCoeff() <= 1.0, true);
  EXPECT_GT(a.delta_variance.minCoeff(), 0.0);
}

TEST(DynamicsTarget, ResidualOfTheNominalAircraftIsZero) {
  // Learned on the intact aircraft, the residual target is zero, so its held-out error is ~0 while
  // plain Δx has to learn the whole step.
  const LearningFrame& f = Frame();
  Eigen::VectorXd x, u;
  const TransitionLog log = Excite(f, DamageVector{}, 20, 3, &x, &u);
  const ensemble::TransitionData r = MakeTargets(log, DynamicsTarget::kResidual);
  EXPECT_LT(r.outputs.cwiseAbs().maxCoeff(), 1e-9);
  const ensemble::TransitionData d = MakeTargets(log, DynamicsTarget::kDelta);
  EXPECT_GT(d.outputs.cwiseAbs().maxCoeff(), 1e-3);
}

class SampledRules : public ::testing::TestWithParam<AircraftPolicy> {};

// Each rule returns a verified action: inside the box and rate limits, satisfying the L1 row at
// its level, and the same for the same seed.
TEST_P(SampledRules, ReturnVerifiedDeterministicActionsOnTheDamagedGtm) {
  const LearningFrame& f = Frame();
  Eigen::VectorXd x, u;
  const TransitionLog log = Excite(f, LeftTip(0.15), 12, 5, &x, &u);
  DecisionOptions opt;
  opt.policy = GetParam();
  opt.seed = 11;
  opt.ensemble.adam.max_epochs = 60;
  CbcMilpSolver cbc;
  const Decision d = Decide(f, log, x, u, opt, nullptr, cbc);
  ASSERT_TRUE(d.IsUsable()) << d.BriefReport();
  ASSERT_EQ(d.action.size(), 8);
  EXPECT_LE(d.action.cwiseAbs().maxCoeff(), 1.0 + 1e-9);
  EXPECT_LE((d.action.head(4) - u).cwiseAbs().maxCoeff(), opt.max_rate + 1e-9);
  EXPECT_LE((d.action.tail(4) - d.action.head(4)).cwiseAbs().maxCoeff(), opt.max_rate + 1e-9);
  EXPECT_LE(d.predicted_l1_bound, 1.0 + 1e-7);
  EXPECT_GT(d.timings.refit_s, 0.0);
  const Decision again = Decide(f, log, x, u, opt, nullptr, cbc);
  ASSERT_TRUE(again.IsUsable());
  EXPECT_EQ(again.action, d.action);
}

INSTANTIATE_TEST_SUITE_P(Rules, SampledRules,
                         ::testing::Values(AircraftPolicy::kPassive, AircraftPolicy::kUncertainty,
                                           AircraftPolicy::kDiversity, AircraftPolicy::kRandom),
                         [](const ::testing::TestParamInfo<AircraftPolicy>& i) {
                           return std::string(ToString(i.param));
                         });

// Uncertainty and diversity must beat a random feasible draw on their own criterion (they
// optimise it over the same candidates).
TEST(Decide, BaselinesOptimiseTheirCriterion) {
  const LearningFrame& f = Frame();
  Eigen::VectorXd x, u;
  const TransitionLog log = Excite(f, LeftTip(0.1), 12, 8, &x, &u);
  CbcMilpSolver cbc;
  DecisionOptions opt;
  opt.seed = 4;
  opt.ensemble.adam.max_epochs = 60;
  for (AircraftPolicy p : {AircraftPolicy::kUncertainty, AircraftPolicy::kDiversity}) {
    opt.policy = p;
    const Decision best = Decide(f, log, x, u, opt, nullptr, cbc);
    ASSERT_TRUE(best.IsUsable()) << best.BriefReport();
    opt.milp.incumbent_samples = 1;
    opt.milp.local_search_evaluations = 0;
    const Decision first = Decide(f, log, x, u, opt, nullptr, cbc);
    ASSERT_TRUE(first.IsUsable()) << first.BriefReport();
    EXPECT_GT(best.score, first.score) << ToString(p);
    opt.milp = DecisionOptions::DefaultMilp();
  }
}

// The meta rule end to end with an untrained (seeded) network of the aircraft's sizes: encode,
// fold, MILP, verify.
TEST(Decide, MetaRunsTheMilpOverTheFoldedQ) {
  const LearningFrame& f = Frame();
  Eigen::VectorXd x, u;
  const TransitionLog log = Excite(f, LeftTip(0.1), 10, 2, &x, &u);
  acquisition::AcquisitionNetwork::Architecture a;
  a.encoder.action_size = 4;
  a.encoder.outcome_size = 13;
  a.encoder.hidden_size = 8;
  a.encoder.embedding_size = 4;
  a.query_size = 8;
  a.q_hidden_sizes = {8, 8};
  acquisition::AcquisitionNetwork net(a);
  std::mt19937_64 rng(5);
  net.Initialize(&rng);
  DecisionOptions opt;
  opt.policy = AircraftPolicy::kMeta;
  opt.ensemble.adam.max_epochs = 60;
  // The pipeline, not the product's 1 s limit: on the loaded machine the MILP once ran out of
  // time before any feasible action (TimeLimitWithoutAnyFeasibleActionIsASolverError).
  opt.milp.solver.time_limit_seconds = 30.0;
  CbcMilpSolver cbc;
  const Decision d = Decide(f, log, x, u, opt, &net, cbc);
  ASSERT_TRUE(d.IsUsable()) << d.BriefReport() << " " << d.milp.BriefReport();
  EXPECT_GT(d.timings.encode_s, 0.0);
  EXPECT_EQ(
      d.milp.status == ProposalStatus::kOptimal || d.milp.status == ProposalStatus::kTimeLimit,
      true);
}

// The MILP's time limit can stop it before any feasible action was found (seen in the full ctest
// run on the loaded machine: MetaRunsTheMilpOverTheFoldedQ got "time limit before any feasible
// action was found"). That is a solver failure with the MILP's reason; Decide reported it as
// verification_failed ("no finite action at a known level"), as if an answer had failed its check.
TEST(Decide, TimeLimitWithoutAnyFeasibleActionIsASolverError) {
  const LearningFrame& f = Frame();
  Eigen::VectorXd x, u;
  const TransitionLog log = Excite(f, LeftTip(0.1), 10, 2, &x, &u);
  acquisition::AcquisitionNetwork::Architecture a;
  a.encoder.action_size = 4;
  a.encoder.outcome_size = 13;
  a.encoder.hidden_size = 8;
  a.encoder.embedding_size = 4;
  a.query_size = 8;
  a.q_hidden_sizes = {8, 8};
  acquisition::AcquisitionNetwork net(a);
  std::mt19937_64 rng(5);
  net.Initialize(&rng);
  DecisionOptions opt;
  opt.policy = AircraftPolicy::kMeta;
  opt.ensemble.member_kind = ensemble::MemberKind::kLinear;
  // No sampled incumbent and no time: the MILP stops before it has any feasible action.
  opt.milp.incumbent_samples = 0;
  opt.milp.local_search_evaluations = 0;
  opt.milp.max_sample_draws = 0;
  opt.milp.solver.time_limit_seconds = 1e-9;
  CbcMilpSolver cbc;
  const Decision d = Decide(f, log, x, u, opt, &net, cbc);
  ASSERT_EQ(d.milp.status, ProposalStatus::kTimeLimit) << d.milp.BriefReport();
  ASSERT_EQ(d.milp.action.size(), 0)
      << "the MILP found an action within 1e-9 s; the test needs none";
  EXPECT_EQ(d.status, DecisionStatus::kSolverError) << d.BriefReport();
  EXPECT_NE(d.message.find("time limit"), std::string::npos) << d.message;
  EXPECT_EQ(d.action.size(), 0);
  EXPECT_FALSE(d.time_limited);
}

TEST(Decide, FailsClosedWithAReason) {
  const LearningFrame& f = Frame();
  Eigen::VectorXd x, u;
  const TransitionLog log = Excite(f, LeftTip(0.1), 8, 1, &x, &u);
  CbcMilpSolver cbc;
  DecisionOptions opt;
  opt.policy = AircraftPolicy::kMeta;
  Decision d = Decide(f, log, x, u, opt, nullptr, cbc);
  EXPECT_EQ(d.status, DecisionStatus::kUnavailable);
  EXPECT_EQ(d.action.size(), 0);
  opt.policy = AircraftPolicy::kRandom;
  TransitionLog few = log;
  few.states.resize(2), few.actions.resize(2), few.next_states.resize(2),
      few.nominal_next.resize(2);
  d = Decide(f, few, x, u, opt, nullptr, cbc);
  EXPECT_EQ(d.status, DecisionStatus::kTooFewTransitions);
  Eigen::VectorXd bad = x;
  bad(3) = std::nan("");
  d = Decide(f, log, bad, u, opt, nullptr, cbc);
  EXPECT_EQ(d.status, DecisionStatus::kInvalidInput);
  opt.epsilon = 1.5;
  d = Decide(f, log, x, u, opt, nullptr, cbc);
  EXPECT_EQ(d.status, DecisionStatus::kInvalidInput);
  EXPECT_NE(d.message.find("epsilon"), std::string::npos);
  // Far outside the sphere with tight rates, nothing can return within T = 2: no safe action.
  opt.epsilon = 0.05;
  opt.max_rate = 0.01;
  Eigen::VectorXd far = x;
  far(6) = 80.0;  // 80 deg of bank
  far(3) = 100.0;
  d = Decide(f, log, far, u, opt, nullptr, cbc);
  EXPECT_EQ(d.status, DecisionStatus::kNoSafeAction) << d.BriefReport();
  EXPECT_FALSE(d.message.empty());
  DecisionStatus s;
  EXPECT_TRUE(FromString("no_safe_action", &s));
  EXPECT_EQ(s, DecisionStatus::kNoSafeAction);
}

}  // namespace
}  // namespace safetune::aircraft
