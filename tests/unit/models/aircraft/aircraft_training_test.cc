#include "models/aircraft/aircraft_training.h"

#include <cmath>
#include <filesystem>
#include <memory>
#include <random>
#include <string>

#include <gtest/gtest.h>
#include <unistd.h>

#include "engine/milp/cbc_solver.h"
#include "engine/safety/action_limits.h"
#include "models/aircraft/aircraft_bench.h"
#include "tests/testing/aircraft_setups.h"

namespace safetune::aircraft {
namespace {

// Seconds, not minutes: linear (ridge) members, 3 decisions per flight, small held-out sets and
// candidate sets, one validation damage.
AircraftTrainingOptions Smoke() {
  AircraftTrainingOptions o;
  o.episodes = 4;
  o.episodes_per_round = 2;
  o.updates_per_episode = 2.0;
  o.warmup_transitions = 2;
  o.decisions = 3;
  o.held_out_transitions = 40;
  o.candidate_draws = 6;
  o.candidates_around_anchor = 6;
  o.decision.ensemble.member_kind = ensemble::MemberKind::kLinear;
  o.dqn.batch_size = 4;
  o.dqn.gradient_chunks = 2;
  o.architecture.encoder.hidden_size = 6;
  o.architecture.encoder.embedding_size = 4;
  o.validation_damages = 1;
  o.validate_every = 4;
  o.validation_gap_candidates = 8;
  return o;
}

const LearningFrame& Frame() { return fixtures::DefaultFrame(); }

TEST(AircraftTraining, FewEpisodeSmokeTrainsValidatesAndWritesALoadableArtifact) {
  const AircraftTrainingOptions o = Smoke();
  std::string why;
  ASSERT_TRUE(o.IsValid(&why)) << why;
  CbcMilpSolver cbc;
  AircraftTrainingSummary s;
  const std::optional<AircraftTrainingResult> r =
      TrainAircraftAcquisition(o, AircraftTrainingHooks{}, nullptr, cbc, &s);
  ASSERT_TRUE(r.has_value()) << s.BriefReport();
  EXPECT_EQ(r->episodes, 4);
  EXPECT_GT(r->transitions, 0);
  EXPECT_GT(r->updates, 0);
  ASSERT_EQ(r->validation.size(), 1u);
  EXPECT_EQ(r->selected_episodes, 4);
  const nlohmann::json& v = r->validation[0].summary;
  EXPECT_EQ(v.at("trials").get<int>(), 1);
  EXPECT_TRUE(std::isfinite(r->validation[0].gain_pooled));
  // The trained parameters moved away from the initial ones.
  acquisition::AcquisitionNetwork initial(o.architecture);
  EXPECT_NE(r->final_parameters.size(), 0);
  EXPECT_GT((r->final_parameters - initial.GetParameters()).norm(), 0.0);

  // Artifact: the kind the bench loads, Q scaled by λ1, metadata with the training distribution.
  const nlohmann::json doc = AircraftArtifactToJson(MakeAircraftArtifact(*r, o));
  const std::optional<AircraftArtifact> back = AircraftArtifactFromJson(doc, &why);
  ASSERT_TRUE(back.has_value()) << why;
  EXPECT_EQ(back->metadata.at("episodes").get<int>(), 4);
  EXPECT_EQ(back->metadata.at("training_distribution").at("nasa_cases_seen").get<bool>(), false);
  EXPECT_DOUBLE_EQ(back->metadata.at("q_scale").get<double>(), o.dqn.lambda1);
  const Eigen::VectorXd z = Eigen::VectorXd::Constant(o.architecture.encoder.embedding_size, 0.3);
  const Eigen::VectorXd U = Eigen::VectorXd::Constant(8, 0.1);
  acquisition::QFunction::Workspace ws1, ws2;
  EXPECT_NEAR(back->network.Q(U, z, &ws1), o.dqn.lambda1 * r->network.Q(U, z, &ws2), 1e-12);
}

TEST(AircraftTraining, SameNetworkForAnyWorkerCount) {
  AircraftTrainingOptions o = Smoke();
  CbcMilpSolver cbc;
  AircraftTrainingSummary s;
  o.workers = 1;
  const std::optional<AircraftTrainingResult> one =
      TrainAircraftAcquisition(o, AircraftTrainingHooks{}, nullptr, cbc, &s);
  ASSERT_TRUE(one.has_value()) << s.BriefReport();
  o.workers = 3;
  const std::optional<AircraftTrainingResult> three =
      TrainAircraftAcquisition(o, AircraftTrainingHooks{}, nullptr, cbc, &s);
  ASSERT_TRUE(three.has_value()) << s.BriefReport();
  EXPECT_EQ(one->final_parameters, three->final_parameters);
  EXPECT_EQ(one->network.GetParameters(), three->network.GetParameters());
  EXPECT_EQ(one->transitions, three->transitions);
  EXPECT_EQ(one->validation[0].gain_pooled, three->validation[0].gain_pooled);
  // Another seed trains another network.
  o.seed = 1;
  const std::optional<AircraftTrainingResult> other =
      TrainAircraftAcquisition(o, AircraftTrainingHooks{}, nullptr, cbc, &s);
  ASSERT_TRUE(other.has_value()) << s.BriefReport();
  EXPECT_NE(one->final_parameters, other->final_parameters);
}

TEST(AircraftTraining, ResumingFromACheckpointIsBitIdentical) {
  const AircraftTrainingOptions o = Smoke();
  CbcMilpSolver cbc;
  AircraftTrainingSummary s;
  const std::filesystem::path file =
      std::filesystem::temp_directory_path() /
      ("aircraft_training_test_" + std::to_string(::getpid()) + ".ckpt");
  AircraftTrainingHooks hooks;
  hooks.checkpoint_every = 2;
  int written = 0;
  hooks.checkpoint = [&](const AircraftTrainingCheckpoint& c) {
    if (c.episodes_done != 2) return;  // keep the mid-run state
    std::string err;
    ASSERT_TRUE(WriteAircraftCheckpoint(file, c, &err)) << err;
    ++written;
  };
  const std::optional<AircraftTrainingResult> straight =
      TrainAircraftAcquisition(o, hooks, nullptr, cbc, &s);
  ASSERT_TRUE(straight.has_value()) << s.BriefReport();
  ASSERT_EQ(written, 1);
  const acquisition::AcquisitionNetwork probe(o.architecture);
  std::string why;
  const std::optional<AircraftTrainingCheckpoint> c = ReadAircraftCheckpoint(
      file, probe.num_parameters(), o.architecture.encoder.step_size(), &why);
  ASSERT_TRUE(c.has_value()) << why;
  EXPECT_EQ(c->episodes_done, 2);
  EXPECT_GT(c->dqn.buffer.size(), 0u);
  const std::optional<AircraftTrainingResult> resumed =
      TrainAircraftAcquisition(o, AircraftTrainingHooks{}, &*c, cbc, &s);
  ASSERT_TRUE(resumed.has_value()) << s.BriefReport();
  EXPECT_EQ(straight->final_parameters, resumed->final_parameters);
  EXPECT_EQ(straight->updates, resumed->updates);
  // A checkpoint for another network size is refused.
  EXPECT_FALSE(ReadAircraftCheckpoint(file, probe.num_parameters() + 1,
                                      o.architecture.encoder.step_size(), &why)
                   .has_value());
  std::filesystem::remove(file);
}

TEST(AircraftTraining, TrainingDamagesComeFromTheirOwnSeedStream) {
  const AircraftTrainingOptions o = Smoke();
  const std::vector<std::pair<std::string, DamageVector>> validation = ValidationDamages(o);
  // The bench's held-out synthetic damage c is DamageSampler on std::mt19937_64(9001 + c).
  const DamageSampler sampler(o.damage);
  for (int c = 0; c < 4; ++c) {
    std::mt19937_64 rng(9001 + c);
    const nlohmann::json held = DamageToJson(sampler.Sample(&rng));
    for (int e = 0; e < 200; ++e) EXPECT_NE(DamageToJson(TrainingDamage(o, e)), held);
    for (const auto& v : validation) EXPECT_NE(DamageToJson(v.second), held);
  }
  EXPECT_EQ(DamageToJson(TrainingDamage(o, 7)), DamageToJson(TrainingDamage(o, 7)));
  EXPECT_NE(DamageToJson(TrainingDamage(o, 7)), DamageToJson(TrainingDamage(o, 8)));
}

TEST(AircraftTraining, EpisodeRewardsSumToItsGainAndActionsAreFeasibleCandidates) {
  AircraftTrainingOptions o = Smoke();
  o.reward_clip = 0.0;  // unclipped: the rewards telescope to the episode's gain
  acquisition::AcquisitionNetwork net(o.architecture);
  std::mt19937_64 rng(3);
  net.Initialize(&rng);
  CbcMilpSolver cbc;
  DamageVector d;
  d.wing_tip_fraction = 0.1;
  const AircraftEpisode e = RunAircraftTrainingEpisode(Frame(), net, d, o, 0.0, 11, cbc);
  ASSERT_TRUE(e.ok) << e.message;
  ASSERT_GT(e.transitions.size(), 0u);
  double sum = 0.0;
  for (const meta::Transition& t : e.transitions) {
    sum += t.reward;
    EXPECT_EQ(t.action.size(), 8);
    EXPECT_LE(t.action.cwiseAbs().maxCoeff(), 1.0 + 1e-12);
    if (!t.terminal) {
      EXPECT_GT(t.next_candidates.cols(), 0);
      EXPECT_EQ(t.next_bonus.size(), t.next_candidates.cols());
      EXPECT_EQ(t.next_state.rows(), o.architecture.encoder.step_size());
      EXPECT_EQ(t.next_state.cols(), t.state.cols() + o.decision.horizon);
    }
  }
  EXPECT_NEAR(sum, e.info_gain, 1e-9);
  EXPECT_TRUE(e.transitions.back().terminal);
}

// The candidate set of meta-training: the anchor first, every member inside the hard limits and
// some chance level; with no draws of the whole set, the anchor's neighbourhood still gives some.
TEST(SequenceCandidates, AnchorFirstAllFeasibleAndSomeAroundTheAnchor) {
  const AircraftTrainingOptions o = Smoke();
  const LearningFrame& f = Frame();
  DamageVector d;
  d.wing_tip_fraction = 0.1;
  Flight flight(f, d, StartOf(f, d));
  ASSERT_TRUE(flight.alive());
  const Eigen::VectorXd u = flight.Excite(8, 0.1, 4);
  DecisionOptions opt = o.decision;
  std::string why;
  DecisionContext c;
  ASSERT_EQ(PrepareDecision(f, flight.log(), flight.x(), u, opt, &c, &why), DecisionStatus::kOk)
      << why;
  CbcMilpSolver cbc;
  FeasibleDraw anchor;
  SequenceProposal p;
  ASSERT_TRUE(AnchorSequence(c, opt, cbc, &anchor, &p)) << p.BriefReport();
  std::mt19937_64 rng(1);
  const std::vector<FeasibleDraw> none = SequenceCandidates(c, &anchor, 0, 12, 1000, &rng);
  ASSERT_GT(none.size(), 1u);
  EXPECT_EQ(none.front().action, anchor.action);
  const std::vector<FeasibleDraw> all = SequenceCandidates(c, &anchor, 12, 12, 20000, &rng);
  for (const std::vector<FeasibleDraw>* set : {&none, &all}) {
    for (const FeasibleDraw& k : *set) {
      EXPECT_LE(ActionLimitsViolation(c.limits, k.action, nullptr), 1e-12);
      ASSERT_GE(k.level, 0);
      EXPECT_EQ(HighestFeasibleLevel(c.spec, k.action), k.level);
    }
  }
  // Deterministic for a seed.
  std::mt19937_64 a(9), b(9);
  const std::vector<FeasibleDraw> x = SequenceCandidates(c, &anchor, 5, 5, 5000, &a);
  const std::vector<FeasibleDraw> y = SequenceCandidates(c, &anchor, 5, 5, 5000, &b);
  ASSERT_EQ(x.size(), y.size());
  for (std::size_t i = 0; i < x.size(); ++i) EXPECT_EQ(x[i].action, y[i].action);
}

// The sampled-argmax gap: the MILP's value is at least the best sampled candidate's (it is
// exact over the same feasible set) unless its time limit bound.
TEST(Decide, MetaReportsTheSampledArgmaxGap) {
  const LearningFrame& f = Frame();
  DamageVector d;
  d.wing_tip_fraction = 0.1;
  Flight flight(f, d, StartOf(f, d));
  const Eigen::VectorXd u = flight.Excite(10, 0.1, 2);
  acquisition::AcquisitionNetwork net(AircraftArchitecture(2));
  std::mt19937_64 rng(5);
  net.Initialize(&rng);
  DecisionOptions opt;
  opt.policy = AircraftPolicy::kMeta;
  opt.ensemble.member_kind = ensemble::MemberKind::kLinear;
  opt.gap_candidates = 32;
  CbcMilpSolver cbc;
  const Decision dec = Decide(f, flight.log(), flight.x(), u, opt, &net, cbc);
  ASSERT_TRUE(dec.IsUsable()) << dec.BriefReport();
  ASSERT_TRUE(std::isfinite(dec.milp_value));
  ASSERT_TRUE(std::isfinite(dec.sampled_value));
  if (!dec.time_limited) {
    EXPECT_GE(dec.milp_value, dec.sampled_value - 1e-6);
  }
  opt.gap_candidates = 0;
  const Decision plain = Decide(f, flight.log(), flight.x(), u, opt, &net, cbc);
  EXPECT_TRUE(std::isnan(plain.sampled_value));
  EXPECT_EQ(plain.action, dec.action);  // the measurement does not change the decision
}

TEST(AircraftArtifact, RefusesOtherKindsAndShapes) {
  acquisition::AcquisitionNetwork net(AircraftArchitecture(2));
  AircraftArtifact a{net, nlohmann::json::object()};
  nlohmann::json doc = AircraftArtifactToJson(a);
  std::string why;
  EXPECT_TRUE(AircraftArtifactFromJson(doc, &why).has_value()) << why;
  nlohmann::json other = doc;
  other["kind"] = "admets_acquisition";
  EXPECT_FALSE(AircraftArtifactFromJson(other, &why).has_value());
  EXPECT_NE(why.find("kind"), std::string::npos);
  acquisition::AcquisitionNetwork::Architecture admets;  // 1 action, 1 outcome
  AircraftArtifact b{acquisition::AcquisitionNetwork(admets), nlohmann::json::object()};
  other = AircraftArtifactToJson(b);
  EXPECT_FALSE(AircraftArtifactFromJson(other, &why).has_value());
  EXPECT_NE(why.find("4 actions"), std::string::npos);
}

}  // namespace
}  // namespace safetune::aircraft
