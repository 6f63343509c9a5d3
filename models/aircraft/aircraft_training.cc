#include "models/aircraft/aircraft_training.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <utility>

#include "engine/eval/metrics.h"
#include "engine/meta/checkpoint_io.h"
#include "engine/nn/random.h"
#include "models/aircraft/aircraft_bench.h"

namespace safetune::aircraft {

namespace {

constexpr const char* kArtifactKind = "aircraft_acquisition";
constexpr int kArtifactVersion = 1;
constexpr int kS = LearningFrame::kStateSize;
constexpr int kM = LearningFrame::kControlSize;

double Seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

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
  return nlohmann::json{{"format_version", kArtifactVersion},
                        {"kind", kArtifactKind},
                        {"metadata", artifact.metadata},
                        {"network", acquisition::AcquisitionNetworkToJson(artifact.network)}};
}

std::optional<AircraftArtifact> AircraftArtifactFromJson(const nlohmann::json& doc,
                                                         std::string* why) {
  auto fail = [&](const std::string& msg) -> std::optional<AircraftArtifact> {
    if (why) *why = msg;
    return std::nullopt;
  };
  if (!doc.is_object()) return fail("not a JSON object");
  if (!doc.contains("kind") || !doc.at("kind").is_string() ||
      doc.at("kind").get<std::string>() != kArtifactKind)
    return fail(std::string("kind must be \"") + kArtifactKind + "\"");
  if (!doc.contains("format_version") || !doc.at("format_version").is_number_integer() ||
      doc.at("format_version").get<long long>() != kArtifactVersion)
    return fail("format_version must be " + std::to_string(kArtifactVersion));
  AircraftArtifact a;
  if (doc.contains("metadata")) {
    if (!doc.at("metadata").is_object()) return fail("metadata must be an object");
    a.metadata = doc.at("metadata");
  }
  if (!doc.contains("network")) return fail("network: missing");
  std::string inner;
  std::optional<acquisition::AcquisitionNetwork> net =
      acquisition::AcquisitionNetworkFromJson(doc.at("network"), nullptr, &inner);
  if (!net) return fail("network: " + inner);
  const acquisition::AcquisitionNetwork::Architecture& arch = net->architecture();
  if (arch.encoder.action_size != kM || arch.encoder.outcome_size != kS ||
      arch.query_size % kM != 0 || arch.query_size < kM || arch.query_size > 4 * kM)
    return fail(
        "network: an aircraft acquisition network has 4 actions, 13 outcomes and 4*T "
        "query inputs (T in [1, 4]); stored " +
        acquisition::Describe(arch));
  a.network = std::move(*net);
  return a;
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

// Mean and std of each step entry over the last state of every episode (std floored at 1e-3).
acquisition::HistoryEncoder::Normalization NormalizationFrom(
    const std::vector<AircraftEpisode>& episodes, int step_size) {
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(step_size), sq = Eigen::VectorXd::Zero(step_size);
  double count = 0.0;
  for (const AircraftEpisode& e : episodes) {
    if (e.transitions.empty()) continue;
    const Eigen::MatrixXd& s = e.transitions.back().state;
    for (Eigen::Index c = 0; c < s.cols(); ++c) {
      sum += s.col(c);
      sq += s.col(c).cwiseProduct(s.col(c));
      count += 1.0;
    }
  }
  acquisition::HistoryEncoder::Normalization n;
  if (count < 1.0) {
    n.shift = Eigen::VectorXd::Zero(step_size);
    n.scale = Eigen::VectorXd::Ones(step_size);
    return n;
  }
  n.shift = sum / count;
  n.scale = (sq / count - n.shift.cwiseProduct(n.shift)).cwiseMax(0.0).cwiseSqrt().cwiseMax(1e-3);
  return n;
}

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

std::optional<AircraftTrainingResult> TrainAircraftAcquisition(
    const AircraftTrainingOptions& options, const AircraftTrainingHooks& hooks,
    const AircraftTrainingCheckpoint* resume, const MilpSolver& solver,
    AircraftTrainingSummary* summary) {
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
  const auto start = std::chrono::steady_clock::now();
  const int K = options.episodes_per_round;
  const int updates_per_round =
      static_cast<int>(std::lround(options.updates_per_episode * static_cast<double>(K)));
  const int workers = options.workers;
  const int step_size = options.architecture.encoder.step_size();

  acquisition::AcquisitionNetwork initial(options.architecture);
  {
    std::mt19937_64 init_rng(eval::DeriveSeed(options.seed, 0x1417));
    initial.Initialize(&init_rng);
  }
  meta::DqnOptions dqn = options.dqn;
  dqn.seed = eval::DeriveSeed(options.seed, 0xd9);
  meta::DqnTrainer trainer(initial, dqn);
  AircraftTrainingCheckpoint state;
  double seconds_before = 0.0;
  if (resume != nullptr) {
    state = *resume;
    seconds_before = resume->seconds;
    acquisition::AcquisitionNetwork normalized = initial;
    normalized.mutable_encoder().set_normalization(resume->normalization);
    trainer = meta::DqnTrainer(normalized, dqn);
    trainer.Restore(resume->dqn);
    state.dqn = meta::DqnState{};
  }
  const meta::ParallelFor parallel = meta::ThreadedFor(workers);
  const double decay_episodes =
      std::max(1.0, options.explore_decay_fraction * static_cast<double>(options.episodes));
  auto explore_of = [&](int episode) {
    if (episode < K) return -1.0;  // the first round explores uniformly (and sets normalization)
    const double f = std::min(1.0, static_cast<double>(episode) / decay_episodes);
    return options.explore_start + f * (options.explore_end - options.explore_start);
  };
  const std::vector<std::pair<std::string, DamageVector>> validation_cases =
      ValidationDamages(options);
  auto validate = [&](int episodes_done) {
    const auto t0 = std::chrono::steady_clock::now();
    const acquisition::AcquisitionNetwork snapshot = trainer.online();
    const AircraftBenchOptions bench = ValidationBench(options, &snapshot);
    AircraftValidation v;
    v.episodes = episodes_done;
    v.summary =
        EvaluatePolicy(*frame, validation_cases, AircraftPolicy::kMeta, bench, solver, workers);
    v.gain_pooled = v.summary.at("gain_pooled").get<double>();
    v.seconds = Seconds(t0);
    state.validation.push_back(v);
    if (state.best_episodes < 0 || v.gain_pooled > state.best_score) {
      state.best_score = v.gain_pooled;
      state.best_episodes = episodes_done;
      state.best_parameters = snapshot.GetParameters();
    }
  };

  AircraftTrainingProgress progress;
  progress.episodes_total = options.episodes;
  if (!state.validation.empty()) progress.last_validation = state.validation.back();
  int last_checkpoint = state.episodes_done;
  int next_validation = (state.episodes_done / options.validate_every + 1) * options.validate_every;
  std::int64_t transitions = 0;
  while (state.episodes_done < options.episodes) {
    const int first = state.episodes_done;
    const int count = std::min(K, options.episodes - first);
    const acquisition::AcquisitionNetwork snapshot = trainer.online();
    std::vector<AircraftEpisode> outcomes(static_cast<std::size_t>(count));
    parallel(count, [&](int i) {
      const int episode = first + i;
      outcomes[static_cast<std::size_t>(i)] = RunAircraftTrainingEpisode(
          *frame, snapshot, TrainingDamage(options, episode), options, explore_of(episode),
          eval::DeriveSeed(options.seed, 0x200000000ULL + static_cast<std::uint64_t>(episode)),
          solver);
    });
    double gain = 0.0;
    for (int i = 0; i < count; ++i) {
      const AircraftEpisode& e = outcomes[static_cast<std::size_t>(i)];
      if (!e.ok) {
        *summary = {AircraftTrainingStatus::kEpisodeFailure,
                    "episode " + std::to_string(first + i) + ": " + e.message};
        return std::nullopt;
      }
      gain += e.info_gain / count;
    }
    if (first == 0) {
      state.normalization = NormalizationFrom(outcomes, step_size);
      acquisition::AcquisitionNetwork normalized = trainer.online();
      normalized.mutable_encoder().set_normalization(state.normalization);
      trainer = meta::DqnTrainer(normalized, dqn);
    }
    for (AircraftEpisode& e : outcomes) {
      for (meta::Transition& t : e.transitions) {
        trainer.Add(std::move(t));
        ++transitions;
      }
    }
    double loss = 0.0;
    int applied = 0;
    if (trainer.buffer().size() >= std::max(1, options.warmup_transitions)) {
      for (int k = 0; k < updates_per_round; ++k) {
        const meta::DqnUpdateReport r = trainer.Update(parallel);
        if (r.applied) {
          loss += r.loss;
          ++applied;
        }
      }
    }
    state.episodes_done = first + count;
    progress.episodes_done = state.episodes_done;
    progress.recent_info_gain = gain;
    progress.recent_loss = applied > 0 ? loss / applied : 0.0;
    const bool at_end = state.episodes_done == options.episodes;
    if (state.episodes_done >= next_validation || (at_end && hooks.final_validation)) {
      validate(state.episodes_done);
      progress.last_validation = state.validation.back();
      next_validation = (state.episodes_done / options.validate_every + 1) * options.validate_every;
    }
    progress.seconds = seconds_before + Seconds(start);
    if (hooks.progress) hooks.progress(progress);
    if (hooks.checkpoint && hooks.checkpoint_every > 0 &&
        (state.episodes_done - last_checkpoint >= hooks.checkpoint_every || at_end)) {
      state.seconds = progress.seconds;
      state.dqn = trainer.State();
      hooks.checkpoint(state);
      state.dqn = meta::DqnState{};
      last_checkpoint = state.episodes_done;
    }
  }

  AircraftTrainingResult result;
  result.network = trainer.online();
  result.final_parameters = trainer.online().GetParameters();
  if (state.best_parameters.size() > 0) result.network.SetParameters(state.best_parameters);
  result.selected_episodes = state.best_episodes;
  result.episodes = state.episodes_done;
  result.validation = state.validation;
  result.updates = trainer.updates();
  result.transitions = trainer.buffer().added();
  result.seconds = seconds_before + Seconds(start);
  *summary = {AircraftTrainingStatus::kOk, ""};
  return result;
}

AircraftArtifact MakeAircraftArtifact(const AircraftTrainingResult& result,
                                      const AircraftTrainingOptions& o) {
  AircraftArtifact a;
  a.network = result.network;
  // The meta objective is λ1 (Q − Q̄) + λ Φ⁻¹(p); training used λ1 = dqn.lambda1. The shipped Q
  // is scaled by it (last layer), so that the product's default λ1 = 1 decides as trained.
  if (o.dqn.lambda1 != 1.0) {
    nn::Dense& last = a.network.mutable_q_function().mutable_mlp().mutable_layers().back();
    last.weight *= o.dqn.lambda1;
    last.bias *= o.dqn.lambda1;
  }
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
}  // namespace

bool WriteAircraftCheckpoint(const std::filesystem::path& file, const AircraftTrainingCheckpoint& c,
                             std::string* why) {
  const std::filesystem::path tmp = file.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) {
      if (why) *why = "cannot write " + tmp.string();
      return false;
    }
    meta::CheckpointWriter w(&out);
    out.write(kMagic, 4);
    w.Pod(kCheckpointVersion);
    w.Pod<std::int32_t>(c.episodes_done);
    w.Pod(c.seconds);
    w.Vector(c.normalization.shift);
    w.Vector(c.normalization.scale);
    meta::WriteDqnState(&w, c.dqn);
    w.Pod<std::int64_t>(static_cast<std::int64_t>(c.validation.size()));
    for (const AircraftValidation& v : c.validation) {
      const std::string text = v.summary.dump();
      w.Pod<std::int32_t>(v.episodes);
      w.Pod(v.gain_pooled);
      w.Pod(v.seconds);
      w.Pod<std::int64_t>(static_cast<std::int64_t>(text.size()));
      out.write(text.data(), static_cast<std::streamsize>(text.size()));
    }
    w.Vector(c.best_parameters);
    w.Pod<std::int32_t>(c.best_episodes);
    w.Pod(c.best_score);
    if (!w.ok()) {
      if (why) *why = "write failed: " + tmp.string();
      return false;
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, file, ec);
  if (ec) {
    if (why) *why = "cannot rename " + tmp.string() + ": " + ec.message();
    return false;
  }
  return true;
}

std::optional<AircraftTrainingCheckpoint> ReadAircraftCheckpoint(const std::filesystem::path& file,
                                                                 int net_parameters, int step_size,
                                                                 std::string* why) {
  auto fail = [&](const std::string& msg) -> std::optional<AircraftTrainingCheckpoint> {
    if (why) *why = file.string() + ": " + msg;
    return std::nullopt;
  };
  std::ifstream in(file, std::ios::binary);
  if (!in) return fail("cannot be read");
  char magic[4];
  if (!in.read(magic, 4) || std::memcmp(magic, kMagic, 4) != 0)
    return fail("not an aircraft training checkpoint");
  meta::CheckpointReader r(&in);
  std::uint32_t version = 0;
  if (!r.Pod(&version) || version != kCheckpointVersion) return fail("unsupported version");
  AircraftTrainingCheckpoint c;
  std::int32_t i32 = 0;
  std::int64_t n = 0;
  bool ok = r.Pod(&i32);
  c.episodes_done = i32;
  ok = ok && r.Pod(&c.seconds) && r.Vector(&c.normalization.shift) &&
       r.Vector(&c.normalization.scale) && meta::ReadDqnState(&r, &c.dqn) && r.Pod(&n);
  if (!ok || n < 0 || n > 1000000) return fail("truncated");
  c.validation.resize(static_cast<std::size_t>(n));
  for (AircraftValidation& v : c.validation) {
    std::int64_t len = 0;
    ok = r.Pod(&i32) && r.Pod(&v.gain_pooled) && r.Pod(&v.seconds) && r.Pod(&len);
    v.episodes = i32;
    if (!ok || len < 0 || len > 100000000) return fail("truncated");
    std::string text(static_cast<std::size_t>(len), '\0');
    if (!in.read(text.data(), len)) return fail("truncated");
    v.summary = nlohmann::json::parse(text, nullptr, false);
    if (v.summary.is_discarded()) return fail("corrupt validation record");
  }
  ok = r.Vector(&c.best_parameters) && r.Pod(&i32);
  c.best_episodes = i32;
  ok = ok && r.Pod(&c.best_score);
  if (!ok) return fail("truncated");
  if (c.dqn.online.size() != net_parameters || c.dqn.target.size() != net_parameters ||
      c.dqn.adam_m.size() != net_parameters || c.dqn.adam_v.size() != net_parameters ||
      c.normalization.shift.size() != step_size || c.normalization.scale.size() != step_size ||
      (c.best_parameters.size() != 0 && c.best_parameters.size() != net_parameters))
    return fail("written for another network size");
  return c;
}

}  // namespace safetune::aircraft
