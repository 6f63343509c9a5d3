#include "engine/meta/meta_trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <sstream>
#include <utility>

#include "engine/common/fail.h"
#include "engine/common/seconds.h"
#include "engine/eval/metrics.h"
#include "engine/meta/checkpoint_io.h"

namespace safetune::meta {

bool MetaTrainingOptions::IsValid(std::string* why) const {
  if (episodes < 1) return Fail(why, "episodes must be >= 1");
  if (workers < 1 || workers > 256) return Fail(why, "workers must be in [1, 256]");
  if (episodes_per_round < 1) return Fail(why, "episodes_per_round must be >= 1");
  if (!(updates_per_episode >= 0.0 && updates_per_episode <= 1000.0))
    return Fail(why, "updates_per_episode must be in [0, 1000]");
  if (warmup_transitions < 0) return Fail(why, "warmup_transitions must be >= 0");
  if (validate_every < 1) return Fail(why, "validate_every must be >= 1");
  if (!(explore_decay_fraction >= 0.0 && explore_decay_fraction <= 1.0))
    return Fail(why, "explore_decay_fraction must be in [0, 1]");
  std::string inner;
  if (!dqn.IsValid(&inner)) return Fail(why, "dqn." + inner);
  return true;
}

std::string_view ToString(MetaStatus s) {
  switch (s) {
    case MetaStatus::kOk: return "ok";
    case MetaStatus::kEpisodeFailure: return "episode_failure";
    case MetaStatus::kValidationFailure: return "validation_failure";
  }
  return "unknown";
}

std::string EncodeEpisode(const Episode& e) {
  std::ostringstream out(std::ios::binary);
  CheckpointWriter w(&out);
  w.Pod<std::uint8_t>(e.ok ? 1 : 0);
  w.Pod(e.info_gain);
  w.Bytes(e.message);
  w.Pod<std::int64_t>(static_cast<std::int64_t>(e.transitions.size()));
  for (const Transition& t : e.transitions) WriteTransition(&w, t);
  return std::move(out).str();
}

Episode DecodeEpisode(const std::string& bytes) {
  std::istringstream in(bytes, std::ios::binary);
  CheckpointReader r(&in);
  Episode e;
  std::uint8_t ok = 0;
  std::int64_t n = 0;
  bool good = r.Pod(&ok) && r.Pod(&e.info_gain) && r.Bytes(&e.message) && r.Pod(&n) && n >= 0;
  e.ok = ok != 0;
  if (good) {
    e.transitions.resize(static_cast<std::size_t>(n));
    for (Transition& t : e.transitions) good = good && ReadTransition(&r, &t);
  }
  if (!good) {  // the peers run the same binary: a short message is a transport fault
    e = Episode{};
    e.ok = false;
    e.message = "a fanned-out episode arrived corrupt";
  }
  return e;
}

acquisition::HistoryEncoder::Normalization NormalizationFrom(const std::vector<Episode>& episodes,
                                                             int step_size) {
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(step_size), sq = Eigen::VectorXd::Zero(step_size);
  double count = 0.0;
  for (const Episode& e : episodes) {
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

namespace {

acquisition::AcquisitionNetwork InitialNetwork(const MetaTrainingOptions& o) {
  acquisition::AcquisitionNetwork initial(o.architecture);
  std::mt19937_64 init_rng(eval::DeriveSeed(o.seed, 0x1417));
  initial.Initialize(&init_rng);
  return initial;
}

DqnOptions SeededDqn(const MetaTrainingOptions& o) {
  DqnOptions d = o.dqn;
  d.seed = eval::DeriveSeed(o.seed, 0xd9);
  return d;
}

}  // namespace

MetaTrainer::MetaTrainer(const MetaTrainingOptions& options, MetaEnvironment* env,
                         const FanOut* fan_out)
    : options_(options),
      env_(env),
      fan_out_(fan_out),
      dqn_options_(SeededDqn(options)),
      initial_(InitialNetwork(options)),
      trainer_(initial_, dqn_options_),
      parallel_(ThreadedFor(options.workers)) {}

void MetaTrainer::Restore(const MetaTrainingState& state) {
  state_ = state;
  seconds_before_ = state.seconds;
  acquisition::AcquisitionNetwork normalized = initial_;
  normalized.mutable_encoder().set_normalization(state.normalization);
  trainer_ = DqnTrainer(normalized, dqn_options_);
  trainer_.Restore(state.dqn);
  state_.dqn = DqnState{};
}

double MetaTrainer::Exploration(int episode) const {
  if (episode < options_.episodes_per_round) return -1.0;  // the first round explores uniformly
  const double decay_episodes =
      std::max(1.0, options_.explore_decay_fraction * static_cast<double>(options_.episodes));
  const double f = std::min(1.0, static_cast<double>(episode) / decay_episodes);
  return options_.explore_start + f * (options_.explore_end - options_.explore_start);
}

acquisition::AcquisitionNetwork MetaTrainer::Selected() const {
  acquisition::AcquisitionNetwork net = trainer_.online();
  if (state_.best_parameters.size() > 0) net.SetParameters(state_.best_parameters);
  return net;
}

std::vector<Episode> MetaTrainer::RollOut(int first, int count) const {
  const acquisition::AcquisitionNetwork snapshot = trainer_.online();
  return MapIndexed<Episode>(
      fan_out_, parallel_, count,
      [&](int i) {
        const int episode = first + i;
        return env_->RunEpisode(
            snapshot, episode, Exploration(episode),
            eval::DeriveSeed(options_.seed, 0x200000000ULL + static_cast<std::uint64_t>(episode)));
      },
      EncodeEpisode, DecodeEpisode);
}

void MetaTrainer::Normalize(const std::vector<Episode>& first_round) {
  state_.normalization = NormalizationFrom(first_round, options_.architecture.encoder.step_size());
  acquisition::AcquisitionNetwork normalized = trainer_.online();
  normalized.mutable_encoder().set_normalization(state_.normalization);
  trainer_ = DqnTrainer(normalized, dqn_options_);
}

double MetaTrainer::Update(int* applied) {
  *applied = 0;
  double loss = 0.0;
  if (trainer_.buffer().size() < options_.warmup_transitions) return 0.0;
  const int updates = static_cast<int>(
      std::lround(options_.updates_per_episode * static_cast<double>(options_.episodes_per_round)));
  for (int u = 0; u < updates; ++u) {
    const DqnUpdateReport r = trainer_.Update(parallel_, fan_out_);
    if (r.applied) {
      loss += r.loss;
      ++*applied;
    }
  }
  return *applied > 0 ? loss / *applied : 0.0;
}

bool MetaTrainer::Validate(std::string* why) {
  const acquisition::AcquisitionNetwork& online = trainer_.online();
  const std::optional<double> score = env_->Validate(online, state_.episodes_done, why);
  if (!score) return false;
  if (state_.best_episodes < 0 || *score > state_.best_score) {
    state_.best_score = *score;
    state_.best_episodes = state_.episodes_done;
    state_.best_parameters = online.GetParameters();
  }
  return true;
}

bool MetaTrainer::CheckpointDue(const MetaHooks& hooks, int last_checkpoint) const {
  return hooks.checkpoint && hooks.checkpoint_every > 0 &&
         (state_.episodes_done - last_checkpoint >= hooks.checkpoint_every ||
          state_.episodes_done == options_.episodes);
}

MetaSummary MetaTrainer::Run(const MetaHooks& hooks) {
  const auto start = std::chrono::steady_clock::now();
  const int K = options_.episodes_per_round;
  const int every = options_.validate_every;
  MetaProgress progress;
  progress.episodes_total = options_.episodes;
  int last_checkpoint = state_.episodes_done;
  int next_validation = (state_.episodes_done / every + 1) * every;
  while (state_.episodes_done < options_.episodes) {
    const int first = state_.episodes_done;
    const int count = std::min(K, options_.episodes - first);
    std::vector<Episode> round = RollOut(first, count);
    double gain = 0.0;
    for (int i = 0; i < count; ++i) {
      const Episode& e = round[static_cast<std::size_t>(i)];
      if (!e.ok)
        return {MetaStatus::kEpisodeFailure,
                "episode " + std::to_string(first + i) + ": " + e.message};
      gain += e.info_gain / count;
    }
    if (first == 0) Normalize(round);
    for (Episode& e : round)
      for (Transition& t : e.transitions) trainer_.Add(std::move(t));
    int applied = 0;
    progress.recent_loss = Update(&applied);
    state_.episodes_done = first + count;
    progress.episodes_done = state_.episodes_done;
    progress.recent_info_gain = gain;
    const bool at_end = state_.episodes_done == options_.episodes;
    progress.validated =
        state_.episodes_done >= next_validation || (at_end && options_.final_validation);
    if (progress.validated) {
      std::string why;
      if (!Validate(&why)) return {MetaStatus::kValidationFailure, why};
      next_validation = (state_.episodes_done / every + 1) * every;
    }
    progress.seconds = seconds_before_ + Seconds(start);
    if (hooks.progress) hooks.progress(progress);
    if (CheckpointDue(hooks, last_checkpoint)) {
      state_.seconds = progress.seconds;
      state_.dqn = trainer_.State();
      hooks.checkpoint(state_);
      state_.dqn = DqnState{};
      last_checkpoint = state_.episodes_done;
    }
  }
  state_.seconds = seconds_before_ + Seconds(start);
  return {MetaStatus::kOk, ""};
}

}  // namespace safetune::meta
