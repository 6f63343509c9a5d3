// ADMETS meta-training: the episode, determinism across worker counts, checkpoint/resume, and a
// smoke run whose artifact loads through LoadAdmetsArtifacts and proposes.
#include "models/admets/admets_training.h"

#include <cmath>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "engine/policy/grid_safe_set.h"
#include "engine/policy/meta_policy.h"
#include "models/admets/admets_policies.h"

namespace safetune::admets {
namespace {

AdmetsTrainingOptions Quick(std::uint64_t seed, int workers) {
  AdmetsTrainingOptions o;
  o.episodes = 16;
  o.seed = seed;
  o.workers = workers;
  o.episodes_per_round = 4;
  o.updates_per_episode = 2.0;
  o.warmup_transitions = 8;
  o.environment.steps = 5;
  o.architecture.encoder.hidden_size = 8;
  o.architecture.encoder.embedding_size = 4;
  o.architecture.q_hidden_sizes = {8, 8};
  o.dqn.batch_size = 8;
  o.dqn.lambda1 = 1.0;  // no Q scaling: the loaded artifact equals the trained network
  o.dqn.replay_capacity = 200;
  o.validation_rats = 2;
  o.validation_trials = 1;
  o.validate_every = 8;
  return o;
}

std::filesystem::path TempDir(const std::string& name) {
  const std::filesystem::path d = std::filesystem::temp_directory_path() /
                                  ("safetune_meta_test_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

TEST(AdmetsTrainingTest, EpisodeRewardsSumToItsInformationGainAndStayAllowed) {
  AdmetsTrainingOptions o = Quick(1, 1);
  o.environment.steps = 15;
  o.reward_floor = 0.0;  // the spec's floor: one grid step
  o.reward_samples = 0;  // the realised reward telescopes
  acquisition::AcquisitionNetwork net(o.architecture);
  std::mt19937_64 init(3);
  net.Initialize(&init);
  std::mt19937_64 rng(4);
  const SyntheticRat rat = SampleSyntheticRat(o.rats, rng);
  for (double explore : {-1.0, 0.0, 0.5}) {
    const EpisodeOutcome e = RunTrainingEpisode(net, rat, o, explore, 99);
    ASSERT_TRUE(e.ok) << e.message;
    ASSERT_FALSE(e.transitions.empty());
    double sum = 0.0;
    for (const meta::Transition& t : e.transitions) {
      sum += t.reward;
      EXPECT_LE(t.action(0), o.environment.hard_max + 1e-12);
      EXPECT_GE(t.action(0), 0.0);
      // The action was allowed in its state: within max_step of the last safe observation.
      double last_safe = NAN;
      for (Eigen::Index c = 0; c < t.state.cols(); ++c) {
        if (t.state(1, c) >= o.environment.threshold) last_safe = t.state(0, c);
      }
      ASSERT_FALSE(std::isnan(last_safe));
      EXPECT_LE(std::abs(t.action(0) - last_safe), o.environment.max_step + 1e-9);
      if (!t.terminal) {
        EXPECT_EQ(t.next_state.cols(), t.state.cols() + 1);
        EXPECT_EQ(t.next_candidates.cols(), t.next_bonus.size());
        EXPECT_GE(t.next_bonus.minCoeff(), 1.0 - o.environment.epsilon - 1e-12);
      }
    }
    EXPECT_TRUE(e.transitions.back().terminal);
    const double floor =
        o.environment.space.step / (o.environment.space.max - o.environment.space.min);
    EXPECT_NEAR(sum, (e.initial_error - e.final_error) / std::max(e.initial_error, floor), 1e-12);
    EXPECT_NEAR(sum, e.info_gain, 1e-12);
  }
  // The shipped floor: the same telescoping sum over max(e_0, 0.25).
  o.reward_floor = 0.25;
  const EpisodeOutcome e = RunTrainingEpisode(net, rat, o, 0.3, 5);
  ASSERT_TRUE(e.ok);
  double sum = 0.0;
  for (const meta::Transition& t : e.transitions) sum += t.reward;
  EXPECT_NEAR(sum, (e.initial_error - e.final_error) / std::max(e.initial_error, 0.25), 1e-12);
}

// Item 5 of issue 11: training sees the decisions' safe-set rules. Every next state's candidate
// set is exactly ComputeSafeSet over ReplayOptions::limits() (declared seeds, max-step anchor,
// the shipped confidence rule) on the surrogate conditioned on that state's history, and in some
// state the shipped rule allows fewer points than the plain Φ⁻¹(1 − ε) would, so the check would
// fail if training decided on the plain rule.
TEST(AdmetsTrainingTest, TrainingCandidatesAreTheDecisionsAllowedSet) {
  AdmetsTrainingOptions o = Quick(1, 1);
  o.environment.steps = 15;
  o.reward_samples = 0;
  acquisition::AcquisitionNetwork net(o.architecture);
  std::mt19937_64 init(3);
  net.Initialize(&init);
  policy::SafetyLimits plain = o.environment.limits();
  plain.confidence = policy::ConfidenceOptions{};
  int states = 0, narrower = 0;
  for (std::uint64_t r = 0; r < 6; ++r) {
    std::mt19937_64 rng(40 + r);
    const SyntheticRat rat = SampleSyntheticRat(o.rats, rng);
    const EpisodeOutcome e = RunTrainingEpisode(net, rat, o, 0.5, 100 + r);
    ASSERT_TRUE(e.ok) << e.message;
    for (const meta::Transition& t : e.transitions) {
      if (t.terminal) continue;
      policy::History h;
      for (Eigen::Index c = 0; c < t.next_state.cols(); ++c)
        h.push_back({t.next_state(0, c), t.next_state(1, c)});
      AdmetsSurrogate surrogate(o.environment.space, o.environment.surrogate);
      ASSERT_TRUE(surrogate.Update(h, nullptr));
      const policy::SafeSet safe =
          policy::ComputeSafeSet(surrogate.model(), o.environment.limits(), h);
      ASSERT_EQ(static_cast<std::size_t>(t.next_candidates.cols()), safe.allowed.size());
      for (std::size_t k = 0; k < safe.allowed.size(); ++k) {
        EXPECT_NEAR(t.next_candidates(0, static_cast<Eigen::Index>(k)),
                    surrogate.model().grid(safe.allowed[k]), 1e-12);
      }
      ++states;
      narrower +=
          policy::ComputeSafeSet(surrogate.model(), plain, h).allowed.size() > safe.allowed.size()
              ? 1
              : 0;
    }
  }
  EXPECT_GT(states, 0);
  EXPECT_GT(narrower, 0) << "the shipped rule never differed from the plain one in " << states
                         << " states";
}

// reward_samples K: the trajectory is the same as with the realised reward (its own random
// stream), each reward is (e_{t−1} − mean of K simulated e_t)/den, so with many samples the
// rewards' sum approaches the episode's gain only on average; the candidates carry the
// MetaQueryInputs columns of the network's query size.
TEST(AdmetsTrainingTest, ExpectedRewardKeepsTheTrajectoryAndUsesTheQueryInputs) {
  AdmetsTrainingOptions o = Quick(1, 1);
  o.environment.steps = 10;
  o.architecture.query_size = 5;
  o.reward_samples = 0;
  acquisition::AcquisitionNetwork net(o.architecture);
  std::mt19937_64 init(3);
  net.Initialize(&init);
  std::mt19937_64 rng(4);
  const SyntheticRat rat = SampleSyntheticRat(o.rats, rng);
  const EpisodeOutcome realised = RunTrainingEpisode(net, rat, o, 0.3, 17);
  o.reward_samples = 8;
  const EpisodeOutcome expected = RunTrainingEpisode(net, rat, o, 0.3, 17);
  ASSERT_TRUE(realised.ok && expected.ok);
  ASSERT_EQ(realised.transitions.size(), expected.transitions.size());
  bool some_reward_differs = false;
  for (std::size_t t = 0; t < realised.transitions.size(); ++t) {
    const meta::Transition& a = realised.transitions[t];
    const meta::Transition& b = expected.transitions[t];
    ASSERT_EQ(a.action.size(), 5);
    EXPECT_EQ(a.action, b.action) << "step " << t;
    EXPECT_EQ(a.state, b.state);
    if (!a.terminal) {
      EXPECT_EQ(a.next_candidates.rows(), 5);
    }
    // [a; μ; σ; aμ; aσ]
    EXPECT_DOUBLE_EQ(a.action(3), a.action(0) * a.action(1));
    EXPECT_DOUBLE_EQ(a.action(4), a.action(0) * a.action(2));
    EXPECT_GE(a.action(2), 0.0);
    some_reward_differs = some_reward_differs || a.reward != b.reward;
  }
  EXPECT_TRUE(some_reward_differs);
  EXPECT_EQ(realised.final_error, expected.final_error);
  // Same seed, same expected rewards.
  const EpisodeOutcome again = RunTrainingEpisode(net, rat, o, 0.3, 17);
  for (std::size_t t = 0; t < again.transitions.size(); ++t)
    EXPECT_EQ(again.transitions[t].reward, expected.transitions[t].reward);
  o.reward_samples = -1;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("reward_samples"), std::string::npos);
}

TEST(AdmetsTrainingTest, SameSeedSameWeightsWithOneAndTwoWorkers) {
  TrainingSummary s1, s2;
  const std::optional<TrainingResult> a = TrainAdmetsAcquisition(Quick(5, 1), {}, nullptr, &s1);
  const std::optional<TrainingResult> b = TrainAdmetsAcquisition(Quick(5, 2), {}, nullptr, &s2);
  ASSERT_TRUE(a.has_value()) << s1.BriefReport();
  ASSERT_TRUE(b.has_value()) << s2.BriefReport();
  EXPECT_GT(a->updates, 0u);
  EXPECT_EQ(a->network.GetParameters(), b->network.GetParameters());
  EXPECT_EQ(a->network.encoder().normalization().shift, b->network.encoder().normalization().shift);
  ASSERT_EQ(a->validation.size(), b->validation.size());
  for (std::size_t k = 0; k < a->validation.size(); ++k) {
    EXPECT_EQ(a->validation[k].info_gain_pooled, b->validation[k].info_gain_pooled);
  }
  const std::optional<TrainingResult> c = TrainAdmetsAcquisition(Quick(6, 2), {}, nullptr, &s2);
  ASSERT_TRUE(c.has_value());
  EXPECT_NE(a->network.GetParameters(), c->network.GetParameters()) << "the seed matters";
}

TEST(AdmetsTrainingTest, ResumeFromACheckpointIsBitIdentical) {
  const std::filesystem::path dir = TempDir("resume");
  const std::filesystem::path file = dir / "c.ckpt";
  const AdmetsTrainingOptions o = Quick(7, 2);
  TrainingHooks hooks;
  hooks.checkpoint_every = 8;
  int written = 0;
  hooks.checkpoint = [&](const TrainingCheckpoint& c) {
    if (c.episodes_done == 8) {
      std::string why;
      ASSERT_TRUE(WriteTrainingCheckpoint(file, c, &why)) << why;
      ++written;
    }
  };
  TrainingSummary s;
  const std::optional<TrainingResult> full = TrainAdmetsAcquisition(o, hooks, nullptr, &s);
  ASSERT_TRUE(full.has_value()) << s.BriefReport();
  ASSERT_EQ(written, 1);
  const acquisition::AcquisitionNetwork probe(o.architecture);
  std::string why;
  const std::optional<TrainingCheckpoint> c =
      ReadTrainingCheckpoint(file, probe.num_parameters(), &why);
  ASSERT_TRUE(c.has_value()) << why;
  EXPECT_EQ(c->episodes_done, 8);
  const std::optional<TrainingResult> resumed = TrainAdmetsAcquisition(o, {}, &*c, &s);
  ASSERT_TRUE(resumed.has_value()) << s.BriefReport();
  EXPECT_EQ(full->network.GetParameters(), resumed->network.GetParameters());
  EXPECT_EQ(full->selected_episodes, resumed->selected_episodes);
  // A checkpoint for another network size is refused.
  EXPECT_FALSE(ReadTrainingCheckpoint(file, probe.num_parameters() + 1, &why).has_value());
  std::filesystem::remove_all(dir);
}

TEST(AdmetsTrainingTest, SmokeRunWritesAnArtifactThatLoadsAndProposes) {
  const AdmetsTrainingOptions o = Quick(8, 2);
  TrainingSummary s;
  int progress_calls = 0;
  TrainingHooks hooks;
  hooks.progress = [&](const TrainingProgress& p) {
    ++progress_calls;
    EXPECT_LE(p.episodes_done, p.episodes_total);
  };
  const std::optional<TrainingResult> r = TrainAdmetsAcquisition(o, hooks, nullptr, &s);
  ASSERT_TRUE(r.has_value()) << s.BriefReport();
  EXPECT_EQ(progress_calls, 4);
  EXPECT_EQ(r->episodes, 16);
  ASSERT_EQ(r->validation.size(), 2u);
  EXPECT_TRUE(std::isfinite(r->validation.back().info_gain_pooled));
  const nlohmann::json doc = AcquisitionArtifactToJson(MakeArtifact(*r, o));
  EXPECT_EQ(doc.at("metadata").at("seed"), 8);
  EXPECT_EQ(doc.at("metadata").at("training_distribution").at("real_rats_seen"), false);

  const std::filesystem::path dir = TempDir("smoke");
  {
    std::ofstream out(dir / "acquisition.json");
    out << doc.dump();
  }
  std::string why;
  const std::optional<AdmetsArtifacts> art = LoadAdmetsArtifacts(dir, &why);
  ASSERT_TRUE(art.has_value()) << why;
  ASSERT_NE(art->acquisition, nullptr);
  EXPECT_EQ(art->acquisition_sha256.size(), 64u);
  EXPECT_EQ(art->acquisition_metadata.at("episodes"), 16);
  EXPECT_EQ(art->acquisition->GetParameters(), r->network.GetParameters());
  // With a training λ1 the shipped Q is scaled by it (the default λ1 = 1 then decides as trained).
  AdmetsTrainingOptions scaled = o;
  scaled.dqn.lambda1 = 3.0;
  const AcquisitionArtifact a3 = MakeArtifact(*r, scaled);
  acquisition::QFunction::Workspace qws;
  const Eigen::VectorXd z = Eigen::VectorXd::Constant(o.architecture.encoder.embedding_size, 0.3);
  // One candidate input per query row (the default query size is 5: [a; μ; σ; aμ; aσ]).
  const Eigen::VectorXd u = Eigen::VectorXd::Constant(o.architecture.query_size, 1.5);
  EXPECT_NEAR(a3.network.Q(u, z, &qws), 3.0 * r->network.Q(u, z, &qws), 1e-12);
  const std::unique_ptr<policy::Policy> meta =
      MakeAdmetsPolicy("meta", *art, AdmetsPolicyOptions{}, &why);
  ASSERT_NE(meta, nullptr) << why;
  EXPECT_EQ(meta->name(), "meta");
  ReplayOptions ro = o.environment;
  ro.trials = 1;
  ro.steps = 3;
  std::mt19937_64 rng(1);
  const SyntheticSubject rat("smoke", SampleSyntheticRat(o.rats, rng));
  ReplaySummary rs;
  const std::optional<ReplayResult> replay = RunReplay(rat, *meta, ro, &rs);
  ASSERT_TRUE(replay.has_value()) << rs.BriefReport();
  EXPECT_GT(replay->proposals, 0);
  // Malformed artifacts are errors, never silently ignored.
  {
    std::ofstream out(dir / "acquisition.json", std::ios::trunc);
    out << "{\"kind\": \"admets_acquisition\", \"format_version\": 1}";
  }
  EXPECT_FALSE(LoadAdmetsArtifacts(dir, &why).has_value());
  EXPECT_NE(why.find("network"), std::string::npos) << why;
  {
    std::ofstream out(dir / "acquisition.json", std::ios::trunc);
    out << "not json";
  }
  EXPECT_FALSE(LoadAdmetsArtifacts(dir, &why).has_value());
  std::filesystem::remove_all(dir);
}

TEST(AdmetsTrainingTest, MetaWithoutTheArtifactIsRefusedWithAReason) {
  const std::filesystem::path dir = TempDir("absent");
  std::string why;
  const std::optional<AdmetsArtifacts> art = LoadAdmetsArtifacts(dir, &why);
  ASSERT_TRUE(art.has_value()) << why;
  EXPECT_EQ(art->acquisition, nullptr);
  EXPECT_EQ(MakeAdmetsPolicy("meta", *art, AdmetsPolicyOptions{}, &why), nullptr);
  EXPECT_NE(why.find("acquisition.json"), std::string::npos) << why;
  EXPECT_EQ(AdmetsPolicyNames().front(), "meta");
  std::filesystem::remove_all(dir);
}

TEST(AdmetsTrainingTest, ShippedArtifactLoadsAndNeverSawTheRealRats) {
  std::string why;
  const std::optional<AdmetsArtifacts> art =
      LoadAdmetsArtifacts(SAFETUNE_SOURCE_DIR "/models/admets", &why);
  ASSERT_TRUE(art.has_value()) << why;
  ASSERT_NE(art->acquisition, nullptr);
  EXPECT_EQ(art->acquisition_metadata.at("training_distribution").at("kind"),
            "synthetic_sigmoid_rats");
  EXPECT_EQ(art->acquisition_metadata.at("training_distribution").at("real_rats_seen"), false);
  EXPECT_GE(art->acquisition_metadata.at("validation").size(), 1u);
}

}  // namespace
}  // namespace safetune::admets
