#include "models/admets/admets_training.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <random>
#include <thread>
#include <utility>

#include "engine/eval/metrics.h"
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
  return nlohmann::json{{"format_version", kArtifactVersion},
                        {"kind", kArtifactKind},
                        {"metadata", artifact.metadata},
                        {"network", acquisition::AcquisitionNetworkToJson(artifact.network)}};
}

std::optional<AcquisitionArtifact> AcquisitionArtifactFromJson(const nlohmann::json& doc,
                                                               std::string* why) {
  auto fail = [&](const std::string& msg) -> std::optional<AcquisitionArtifact> {
    if (why) *why = msg;
    return std::nullopt;
  };
  if (!doc.is_object()) return fail("not a JSON object");
  if (!doc.contains("kind") || !doc.at("kind").is_string() ||
      doc.at("kind").get<std::string>() != kArtifactKind) {
    return fail(std::string("kind must be \"") + kArtifactKind + "\"");
  }
  if (!doc.contains("format_version") || !doc.at("format_version").is_number_integer() ||
      doc.at("format_version").get<long long>() != kArtifactVersion) {
    return fail("format_version must be " + std::to_string(kArtifactVersion));
  }
  AcquisitionArtifact a;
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
  if (arch.encoder.action_size != 1 || arch.encoder.outcome_size != 1 ||
      !policy::IsMetaQuerySize(arch.query_size)) {
    return fail(
        "network: an ADMETS acquisition network has one action, one outcome and 1, 3 or "
        "5 query inputs (policy::MetaQueryInputs); stored " +
        acquisition::Describe(arch));
  }
  a.network = std::move(*net);
  return a;
}

// ---------------------------------------------------------------------------------------------
namespace {

double Seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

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

std::optional<ValidationPoint> Validate(const policy::Policy& policy,
                                        const AdmetsTrainingOptions& options, int workers,
                                        std::string* why) {
  const auto start = std::chrono::steady_clock::now();
  const std::vector<SyntheticRat> rats = ValidationRats(options);
  const int n = static_cast<int>(rats.size());
  std::vector<std::optional<ReplayResult>> results(static_cast<std::size_t>(n));
  std::vector<std::string> errors(static_cast<std::size_t>(n));
  ReplayOptions ro = options.environment;
  ro.trials = options.validation_trials;
  meta::ThreadedFor(workers)(n, [&](int k) {
    const SyntheticSubject subject("validation-" + std::to_string(k),
                                   rats[static_cast<std::size_t>(k)]);
    ReplayOptions mine = ro;
    mine.seed = eval::DeriveSeed(options.validation_seed ^ 0x9e3779b97f4a7c15ULL,
                                 static_cast<std::uint64_t>(k));
    ReplaySummary rs;
    results[static_cast<std::size_t>(k)] = RunReplay(subject, policy, mine, &rs);
    if (!results[static_cast<std::size_t>(k)])
      errors[static_cast<std::size_t>(k)] = rs.BriefReport();
  });
  ValidationPoint v;
  double sum_e0 = 0.0, sum_em = 0.0, unsafe = 0.0;
  int proposals = 0;
  for (int k = 0; k < n; ++k) {
    const std::optional<ReplayResult>& r = results[static_cast<std::size_t>(k)];
    if (!r) {
      if (why)
        *why = "validation rat " + std::to_string(k) + ": " + errors[static_cast<std::size_t>(k)];
      return std::nullopt;
    }
    v.info_gain_mean += r->info_gain.mean / n;
    v.final_error += r->final_error.mean / n;
    for (const ReplayTrial& t : r->trajectories) {
      sum_e0 += t.initial_error;
      sum_em += t.final_error;
    }
    unsafe += r->unsafe_rate * r->proposals;
    proposals += r->proposals;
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

// Mean and std of each step entry over every state of `outcomes` (std floored at 1e-3).
acquisition::HistoryEncoder::Normalization NormalizationFrom(
    const std::vector<EpisodeOutcome>& outcomes) {
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(4), sq = Eigen::VectorXd::Zero(4);
  double count = 0.0;
  for (const EpisodeOutcome& o : outcomes) {
    if (o.transitions.empty()) continue;
    // The last state of the episode holds every observation of its history.
    const Eigen::MatrixXd& s = o.transitions.back().state;
    for (Eigen::Index c = 0; c < s.cols(); ++c) {
      sum += s.col(c);
      sq += s.col(c).cwiseProduct(s.col(c));
      count += 1.0;
    }
  }
  acquisition::HistoryEncoder::Normalization n;
  if (count < 1.0) {
    n.shift = Eigen::VectorXd::Zero(4);
    n.scale = Eigen::VectorXd::Ones(4);
    return n;
  }
  n.shift = sum / count;
  n.scale = (sq / count - n.shift.cwiseProduct(n.shift)).cwiseMax(0.0).cwiseSqrt().cwiseMax(1e-3);
  return n;
}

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
  const auto start = std::chrono::steady_clock::now();
  const int K = options.episodes_per_round;
  const int updates_per_round =
      static_cast<int>(std::lround(options.updates_per_episode * static_cast<double>(K)));
  const int workers = options.workers;

  acquisition::AcquisitionNetwork initial(options.architecture);
  {
    std::mt19937_64 init_rng(eval::DeriveSeed(options.seed, 0x1417));
    initial.Initialize(&init_rng);
  }
  meta::DqnOptions dqn = options.dqn;
  dqn.seed = eval::DeriveSeed(options.seed, 0xd9);
  meta::DqnTrainer trainer(initial, dqn);
  TrainingCheckpoint state;
  double seconds_before = 0.0;
  if (resume != nullptr) {
    state = *resume;
    seconds_before = resume->seconds;
    acquisition::AcquisitionNetwork normalized = initial;
    normalized.mutable_encoder().set_normalization(resume->normalization);
    trainer = meta::DqnTrainer(normalized, dqn);
    trainer.Restore(resume->dqn);
  }
  const meta::ParallelFor parallel = meta::ThreadedFor(workers);
  auto rat_of = [&](int episode) {
    std::mt19937_64 rng(
        eval::DeriveSeed(options.seed, 0x100000000ULL + static_cast<std::uint64_t>(episode)));
    return SampleSyntheticRat(options.rats, rng);
  };
  const double decay_episodes =
      std::max(1.0, options.explore_decay_fraction * static_cast<double>(options.episodes));
  auto explore_of = [&](int episode) {
    if (episode < K) return -1.0;  // the first round explores uniformly (and sets normalization)
    const double f = std::min(1.0, static_cast<double>(episode) / decay_episodes);
    return options.explore_std_start + f * (options.explore_std_end - options.explore_std_start);
  };
  auto validate = [&](int episodes_done) -> bool {
    policy::MetaPolicy::Options mo;
    mo.lambda1 = options.dqn.lambda1;
    mo.enumerate = true;
    const policy::MetaPolicy meta(
        std::make_shared<const acquisition::AcquisitionNetwork>(trainer.online()), mo);
    std::optional<ValidationPoint> v = Validate(meta, options, workers, &why);
    if (!v) return false;
    v->episodes = episodes_done;
    state.validation.push_back(*v);
    if (state.best_episodes < 0 || v->info_gain_pooled > state.best_score) {
      state.best_score = v->info_gain_pooled;
      state.best_episodes = episodes_done;
      state.best_parameters = trainer.online().GetParameters();
    }
    return true;
  };

  TrainingProgress progress;
  progress.episodes_total = options.episodes;
  int last_checkpoint = state.episodes_done;
  int next_validation = (state.episodes_done / options.validate_every + 1) * options.validate_every;
  while (state.episodes_done < options.episodes) {
    const int first = state.episodes_done;
    const int count = std::min(K, options.episodes - first);
    const acquisition::AcquisitionNetwork snapshot = trainer.online();
    std::vector<EpisodeOutcome> outcomes(static_cast<std::size_t>(count));
    meta::ThreadedFor(workers)(count, [&](int i) {
      const int episode = first + i;
      outcomes[static_cast<std::size_t>(i)] = RunTrainingEpisode(
          snapshot, rat_of(episode), options, explore_of(episode),
          eval::DeriveSeed(options.seed, 0x200000000ULL + static_cast<std::uint64_t>(episode)));
    });
    double gain = 0.0;
    for (int i = 0; i < count; ++i) {
      EpisodeOutcome& o = outcomes[static_cast<std::size_t>(i)];
      if (!o.ok) {
        *summary = {TrainingStatus::kEpisodeFailure,
                    "episode " + std::to_string(first + i) + ": " + o.message};
        return std::nullopt;
      }
      gain += o.info_gain / count;
    }
    if (first == 0) {
      // The first round fixes the encoder's normalization (training distribution statistics).
      state.normalization = NormalizationFrom(outcomes);
      acquisition::AcquisitionNetwork normalized = trainer.online();
      normalized.mutable_encoder().set_normalization(state.normalization);
      trainer = meta::DqnTrainer(normalized, dqn);
    }
    for (EpisodeOutcome& o : outcomes) {
      for (meta::Transition& t : o.transitions) trainer.Add(std::move(t));
    }
    double loss = 0.0;
    int applied = 0;
    if (trainer.buffer().size() >= options.warmup_transitions) {
      for (int u = 0; u < updates_per_round; ++u) {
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
    if (state.episodes_done >= next_validation || state.episodes_done == options.episodes) {
      if (!validate(state.episodes_done)) {
        *summary = {TrainingStatus::kValidationFailure, why};
        return std::nullopt;
      }
      progress.last_validation = state.validation.back();
      next_validation = (state.episodes_done / options.validate_every + 1) * options.validate_every;
    }
    progress.seconds = seconds_before + Seconds(start);
    if (hooks.progress) hooks.progress(progress);
    if (hooks.checkpoint && hooks.checkpoint_every > 0 &&
        (state.episodes_done - last_checkpoint >= hooks.checkpoint_every ||
         state.episodes_done == options.episodes)) {
      state.seconds = progress.seconds;
      state.dqn = trainer.State();
      hooks.checkpoint(state);
      state.dqn = meta::DqnState{};
      last_checkpoint = state.episodes_done;
    }
  }

  TrainingResult result;
  result.network = trainer.online();
  if (state.best_parameters.size() > 0) result.network.SetParameters(state.best_parameters);
  result.selected_episodes = state.best_episodes;
  result.episodes = state.episodes_done;
  result.validation = state.validation;
  result.updates = static_cast<std::uint64_t>(trainer.updates());
  {
    policy::MetaPolicy::Options mo;
    mo.lambda1 = options.dqn.lambda1;
    const policy::MetaPolicy meta(
        std::make_shared<const acquisition::AcquisitionNetwork>(result.network), mo);
    std::optional<ValidationPoint> v = Validate(meta, options, workers, &why);
    if (!v) {
      *summary = {TrainingStatus::kValidationFailure, "milp: " + why};
      return std::nullopt;
    }
    v->episodes = result.selected_episodes;
    result.selected_milp_validation = *v;
  }
  {
    const policy::BaoPolicy bao;
    std::optional<ValidationPoint> v = Validate(bao, options, workers, &why);
    if (!v) {
      *summary = {TrainingStatus::kValidationFailure, "bao: " + why};
      return std::nullopt;
    }
    result.bao_validation = *v;
  }
  result.seconds = seconds_before + Seconds(start);
  *summary = {TrainingStatus::kOk, ""};
  return result;
}

AcquisitionArtifact MakeArtifact(const TrainingResult& result, const AdmetsTrainingOptions& o) {
  AcquisitionArtifact a;
  a.network = result.network;
  // The policy objective is λ1 (Q − Q̄) + Φ. Training used λ1 = dqn.lambda1; the shipped Q is
  // scaled by it (last layer), so that the product's default λ1 = 1 decides exactly as trained.
  if (o.dqn.lambda1 != 1.0) {
    nn::Dense& last = a.network.mutable_q_function().mutable_mlp().mutable_layers().back();
    last.weight *= o.dqn.lambda1;
    last.bias *= o.dqn.lambda1;
  }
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
// Binary checkpoints: "STCK" magic, version, then little-endian fields in a fixed order.
namespace {

constexpr char kMagic[4] = {'S', 'T', 'C', 'K'};
constexpr std::uint32_t kCheckpointVersion = 1;

class Writer {
 public:
  explicit Writer(std::ofstream* out) : out_(out) {}
  template <typename T>
  void Pod(const T& v) {
    out_->write(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  void Vector(const Eigen::VectorXd& v) {
    Pod<std::int64_t>(v.size());
    out_->write(reinterpret_cast<const char*>(v.data()),
                static_cast<std::streamsize>(v.size() * 8));
  }
  void Matrix(const Eigen::MatrixXd& m) {
    Pod<std::int64_t>(m.rows());
    Pod<std::int64_t>(m.cols());
    out_->write(reinterpret_cast<const char*>(m.data()),
                static_cast<std::streamsize>(m.size() * 8));
  }

 private:
  std::ofstream* out_;
};

class Reader {
 public:
  explicit Reader(std::ifstream* in) : in_(in) {}
  template <typename T>
  bool Pod(T* v) {
    return static_cast<bool>(in_->read(reinterpret_cast<char*>(v), sizeof(T)));
  }
  bool Vector(Eigen::VectorXd* v, std::int64_t max = 100000000) {
    std::int64_t n = 0;
    if (!Pod(&n) || n < 0 || n > max) return false;
    v->resize(n);
    return static_cast<bool>(in_->read(reinterpret_cast<char*>(v->data()), n * 8));
  }
  bool Matrix(Eigen::MatrixXd* m) {
    std::int64_t r = 0, c = 0;
    if (!Pod(&r) || !Pod(&c) || r < 0 || c < 0 || r > 1000 || c > 100000) return false;
    m->resize(r, c);
    return static_cast<bool>(in_->read(reinterpret_cast<char*>(m->data()), r * c * 8));
  }

 private:
  std::ifstream* in_;
};

}  // namespace

bool WriteTrainingCheckpoint(const std::filesystem::path& file, const TrainingCheckpoint& c,
                             std::string* why) {
  const std::filesystem::path tmp = file.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) {
      if (why) *why = "cannot write " + tmp.string();
      return false;
    }
    Writer w(&out);
    out.write(kMagic, 4);
    w.Pod(kCheckpointVersion);
    w.Pod<std::int32_t>(c.episodes_done);
    w.Pod(c.seconds);
    w.Vector(c.normalization.shift);
    w.Vector(c.normalization.scale);
    w.Vector(c.dqn.online);
    w.Vector(c.dqn.target);
    w.Vector(c.dqn.adam_m);
    w.Vector(c.dqn.adam_v);
    w.Pod<std::int32_t>(c.dqn.adam_steps);
    w.Pod<std::int64_t>(c.dqn.updates);
    w.Pod<std::int64_t>(c.dqn.buffer_added);
    w.Pod<std::int64_t>(static_cast<std::int64_t>(c.dqn.buffer.size()));
    for (const meta::Transition& t : c.dqn.buffer) {
      w.Matrix(t.state);
      w.Vector(t.action);
      w.Pod(t.reward);
      w.Pod<std::uint8_t>(t.terminal ? 1 : 0);
      w.Matrix(t.next_state);
      w.Matrix(t.next_candidates);
      w.Vector(t.next_bonus);
    }
    w.Pod<std::int64_t>(static_cast<std::int64_t>(c.validation.size()));
    for (const ValidationPoint& v : c.validation) {
      w.Pod<std::int32_t>(v.episodes);
      w.Pod(v.info_gain_mean);
      w.Pod(v.info_gain_pooled);
      w.Pod(v.final_error);
      w.Pod(v.unsafe_rate);
      w.Pod(v.seconds);
    }
    w.Vector(c.best_parameters);
    w.Pod<std::int32_t>(c.best_episodes);
    w.Pod(c.best_score);
    if (!out) {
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

std::optional<TrainingCheckpoint> ReadTrainingCheckpoint(const std::filesystem::path& file,
                                                         int net_parameters, std::string* why) {
  auto fail = [&](const std::string& msg) -> std::optional<TrainingCheckpoint> {
    if (why) *why = file.string() + ": " + msg;
    return std::nullopt;
  };
  std::ifstream in(file, std::ios::binary);
  if (!in) return fail("cannot be read");
  char magic[4];
  std::uint32_t version = 0;
  if (!in.read(magic, 4) || std::memcmp(magic, kMagic, 4) != 0) return fail("not a checkpoint");
  Reader r(&in);
  if (!r.Pod(&version) || version != kCheckpointVersion) return fail("unsupported version");
  TrainingCheckpoint c;
  std::int32_t i32 = 0;
  std::int64_t i64 = 0;
  bool ok = r.Pod(&i32);
  c.episodes_done = i32;
  ok = ok && r.Pod(&c.seconds) && r.Vector(&c.normalization.shift) &&
       r.Vector(&c.normalization.scale) && r.Vector(&c.dqn.online) && r.Vector(&c.dqn.target) &&
       r.Vector(&c.dqn.adam_m) && r.Vector(&c.dqn.adam_v) && r.Pod(&i32);
  c.dqn.adam_steps = i32;
  ok = ok && r.Pod(&c.dqn.updates) && r.Pod(&c.dqn.buffer_added) && r.Pod(&i64);
  if (!ok || i64 < 0 || i64 > 10000000) return fail("truncated");
  c.dqn.buffer.resize(static_cast<std::size_t>(i64));
  for (meta::Transition& t : c.dqn.buffer) {
    std::uint8_t term = 0;
    ok = ok && r.Matrix(&t.state) && r.Vector(&t.action) && r.Pod(&t.reward) && r.Pod(&term) &&
         r.Matrix(&t.next_state) && r.Matrix(&t.next_candidates) && r.Vector(&t.next_bonus);
    t.terminal = term != 0;
    if (!ok) return fail("truncated");
  }
  if (!r.Pod(&i64) || i64 < 0 || i64 > 1000000) return fail("truncated");
  c.validation.resize(static_cast<std::size_t>(i64));
  for (ValidationPoint& v : c.validation) {
    ok = ok && r.Pod(&i32) && r.Pod(&v.info_gain_mean) && r.Pod(&v.info_gain_pooled) &&
         r.Pod(&v.final_error) && r.Pod(&v.unsafe_rate) && r.Pod(&v.seconds);
    v.episodes = i32;
  }
  ok = ok && r.Vector(&c.best_parameters) && r.Pod(&i32);
  c.best_episodes = i32;
  ok = ok && r.Pod(&c.best_score);
  if (!ok) return fail("truncated");
  if (c.dqn.online.size() != net_parameters || c.dqn.target.size() != net_parameters ||
      c.dqn.adam_m.size() != net_parameters || c.dqn.adam_v.size() != net_parameters ||
      c.normalization.shift.size() != 4 || c.normalization.scale.size() != 4 ||
      (c.best_parameters.size() != 0 && c.best_parameters.size() != net_parameters)) {
    return fail("written for another network size");
  }
  return c;
}

}  // namespace safetune::admets
