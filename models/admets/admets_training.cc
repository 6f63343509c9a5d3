#include "models/admets/admets_training.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <random>
#include <sstream>
#include <utility>

#include "engine/common/seconds.h"
#include "engine/common/write_file_atomically.h"
#include "engine/eval/metrics.h"
#include "engine/meta/artifact_json.h"
#include "engine/meta/checkpoint_io.h"
#include "engine/meta/meta_trainer.h"
#include "engine/nn/random.h"
#include "engine/policy/baselines.h"
#include "engine/policy/meta_policy.h"
#include "models/admets/admets_surrogate.h"
#include "models/admets/rat_twin.h"

namespace safetune::admets {

namespace {
constexpr const char* kArtifactKind = "admets_acquisition";
constexpr int kArtifactVersion = 1;
}  // namespace

nlohmann::json AcquisitionArtifactToJson(const AcquisitionArtifact& artifact) {
  return meta::ArtifactToJson(kArtifactKind, kArtifactVersion, artifact.network, artifact.metadata);
}

std::optional<AcquisitionArtifact> AcquisitionArtifactFromJson(const nlohmann::json& doc,
                                                               std::string* why) {
  std::optional<meta::ArtifactDocument> d =
      meta::ArtifactFromJson(doc, kArtifactKind, kArtifactVersion, why);
  if (!d) return std::nullopt;
  const acquisition::AcquisitionNetwork::Architecture& arch = d->network.architecture();
  if (arch.encoder.action_size != 1 || arch.encoder.outcome_size != 1 ||
      !policy::IsMetaQuerySize(arch.query_size)) {
    if (why)
      *why =
          "network: an ADMETS acquisition network has one action, one outcome and 1, 3 or 5 query "
          "inputs (policy::MetaQueryInputs); stored " +
          acquisition::Describe(arch);
    return std::nullopt;
  }
  return AcquisitionArtifact{std::move(d->network), std::move(d->metadata)};
}

// ---------------------------------------------------------------------------------------------
namespace {

// The nearest allowed grid index to `amplitude` (ties: the lower one).
int NearestAllowed(const Eigen::VectorXd& grid, const std::vector<int>& allowed, double amplitude) {
  int best = allowed.front();
  double best_d = std::abs(grid(best) - amplitude);
  for (int g : allowed) {
    const double d = std::abs(grid(g) - amplitude);
    if (d < best_d) {
      best_d = d;
      best = g;
    }
  }
  return best;
}

// The model's safe-optimum estimate index (the lowest grid point when its safe set is empty).
int EstimateIndex(const policy::GridModel& model, const policy::SafetyLimits& limits,
                  const policy::History& history) {
  const policy::SafeSet safe = policy::ComputeSafeSet(model, limits, history);
  const int e = eval::ModelSafeOptimumIndex(model, safe);
  return e >= 0 ? e : 0;
}

}  // namespace

std::string_view ToString(TrainingStatus s) {
  switch (s) {
    case TrainingStatus::kOk: return "ok";
    case TrainingStatus::kInvalidOptions: return "invalid_options";
    case TrainingStatus::kEpisodeFailure: return "episode_failure";
    case TrainingStatus::kValidationFailure: return "validation_failure";
  }
  return "unknown";
}

std::string TrainingSummary::BriefReport() const {
  return std::string(ToString(status)) + (message.empty() ? "" : ": " + message);
}

bool AdmetsTrainingOptions::IsValid(std::string* why) const {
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
  if (!environment.IsValid(&inner)) return fail("environment: " + inner);
  if (!rats.IsValid(&inner)) return fail("rats: " + inner);
  if (!architecture.IsValid(&inner)) return fail("architecture: " + inner);
  if (architecture.encoder.action_size != 1 || architecture.encoder.outcome_size != 1 ||
      !policy::IsMetaQuerySize(architecture.query_size))
    return fail(
        "architecture: ADMETS needs action_size = outcome_size = 1 and query_size 1, 3 "
        "or 5");
  if (!dqn.IsValid(&inner)) return fail("dqn: " + inner);
  if (!(dqn.lambda1 > 0.0)) return fail("dqn: lambda1 must be > 0 (the shipped Q is scaled by it)");
  if (!(reward_floor >= 0.0 && std::isfinite(reward_floor)))
    return fail("reward_floor must be >= 0");
  if (reward_samples < 0 || reward_samples > 1024)
    return fail("reward_samples must be in [0, 1024]");
  if (!(explore_std_start >= 0.0 && explore_std_end >= 0.0 && std::isfinite(explore_std_start) &&
        std::isfinite(explore_std_end)))
    return fail("explore_std_start and explore_std_end must be finite and >= 0");
  if (!(explore_decay_fraction > 0.0 && explore_decay_fraction <= 1.0))
    return fail("explore_decay_fraction must be in (0, 1]");
  if (!(explore_uniform >= 0.0 && explore_uniform <= 1.0))
    return fail("explore_uniform must be in [0, 1]");
  if (validation_rats < 1 || validation_trials < 1)
    return fail("validation needs >= 1 rat and trial");
  if (validate_every < 1) return fail("validate_every must be >= 1");
  return true;
}

EpisodeOutcome RunTrainingEpisode(const acquisition::AcquisitionNetwork& net,
                                  const SyntheticRat& rat, const AdmetsTrainingOptions& options,
                                  double explore_std, std::uint64_t seed) {
  EpisodeOutcome out;
  const ReplayOptions& env = options.environment;
  const policy::SafetyLimits limits = env.limits();
  // The reward's error uses the replay's metric (â* on the plain Φ⁻¹(1 − ε) safe set), so that
  // training optimises what validation and the bench score; decisions use `limits`.
  const policy::SafetyLimits metric_limits = env.metric_limits();
  const Eigen::VectorXd grid = GridOf(env.space);
  const int G = static_cast<int>(grid.size());
  const int query_size = net.architecture().query_size;
  // Truth: the rat's safe optimum up to hard_max.
  std::vector<double> grid_v(grid.data(), grid.data() + G), ds(static_cast<std::size_t>(G));
  for (int g = 0; g < G; ++g) {
    ds[static_cast<std::size_t>(g)] =
        grid(g) > limits.hard_max + 1e-12 ? -2.0 : rat.MeanDs(grid(g));
  }
  const int opt = SafeOptimumIndex(grid_v, ds, limits.threshold);
  const double a_star = grid(std::max(opt, 0));
  const double lo = env.space.min, hi = env.space.max;
  const double metric_floor = env.space.step / (hi - lo);

  std::mt19937_64 observe_rng(eval::DeriveSeed(seed, 0));
  std::mt19937_64 explore_rng(eval::DeriveSeed(seed, 1));
  AdmetsSurrogate::Options so = env.surrogate;
  so.fit.seed = seed;
  AdmetsSurrogate surrogate(env.space, so), scratch(env.space, so);
  std::mt19937_64 reward_rng(eval::DeriveSeed(seed, 2));
  policy::History history;
  for (double a : env.seed_amplitudes) history.push_back({a, rat.Observe(a, observe_rng)});
  gp::FitSummary fit;
  if (!surrogate.Update(history, &fit)) {
    out.ok = false;
    out.message = fit.message;
    return out;
  }
  out.initial_error = eval::NormalizedError(
      grid(EstimateIndex(surrogate.model(), metric_limits, history)), a_star, lo, hi);
  const double denominator =
      std::max(out.initial_error, options.reward_floor > 0.0 ? options.reward_floor : metric_floor);
  double error = out.initial_error;
  acquisition::HistoryEncoder::Workspace ews;
  for (int t = 0; t < env.steps; ++t) {
    const policy::GridModel& model = surrogate.model();
    policy::SafeSet safe;
    const GridSafetySpec spec =
        policy::MetaDecisionSpec(history, model, limits, /*unconstrained=*/false, &safe);
    const Eigen::MatrixXd steps = policy::MetaHistorySteps(history, model);
    const Eigen::MatrixXd inputs = policy::MetaQueryInputs(model, query_size);
    const GridSafetyTable table = EvaluateGridSafety(spec);
    // Complete the previous transition with this state.
    if (!out.transitions.empty()) {
      meta::Transition& prev = out.transitions.back();
      prev.next_state = steps;
      const int k = static_cast<int>(table.allowed.size());
      prev.next_candidates.resize(query_size, k);
      prev.next_bonus.resize(k);
      for (int i = 0; i < k; ++i) {
        prev.next_candidates.col(i) = inputs.col(table.allowed[static_cast<std::size_t>(i)]);
        prev.next_bonus(i) = table.prob_safe(table.allowed[static_cast<std::size_t>(i)]);
      }
      prev.terminal = k == 0;
    }
    if (table.allowed.empty()) break;  // fail closed: the episode ends here
    const Eigen::VectorXd z = net.Encode(steps, &ews);
    const Eigen::VectorXd q = policy::QOnGrid(net, z, inputs);
    const policy::MetaChoice choice = policy::ArgmaxMetaObjective(q, table, options.dqn.lambda1);
    int g = choice.grid_index;
    if (explore_std < 0.0 || nn::UniformOpen01(&explore_rng) < options.explore_uniform) {
      const double u = nn::UniformOpen01(&explore_rng);
      const std::size_t n = table.allowed.size();
      g = table.allowed[std::min(n - 1, static_cast<std::size_t>(u * static_cast<double>(n)))];
    } else if (explore_std > 0.0) {
      g = NearestAllowed(grid, table.allowed,
                         grid(g) + explore_std * nn::StandardNormal(&explore_rng));
    }
    const double a = grid(g);
    // The expected error after observing at a (options.reward_samples simulated observations).
    double expected_e = 0.0;
    policy::History h = history;  // the history with one simulated observation at a
    h.push_back({a, 0.0});
    for (int k = 0; k < options.reward_samples; ++k) {
      h.back().outcome = rat.Observe(a, reward_rng);
      if (!scratch.Update(h, &fit)) {
        out.ok = false;
        out.message = fit.message;
        return out;
      }
      expected_e += eval::NormalizedError(grid(EstimateIndex(scratch.model(), metric_limits, h)),
                                          a_star, lo, hi) /
                    static_cast<double>(options.reward_samples);
    }
    history.push_back({a, rat.Observe(a, observe_rng)});
    if (!surrogate.Update(history, &fit)) {
      out.ok = false;
      out.message = fit.message;
      return out;
    }
    const double e = eval::NormalizedError(
        grid(EstimateIndex(surrogate.model(), metric_limits, history)), a_star, lo, hi);
    meta::Transition tr;
    tr.state = steps;
    tr.action = inputs.col(g);
    tr.reward = (error - (options.reward_samples > 0 ? expected_e : e)) / denominator;
    tr.terminal = true;  // until the next state completes it
    out.transitions.push_back(std::move(tr));
    error = e;
  }
  out.final_error = error;
  out.info_gain = eval::InformationGain(out.initial_error, error, metric_floor);
  return out;
}

std::vector<SyntheticRat> ValidationRats(const AdmetsTrainingOptions& options) {
  return SampleSyntheticRats(options.rats, options.validation_rats, options.validation_seed);
}

namespace {

// What the validation keeps of one rat's replay (the fan-out's record of a rat).
struct RatScore {
  bool ok = true;
  std::string error;
  double info_gain_mean = 0.0, final_error_mean = 0.0, unsafe_rate = 0.0;
  int proposals = 0;
  std::vector<double> initial_errors, final_errors;  // per trial
};

RatScore Failed(std::string error) {
  RatScore s;
  s.ok = false;
  s.error = std::move(error);
  return s;
}

std::string EncodeRatScore(const RatScore& s) {
  std::ostringstream out(std::ios::binary);
  meta::CheckpointWriter w(&out);
  w.Pod<std::uint8_t>(s.ok ? 1 : 0);
  w.Bytes(s.error);
  w.Pod(s.info_gain_mean);
  w.Pod(s.final_error_mean);
  w.Pod(s.unsafe_rate);
  w.Pod<std::int32_t>(s.proposals);
  w.Doubles(s.initial_errors);
  w.Doubles(s.final_errors);
  return std::move(out).str();
}

RatScore DecodeRatScore(const std::string& bytes) {
  std::istringstream in(bytes, std::ios::binary);
  meta::CheckpointReader r(&in);
  RatScore s;
  const bool good = r.Bool(&s.ok) && r.Bytes(&s.error) && r.Pod(&s.info_gain_mean) &&
                    r.Pod(&s.final_error_mean) && r.Pod(&s.unsafe_rate) && r.Int(&s.proposals) &&
                    r.Doubles(&s.initial_errors) && r.Doubles(&s.final_errors);
  if (!good) return Failed("a fanned-out validation result arrived corrupt");
  return s;
}

RatScore ScoreRat(const policy::Policy& policy, const AdmetsTrainingOptions& options,
                  const SyntheticRat& rat, int k) {
  const SyntheticSubject subject("validation-" + std::to_string(k), rat);
  ReplayOptions mine = options.environment;
  mine.trials = options.validation_trials;
  mine.seed = eval::DeriveSeed(options.validation_seed ^ 0x9e3779b97f4a7c15ULL,
                               static_cast<std::uint64_t>(k));
  ReplaySummary rs;
  const std::optional<ReplayResult> r = RunReplay(subject, policy, mine, &rs);
  RatScore s;
  if (!r) return Failed(rs.BriefReport());
  s.info_gain_mean = r->info_gain.mean;
  s.final_error_mean = r->final_error.mean;
  s.unsafe_rate = r->unsafe_rate;
  s.proposals = r->proposals;
  for (const ReplayTrial& t : r->trajectories) {
    s.initial_errors.push_back(t.initial_error);
    s.final_errors.push_back(t.final_error);
  }
  return s;
}

}  // namespace

std::optional<ValidationPoint> Validate(const policy::Policy& policy,
                                        const AdmetsTrainingOptions& options, int workers,
                                        std::string* why, const meta::FanOut* fan_out) {
  const auto start = std::chrono::steady_clock::now();
  const std::vector<SyntheticRat> rats = ValidationRats(options);
  const int n = static_cast<int>(rats.size());
  const std::vector<RatScore> scores = meta::MapIndexed<RatScore>(
      fan_out, meta::ThreadedFor(workers), n,
      [&](int k) { return ScoreRat(policy, options, rats[static_cast<std::size_t>(k)], k); },
      EncodeRatScore, DecodeRatScore);
  ValidationPoint v;
  double sum_e0 = 0.0, sum_em = 0.0, unsafe = 0.0;
  int proposals = 0;
  for (int k = 0; k < n; ++k) {
    const RatScore& r = scores[static_cast<std::size_t>(k)];
    if (!r.ok) {
      if (why) *why = "validation rat " + std::to_string(k) + ": " + r.error;
      return std::nullopt;
    }
    v.info_gain_mean += r.info_gain_mean / n;
    v.final_error += r.final_error_mean / n;
    for (std::size_t t = 0; t < r.initial_errors.size(); ++t) {
      sum_e0 += r.initial_errors[t];
      sum_em += r.final_errors[t];
    }
    unsafe += r.unsafe_rate * r.proposals;
    proposals += r.proposals;
  }
  const double floor = options.environment.space.step /
                       (options.environment.space.max - options.environment.space.min);
  v.info_gain_pooled = eval::InformationGain(sum_e0, sum_em, floor * n * options.validation_trials);
  v.unsafe_rate = proposals > 0 ? unsafe / proposals : 0.0;
  v.seconds = Seconds(start);
  return v;
}

namespace {

nlohmann::json ValidationJson(const ValidationPoint& v) {
  return {{"episodes", v.episodes},
          {"info_gain_mean", v.info_gain_mean},
          {"info_gain_pooled", v.info_gain_pooled},
          {"final_error", v.final_error},
          {"unsafe_rate", v.unsafe_rate},
          {"seconds", v.seconds}};
}

// The ADMETS parts of meta-training (engine/meta/meta_trainer.h): episodes on the synthetic rat
// of each episode's seed stream, validation by the real MetaPolicy on the held-out rats.
class AdmetsEnvironment final : public meta::MetaEnvironment {
 public:
  AdmetsEnvironment(const AdmetsTrainingOptions& options, const meta::FanOut* fan_out)
      : options_(options), fan_out_(fan_out) {}

  meta::Episode RunEpisode(const acquisition::AcquisitionNetwork& net, int index, double explore,
                           std::uint64_t seed) const override {
    std::mt19937_64 rng(
        eval::DeriveSeed(options_.seed, 0x100000000ULL + static_cast<std::uint64_t>(index)));
    EpisodeOutcome o =
        RunTrainingEpisode(net, SampleSyntheticRat(options_.rats, rng), options_, explore, seed);
    return {std::move(o.transitions), o.info_gain, o.ok, std::move(o.message)};
  }

  // Periodic validations decide by exact enumeration (the MILP's optimum, faster).
  std::optional<double> Validate(const acquisition::AcquisitionNetwork& net, int episodes_done,
                                 std::string* why) override {
    std::optional<ValidationPoint> v = Score(net, /*enumerate=*/true, why);
    if (!v) return std::nullopt;
    v->episodes = episodes_done;
    records.push_back(*v);
    return v->info_gain_pooled;
  }

  std::optional<ValidationPoint> Score(const acquisition::AcquisitionNetwork& net, bool enumerate,
                                       std::string* why) const {
    policy::MetaPolicy::Options mo;
    mo.lambda1 = options_.dqn.lambda1;
    mo.enumerate = enumerate;
    const policy::MetaPolicy meta(std::make_shared<const acquisition::AcquisitionNetwork>(net), mo);
    return Score(meta, why);
  }
  std::optional<ValidationPoint> Score(const policy::Policy& policy, std::string* why) const {
    return admets::Validate(policy, options_, options_.workers, why, fan_out_);
  }

  std::vector<ValidationPoint> records;

 private:
  const AdmetsTrainingOptions& options_;
  const meta::FanOut* fan_out_;
};

meta::MetaTrainingOptions LoopOptions(const AdmetsTrainingOptions& o) {
  meta::MetaTrainingOptions m;
  m.episodes = o.episodes;
  m.seed = o.seed;
  m.workers = o.workers;
  m.episodes_per_round = o.episodes_per_round;
  m.updates_per_episode = o.updates_per_episode;
  m.warmup_transitions = o.warmup_transitions;
  m.validate_every = o.validate_every;
  m.explore_start = o.explore_std_start;
  m.explore_end = o.explore_std_end;
  m.explore_decay_fraction = o.explore_decay_fraction;
  m.architecture = o.architecture;
  m.dqn = o.dqn;
  return m;
}

// TrainAdmetsAcquisition's steps: the shared loop, then the selected network's MILP validation
// and BaO's score on the same rats.
class Trainer {
 public:
  Trainer(const AdmetsTrainingOptions& options, const TrainingHooks& hooks)
      : options_(options),
        hooks_(hooks),
        env_(options, hooks.fan_out),
        loop_(LoopOptions(options), &env_, hooks.fan_out) {}

  void Resume(const TrainingCheckpoint& c) {
    loop_.Restore(c);
    env_.records = c.validation;
    seconds_before_ = c.seconds;
  }

  std::optional<TrainingResult> Run(TrainingSummary* summary) {
    const meta::MetaSummary s = loop_.Run(hooks_.Bind(&env_.records));
    if (!s.IsUsable()) {
      *summary = {s.status == meta::MetaStatus::kEpisodeFailure
                      ? TrainingStatus::kEpisodeFailure
                      : TrainingStatus::kValidationFailure,
                  s.message};
      return std::nullopt;
    }
    TrainingResult result = Collect();
    std::string why;
    if (!ValidateSelected(&result, &why)) {
      *summary = {TrainingStatus::kValidationFailure, why};
      return std::nullopt;
    }
    result.seconds = seconds_before_ + Seconds(start_);
    *summary = {TrainingStatus::kOk, ""};
    return result;
  }

 private:
  TrainingResult Collect() const {
    TrainingResult r;
    r.network = loop_.Selected();
    r.selected_episodes = loop_.state().best_episodes;
    r.episodes = loop_.state().episodes_done;
    r.validation = env_.records;
    r.updates = static_cast<std::uint64_t>(loop_.dqn().updates());
    return r;
  }

  // The selected network decided by the MILP (CBC), and BaO, on the validation rats.
  bool ValidateSelected(TrainingResult* result, std::string* why) const {
    std::optional<ValidationPoint> milp = env_.Score(result->network, /*enumerate=*/false, why);
    if (!milp) {
      *why = "milp: " + *why;
      return false;
    }
    milp->episodes = result->selected_episodes;
    result->selected_milp_validation = *milp;
    const policy::BaoPolicy bao;
    std::optional<ValidationPoint> b = env_.Score(bao, why);
    if (!b) {
      *why = "bao: " + *why;
      return false;
    }
    result->bao_validation = *b;
    return true;
  }

  const std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  const AdmetsTrainingOptions& options_;
  const TrainingHooks& hooks_;
  AdmetsEnvironment env_;
  meta::MetaTrainer loop_;
  double seconds_before_ = 0.0;
};

}  // namespace

std::optional<TrainingResult> TrainAdmetsAcquisition(const AdmetsTrainingOptions& options,
                                                     const TrainingHooks& hooks,
                                                     const TrainingCheckpoint* resume,
                                                     TrainingSummary* summary) {
  std::string why;
  if (!options.IsValid(&why)) {
    *summary = {TrainingStatus::kInvalidOptions, why};
    return std::nullopt;
  }
  Trainer trainer(options, hooks);
  if (resume != nullptr) trainer.Resume(*resume);
  return trainer.Run(summary);
}

AcquisitionArtifact MakeArtifact(const TrainingResult& result, const AdmetsTrainingOptions& o) {
  AcquisitionArtifact a;
  a.network = result.network;
  // The policy objective is λ1 (Q − Q̄) + Φ; training used λ1 = dqn.lambda1.
  meta::ScaleQ(o.dqn.lambda1, &a.network);
  nlohmann::json validation = nlohmann::json::array();
  for (const ValidationPoint& v : result.validation) validation.push_back(ValidationJson(v));
  const ReplayOptions& env = o.environment;
  a.metadata = {
      {"seed", o.seed},
      {"episodes", result.episodes},
      {"workers", o.workers},
      {"training_seconds", result.seconds},
      {"updates", result.updates},
      {"selected_episodes", result.selected_episodes},
      {"validation", validation},
      {"validation_bao", ValidationJson(result.bao_validation)},
      {"validation_selected_milp", ValidationJson(result.selected_milp_validation)},
      {"q_scale", o.dqn.lambda1},
      {"validation_set",
       {{"rats", o.validation_rats},
        {"trials_per_rat", o.validation_trials},
        {"seed", o.validation_seed},
        {"score",
         "info_gain_pooled of RunReplay with MetaPolicy, lambda1 as trained; periodic "
         "validations by exact enumeration, validation_selected_milp by the CBC MILP"}}},
      {"training_distribution",
       {{"kind", "synthetic_sigmoid_rats"},
        {"formula",
         "DS(a) = d0 - (d0 - d_inf) * sigmoid((a - a_thr) / w), + N(0, noise^2), clipped to [-1, "
         "1]"},
        {"d0", {o.rats.d0.lo, o.rats.d0.hi}},
        {"a_thr", {o.rats.a_thr.lo, o.rats.a_thr.hi}},
        {"width", {o.rats.width.lo, o.rats.width.hi}},
        {"d_inf", {o.rats.d_inf.lo, o.rats.d_inf.hi}},
        {"noise_std", o.rats.noise_std},
        {"real_rats_seen", false}}},
      {"options",
       {{"steps", env.steps},
        {"space", {{"min", env.space.min}, {"max", env.space.max}, {"step", env.space.step}}},
        {"threshold", env.threshold},
        {"epsilon", env.epsilon},
        {"hard_max", env.hard_max},
        {"max_step", env.max_step},
        {"seed_amplitudes", env.seed_amplitudes},
        {"episodes_per_round", o.episodes_per_round},
        {"updates_per_episode", o.updates_per_episode},
        {"warmup_transitions", o.warmup_transitions},
        {"reward", "(e_{t-1} - e_t) / max(e_0, floor)"},
        {"reward_floor", o.reward_floor},
        {"reward_samples", o.reward_samples},
        {"explore_std_start", o.explore_std_start},
        {"explore_std_end", o.explore_std_end},
        {"explore_decay_fraction", o.explore_decay_fraction},
        {"explore_uniform", o.explore_uniform},
        {"gamma", o.dqn.gamma},
        {"tau", o.dqn.tau},
        {"batch_size", o.dqn.batch_size},
        {"replay_capacity", o.dqn.replay_capacity},
        {"huber_delta", o.dqn.huber_delta},
        {"lambda1", o.dqn.lambda1},
        {"double_q", o.dqn.double_q},
        {"learning_rate", o.dqn.adam.learning_rate},
        {"max_gradient_norm", o.dqn.adam.max_gradient_norm},
        {"architecture", acquisition::Describe(o.architecture)},
        {"step_vector",
         "[amplitude; observed DS; current GP mean at it; current GP latent std at it]"}}}};
  return a;
}

// ---------------------------------------------------------------------------------------------
// Binary checkpoints: "STCK" magic, version, then the fields in a fixed order
// (engine/meta/checkpoint_io.h WriteMetaCheckpoint; a validation record is its six numbers).
namespace {

constexpr char kMagic[4] = {'S', 'T', 'C', 'K'};
constexpr std::uint32_t kCheckpointVersion = 1;

void WriteRecord(meta::CheckpointWriter* w, const ValidationPoint& v) {
  w->Pod<std::int32_t>(v.episodes);
  w->Pod(v.info_gain_mean);
  w->Pod(v.info_gain_pooled);
  w->Pod(v.final_error);
  w->Pod(v.unsafe_rate);
  w->Pod(v.seconds);
}

bool ReadRecord(meta::CheckpointReader* r, ValidationPoint* v) {
  std::int32_t i32 = 0;
  const bool ok = r->Pod(&i32) && r->Pod(&v->info_gain_mean) && r->Pod(&v->info_gain_pooled) &&
                  r->Pod(&v->final_error) && r->Pod(&v->unsafe_rate) && r->Pod(&v->seconds);
  v->episodes = i32;
  return ok;
}

}  // namespace

bool WriteTrainingCheckpoint(const std::filesystem::path& file, const TrainingCheckpoint& c,
                             std::string* why) {
  return WriteFileAtomically(
      file,
      [&](std::ostream& out) {
        meta::WriteMetaCheckpoint<ValidationPoint>(&out, kMagic, kCheckpointVersion, c,
                                                   WriteRecord);
        return static_cast<bool>(out);
      },
      why);
}

std::optional<TrainingCheckpoint> ReadTrainingCheckpoint(const std::filesystem::path& file,
                                                         int net_parameters, std::string* why) {
  std::ifstream in(file, std::ios::binary);
  TrainingCheckpoint c;
  std::string inner = "cannot be read";
  if (!in ||
      !meta::ReadMetaCheckpoint<ValidationPoint>(&in, kMagic, kCheckpointVersion, net_parameters,
                                                 /*step_size=*/4, ReadRecord, &c, &inner)) {
    if (why) *why = file.string() + ": " + inner;
    return std::nullopt;
  }
  return c;
}

}  // namespace safetune::admets
