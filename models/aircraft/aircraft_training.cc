#include "models/aircraft/aircraft_training.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <utility>

#include "engine/common/seconds.h"
#include "engine/common/write_file_atomically.h"
#include "engine/eval/metrics.h"
#include "engine/meta/artifact_json.h"
#include "engine/meta/checkpoint_io.h"
#include "engine/meta/meta_trainer.h"
#include "engine/nn/random.h"
#include "models/aircraft/aircraft_bench.h"

namespace safetune::aircraft {

namespace {

constexpr const char* kArtifactKind = "aircraft_acquisition";
constexpr int kArtifactVersion = 1;
constexpr int kS = LearningFrame::kStateSize;
constexpr int kM = LearningFrame::kControlSize;

}  // namespace

acquisition::AcquisitionNetwork::Architecture AircraftArchitecture(int horizon) {
  acquisition::AcquisitionNetwork::Architecture a;
  a.encoder.action_size = kM;
  a.encoder.outcome_size = kS;
  a.encoder.hidden_size = 32;
  a.encoder.embedding_size = 16;
  a.query_size = kM * horizon;
  a.q_hidden_sizes = {8, 8};
  return a;
}

nlohmann::json AircraftArtifactToJson(const AircraftArtifact& artifact) {
  return meta::ArtifactToJson(kArtifactKind, kArtifactVersion, artifact.network, artifact.metadata);
}

std::optional<AircraftArtifact> AircraftArtifactFromJson(const nlohmann::json& doc,
                                                         std::string* why) {
  std::optional<meta::ArtifactDocument> d =
      meta::ArtifactFromJson(doc, kArtifactKind, kArtifactVersion, why);
  if (!d) return std::nullopt;
  const acquisition::AcquisitionNetwork::Architecture& arch = d->network.architecture();
  if (arch.encoder.action_size != kM || arch.encoder.outcome_size != kS ||
      arch.query_size % kM != 0 || arch.query_size < kM || arch.query_size > 4 * kM) {
    if (why)
      *why =
          "network: an aircraft acquisition network has 4 actions, 13 outcomes and 4*T query "
          "inputs (T in [1, 4]); stored " +
          acquisition::Describe(arch);
    return std::nullopt;
  }
  return AircraftArtifact{std::move(d->network), std::move(d->metadata)};
}

const char* ToString(AircraftTrainingStatus s) {
  switch (s) {
    case AircraftTrainingStatus::kOk: return "ok";
    case AircraftTrainingStatus::kInvalidOptions: return "invalid_options";
    case AircraftTrainingStatus::kEpisodeFailure: return "episode_failure";
    case AircraftTrainingStatus::kValidationFailure: return "validation_failure";
  }
  return "unknown";
}

std::string AircraftTrainingSummary::BriefReport() const {
  return std::string(ToString(status)) + (message.empty() ? "" : ": " + message);
}

bool AircraftTrainingOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& msg) {
    if (why) *why = msg;
    return false;
  };
  std::string inner;
  if (episodes < 1 || episodes > 10000000) return fail("episodes must be in [1, 1e7]");
  if (workers < 1 || workers > 256) return fail("workers must be in [1, 256]");
  if (episodes_per_round < 1) return fail("episodes_per_round must be >= 1");
  if (!(updates_per_episode >= 0.0 && updates_per_episode <= 1000.0))
    return fail("updates_per_episode must be in [0, 1000]");
  if (warmup_transitions < 0) return fail("warmup_transitions must be >= 0");
  if (decisions < 1) return fail("decisions must be >= 1");
  if (initial_actions < decision.min_transitions)
    return fail("initial_actions must be >= decision.min_transitions");
  if (!(initial_amplitude > 0.0 && initial_amplitude <= 1.0))
    return fail("initial_amplitude must be in (0, 1]");
  if (held_out_transitions < 2) return fail("held_out_transitions must be >= 2");
  if (candidate_draws < 0 || candidates_around_anchor < 0 ||
      candidate_draws + candidates_around_anchor > 4096)
    return fail("candidate_draws and candidates_around_anchor must be >= 0 (sum <= 4096)");
  if (!(explore_start >= 0.0 && explore_start <= 1.0 && explore_end >= 0.0 && explore_end <= 1.0))
    return fail("explore_start and explore_end must be in [0, 1]");
  if (!(explore_decay_fraction > 0.0 && explore_decay_fraction <= 1.0))
    return fail("explore_decay_fraction must be in (0, 1]");
  if (!(reward_floor > 0.0) || !std::isfinite(reward_floor))
    return fail("reward_floor must be > 0");
  if (!(reward_clip >= 0.0) || !std::isfinite(reward_clip)) return fail("reward_clip must be >= 0");
  if (!decision.IsValid(&inner)) return fail("decision." + inner);
  if (!frame.IsValid(&inner)) return fail("frame." + inner);
  if (!damage.IsValid(&inner)) return fail("damage." + inner);
  if (!architecture.IsValid(&inner)) return fail("architecture: " + inner);
  if (architecture.encoder.action_size != kM || architecture.encoder.outcome_size != kS ||
      architecture.query_size != kM * decision.horizon)
    return fail(
        "architecture: the aircraft needs action_size 4, outcome_size 13 and "
        "query_size 4*horizon");
  if (!dqn.IsValid(&inner)) return fail("dqn: " + inner);
  if (!(dqn.lambda1 > 0.0)) return fail("dqn: lambda1 must be > 0 (the shipped Q is scaled by it)");
  if (validation_damages < 1 || validation_trials < 1)
    return fail("validation needs >= 1 damage and trial");
  if (validate_every < 1) return fail("validate_every must be >= 1");
  if (validation_gap_candidates < 0) return fail("validation_gap_candidates must be >= 0");
  if (!(validation_time_limit_seconds > 0.0) || !std::isfinite(validation_time_limit_seconds))
    return fail("validation_time_limit_seconds must be finite and > 0");
  return true;
}

DamageVector TrainingDamage(const AircraftTrainingOptions& o, int episode) {
  std::mt19937_64 rng(
      eval::DeriveSeed(o.seed, 0x100000000ULL + static_cast<std::uint64_t>(episode)));
  return DamageSampler(o.damage).Sample(&rng);
}

std::vector<std::pair<std::string, DamageVector>> ValidationDamages(
    const AircraftTrainingOptions& o) {
  std::vector<std::pair<std::string, DamageVector>> out;
  const DamageSampler sampler(o.damage);
  for (int k = 0; k < o.validation_damages; ++k) {
    std::mt19937_64 rng(eval::DeriveSeed(o.validation_seed, static_cast<std::uint64_t>(k)));
    out.push_back({"validation_" + std::to_string(k), sampler.Sample(&rng)});
  }
  return out;
}

AircraftEpisode RunAircraftTrainingEpisode(const LearningFrame& frame,
                                           const acquisition::AcquisitionNetwork& net,
                                           const DamageVector& damage,
                                           const AircraftTrainingOptions& o, double explore,
                                           std::uint64_t seed, const MilpSolver& solver) {
  AircraftEpisode out;
  const HeldOutTransitions held =
      MakeHeldOutTransitions(frame, damage, o.held_out_transitions, eval::DeriveSeed(seed, 3));
  Flight flight(frame, damage, StartOf(frame, damage));
  if (!flight.alive()) {
    out.ok = false;
    out.message = flight.ended();
    return out;
  }
  Eigen::VectorXd u =
      flight.Excite(o.initial_actions, o.initial_amplitude, eval::DeriveSeed(seed, 1));
  std::mt19937_64 explore_rng(eval::DeriveSeed(seed, 2));
  const int T = o.decision.horizon;
  double e_prev = 0.0, denominator = 1.0;
  acquisition::HistoryEncoder::Workspace ews;
  for (int t = 0; t <= o.decisions; ++t) {
    DecisionOptions opt = o.decision;
    opt.seed = eval::DeriveSeed(seed, 100 + static_cast<std::uint64_t>(t));
    const bool last = t == o.decisions || !flight.alive();
    DecisionContext c;
    std::string why;
    DecisionStatus st = DecisionStatus::kOk;
    if (last) {
      c.fit = FitDynamics(flight.log(), opt, &c.ensemble);
      if (!c.fit.IsUsable()) st = DecisionStatus::kFitFailed;
    } else {
      st = CheckDecisionInputs(flight.log(), flight.x(), u, opt, &why);
      if (st == DecisionStatus::kOk)
        st = PrepareDecision(frame, flight.log(), flight.x(), u, opt, &c, &why);
    }
    if (!c.fit.IsUsable()) {
      // No model, no reward: the episode stops here (the last transition stays terminal).
      if (t == 0) {
        out.ok = false;
        out.message = "first fit: " + c.fit.BriefReport();
        return out;
      }
      out.ended = "fit_failed";
      break;
    }
    const double e = NormalizedMse(c.ensemble, opt.target, held);
    if (t == 0) {
      out.initial_error = e;
      denominator = std::max(e, o.reward_floor);
    } else {
      double r = (e_prev - e) / denominator;
      if (o.reward_clip > 0.0) r = std::clamp(r, -o.reward_clip, o.reward_clip);
      out.transitions.back().reward = r;
    }
    e_prev = e;
    out.final_error = e;
    if (last) {
      if (!flight.alive()) out.ended = flight.ended();
      break;
    }
    if (st != DecisionStatus::kOk) {  // linearization failed: fail closed, stop
      out.ended = ToString(st);
      break;
    }
    const Eigen::MatrixXd steps = EncoderSteps(flight.log(), c.ensemble, opt.target);
    FeasibleDraw anchor;
    SequenceProposal anchor_milp;
    const bool have_anchor = AnchorSequence(c, opt, solver, &anchor, &anchor_milp);
    std::mt19937_64 cand_rng(eval::DeriveSeed(seed, 200 + static_cast<std::uint64_t>(t)));
    const std::vector<FeasibleDraw> cand =
        SequenceCandidates(c, have_anchor ? &anchor : nullptr, o.candidate_draws,
                           o.candidates_around_anchor, opt.milp.max_sample_draws, &cand_rng);
    const int k = static_cast<int>(cand.size());
    Eigen::MatrixXd U(kM * T, k);
    Eigen::VectorXd bonus(k);
    for (int i = 0; i < k; ++i) {
      U.col(i) = cand[static_cast<std::size_t>(i)].action;
      bonus(i) = LevelReward(c.spec, cand[static_cast<std::size_t>(i)].level);
    }
    if (!out.transitions.empty()) {
      meta::Transition& prev = out.transitions.back();
      prev.next_state = steps;
      prev.next_candidates = U;
      prev.next_bonus = bonus;
      prev.terminal = k == 0;
    }
    if (k == 0) {
      out.ended = "no_safe_action";
      break;
    }
    int choice = 0;
    if (explore < 0.0 || nn::UniformOpen01(&explore_rng) < explore) {
      choice = std::min(k - 1, static_cast<int>(nn::UniformOpen01(&explore_rng) * k));
    } else {
      const Eigen::VectorXd q = meta::QOfCandidates(net, steps, U);
      const Eigen::VectorXd value = o.dqn.lambda1 * q + bonus;
      value.maxCoeff(&choice);
    }
    meta::Transition tr;
    tr.state = steps;
    tr.action = U.col(choice);
    tr.terminal = true;  // until the next decision completes it
    out.transitions.push_back(std::move(tr));
    for (int s = 0; s < T && flight.alive(); ++s) {
      u = U.col(choice).segment(kM * s, kM);
      flight.Apply(u);
    }
    ++out.decisions;
    if (flight.alive() && frame.L1Distance(flight.x()) <= 1.0) ++out.returned_l1;
  }
  out.info_gain = (out.initial_error - out.final_error) / denominator;
  return out;
}

namespace {

AircraftBenchOptions ValidationBench(const AircraftTrainingOptions& o,
                                     const acquisition::AcquisitionNetwork* net) {
  AircraftBenchOptions b;
  b.held_out = HeldOutKind::kSynthetic;
  b.trials = o.validation_trials;
  b.decisions = o.decisions;
  b.initial_actions = o.initial_actions;
  b.initial_amplitude = o.initial_amplitude;
  b.held_out_transitions = o.held_out_transitions;
  b.seed = o.validation_seed;
  b.decision = o.decision;
  b.decision.lambda1 = o.dqn.lambda1;  // the unscaled online Q, weighted as in training
  b.decision.gap_candidates = o.validation_gap_candidates;
  b.decision.milp.solver.time_limit_seconds = o.validation_time_limit_seconds;
  b.frame = o.frame;
  b.meta = net;
  b.policies = {AircraftPolicy::kMeta};
  return b;
}

}  // namespace

namespace {

// The aircraft parts of meta-training (engine/meta/meta_trainer.h): damaged flights from the
// training damage stream, validation by the real meta rule (Decide → MILP) on held-out damages.
class AircraftEnvironment final : public meta::MetaEnvironment {
 public:
  AircraftEnvironment(const AircraftTrainingOptions& options, const LearningFrame& frame,
                      const MilpSolver& solver, const meta::FanOut* fan_out)
      : options_(options),
        frame_(frame),
        solver_(solver),
        fan_out_(fan_out),
        cases_(ValidationDamages(options)) {}

  meta::Episode RunEpisode(const acquisition::AcquisitionNetwork& net, int index, double explore,
                           std::uint64_t seed) const override {
    AircraftEpisode e = RunAircraftTrainingEpisode(frame_, net, TrainingDamage(options_, index),
                                                   options_, explore, seed, solver_);
    return {std::move(e.transitions), e.info_gain, e.ok, std::move(e.message)};
  }

  std::optional<double> Validate(const acquisition::AcquisitionNetwork& net, int episodes_done,
                                 std::string*) override {
    const auto t0 = std::chrono::steady_clock::now();
    const AircraftBenchOptions bench = ValidationBench(options_, &net);
    AircraftValidation v;
    v.episodes = episodes_done;
    v.summary = EvaluatePolicy(frame_, cases_, AircraftPolicy::kMeta, bench, solver_,
                               options_.workers, fan_out_);
    v.gain_pooled = v.summary.at("gain_pooled").get<double>();
    v.seconds = Seconds(t0);
    records.push_back(v);
    return v.gain_pooled;
  }

  std::vector<AircraftValidation> records;

 private:
  const AircraftTrainingOptions& options_;
  const LearningFrame& frame_;
  const MilpSolver& solver_;
  const meta::FanOut* fan_out_;
  const std::vector<std::pair<std::string, DamageVector>> cases_;
};

meta::MetaTrainingOptions LoopOptions(const AircraftTrainingOptions& o, bool final_validation) {
  meta::MetaTrainingOptions m;
  m.episodes = o.episodes;
  m.seed = o.seed;
  m.workers = o.workers;
  m.episodes_per_round = o.episodes_per_round;
  m.updates_per_episode = o.updates_per_episode;
  m.warmup_transitions = std::max(1, o.warmup_transitions);
  m.validate_every = o.validate_every;
  m.final_validation = final_validation;
  m.explore_start = o.explore_start;
  m.explore_end = o.explore_end;
  m.explore_decay_fraction = o.explore_decay_fraction;
  m.architecture = o.architecture;
  m.dqn = o.dqn;
  return m;
}

}  // namespace

std::optional<AircraftTrainingResult> TrainAircraftAcquisition(
    const AircraftTrainingOptions& options, const AircraftTrainingHooks& hooks,
    const AircraftTrainingCheckpoint* resume, const MilpSolver& solver,
    AircraftTrainingSummary* summary) {
  const auto start = std::chrono::steady_clock::now();
  std::string why;
  if (!options.IsValid(&why)) {
    *summary = {AircraftTrainingStatus::kInvalidOptions, why};
    return std::nullopt;
  }
  std::unique_ptr<LearningFrame> frame = LearningFrame::Create(options.frame, &why);
  if (frame == nullptr) {
    *summary = {AircraftTrainingStatus::kInvalidOptions, "frame: " + why};
    return std::nullopt;
  }
  AircraftEnvironment env(options, *frame, solver, hooks.fan_out);
  meta::MetaTrainer loop(LoopOptions(options, hooks.final_validation), &env, hooks.fan_out);
  if (resume != nullptr) {
    loop.Restore(*resume);
    env.records = resume->validation;
  }
  const meta::MetaSummary s = loop.Run(hooks.Bind(&env.records));
  if (!s.IsUsable()) {
    *summary = {s.status == meta::MetaStatus::kEpisodeFailure
                    ? AircraftTrainingStatus::kEpisodeFailure
                    : AircraftTrainingStatus::kValidationFailure,
                s.message};
    return std::nullopt;
  }
  AircraftTrainingResult result;
  result.network = loop.Selected();
  result.final_parameters = loop.dqn().online().GetParameters();
  result.selected_episodes = loop.state().best_episodes;
  result.episodes = loop.state().episodes_done;
  result.validation = env.records;
  result.updates = loop.dqn().updates();
  result.transitions = loop.dqn().buffer().added();
  result.seconds = (resume != nullptr ? resume->seconds : 0.0) + Seconds(start);
  *summary = {AircraftTrainingStatus::kOk, ""};
  return result;
}

AircraftArtifact MakeAircraftArtifact(const AircraftTrainingResult& result,
                                      const AircraftTrainingOptions& o) {
  AircraftArtifact a;
  a.network = result.network;
  // The meta objective is λ1 (Q − Q̄) + λ Φ⁻¹(p); training used λ1 = dqn.lambda1.
  meta::ScaleQ(o.dqn.lambda1, &a.network);
  nlohmann::json validation = nlohmann::json::array();
  for (const AircraftValidation& v : result.validation)
    validation.push_back(
        {{"episodes", v.episodes}, {"seconds", v.seconds}, {"summary", v.summary}});
  const DamageSampler::Options& d = o.damage;
  a.metadata = {
      {"seed", o.seed},
      {"episodes", result.episodes},
      {"workers", o.workers},
      {"training_seconds", result.seconds},
      {"updates", result.updates},
      {"transitions", result.transitions},
      {"selected_episodes", result.selected_episodes},
      {"validation", validation},
      {"q_scale", o.dqn.lambda1},
      {"validation_set",
       {{"damages", o.validation_damages},
        {"trials_per_damage", o.validation_trials},
        {"seed", o.validation_seed},
        {"milp_time_limit_seconds", o.validation_time_limit_seconds},
        {"score",
         "gain_pooled of the bench's flights (EvaluatePolicy) with the meta rule "
         "decided by the CBC MILP (Decide), lambda1 as trained; sampled_gap_* = MILP "
         "value - best sampled candidate value per decision"}}},
      {"training_distribution",
       {{"kind", "DamageSampler"},
        {"seed_stream",
         "DeriveSeed(seed, 2^32 + episode); held-out synthetic uses 9001 + c and "
         "validation DeriveSeed(validation_seed, k)"},
        {"wing_tip", {d.wing_tip_probability, d.wing_tip_min, d.wing_tip_max}},
        {"vertical_tail", {d.vertical_tail_probability, d.vertical_tail_min, d.vertical_tail_max}},
        {"stabilizer", {d.stabilizer_probability, d.stabilizer_min, d.stabilizer_max}},
        {"surface_fault_probability", d.surface_fault_probability},
        {"engine_probability", d.engine_probability},
        {"nasa_cases_seen", false}}},
      {"options",
       {{"decisions", o.decisions},
        {"horizon", o.decision.horizon},
        {"hold_steps", o.frame.hold_steps},
        {"epsilon", o.decision.epsilon},
        {"max_rate", o.decision.max_rate},
        {"level_reward", o.decision.level_reward},
        {"target", ToString(o.decision.target)},
        {"ensemble_members", o.decision.ensemble.num_members},
        {"initial_actions", o.initial_actions},
        {"initial_amplitude", o.initial_amplitude},
        {"held_out_transitions", o.held_out_transitions},
        {"candidate_draws", o.candidate_draws},
        {"candidates_around_anchor", o.candidates_around_anchor},
        {"episodes_per_round", o.episodes_per_round},
        {"updates_per_episode", o.updates_per_episode},
        {"warmup_transitions", o.warmup_transitions},
        {"reward",
         "(e_t - e_{t+1}) / max(e_0, floor), e = NormalizedMse (nine flight entries), "
         "clipped to [-reward_clip, reward_clip]"},
        {"reward_clip", o.reward_clip},
        {"explore_start", o.explore_start},
        {"explore_end", o.explore_end},
        {"explore_decay_fraction", o.explore_decay_fraction},
        {"gamma", o.dqn.gamma},
        {"tau", o.dqn.tau},
        {"batch_size", o.dqn.batch_size},
        {"replay_capacity", o.dqn.replay_capacity},
        {"huber_delta", o.dqn.huber_delta},
        {"lambda1", o.dqn.lambda1},
        {"double_q", o.dqn.double_q},
        {"learning_rate", o.dqn.adam.learning_rate},
        {"architecture", acquisition::Describe(o.architecture)},
        {"step_vector", "[u; x'; ensemble mean of x' at (x, u); ensemble std] (EncoderSteps)"}}}};
  return a;
}

// ---------------------------------------------------------------------------------------------
// Binary checkpoints: "STAC" magic, version, then the fields in a fixed order
// (engine/meta/checkpoint_io.h for the DQN state).
namespace {
constexpr char kMagic[4] = {'S', 'T', 'A', 'C'};
constexpr std::uint32_t kCheckpointVersion = 1;

void WriteRecord(meta::CheckpointWriter* w, const AircraftValidation& v) {
  const std::string text = v.summary.dump();
  w->Pod<std::int32_t>(v.episodes);
  w->Pod(v.gain_pooled);
  w->Pod(v.seconds);
  w->Bytes(text);
}

bool ReadRecord(meta::CheckpointReader* r, AircraftValidation* v) {
  std::int32_t i32 = 0;
  std::string text;
  if (!r->Pod(&i32) || !r->Pod(&v->gain_pooled) || !r->Pod(&v->seconds) || !r->Bytes(&text))
    return false;
  v->episodes = i32;
  v->summary = nlohmann::json::parse(text, nullptr, false);
  return !v->summary.is_discarded();  // a corrupt validation record reads as truncated
}

}  // namespace

bool WriteAircraftCheckpoint(const std::filesystem::path& file, const AircraftTrainingCheckpoint& c,
                             std::string* why) {
  return WriteFileAtomically(
      file,
      [&](std::ostream& out) {
        meta::WriteMetaCheckpoint<AircraftValidation>(&out, kMagic, kCheckpointVersion, c,
                                                      WriteRecord);
        return static_cast<bool>(out);
      },
      why);
}

std::optional<AircraftTrainingCheckpoint> ReadAircraftCheckpoint(const std::filesystem::path& file,
                                                                 int net_parameters, int step_size,
                                                                 std::string* why) {
  std::ifstream in(file, std::ios::binary);
  AircraftTrainingCheckpoint c;
  std::string inner = "cannot be read";
  if (!in ||
      !meta::ReadMetaCheckpoint<AircraftValidation>(&in, kMagic, kCheckpointVersion, net_parameters,
                                                    step_size, ReadRecord, &c, &inner)) {
    if (why) *why = file.string() + ": " + inner;
    return std::nullopt;
  }
  return c;
}

}  // namespace safetune::aircraft
