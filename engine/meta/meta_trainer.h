// MetaTrainer: the meta-training loop shared by every model type (paper Algorithm 1 around
// engine/meta's DqnTrainer). A model type supplies only what is its own through MetaEnvironment:
// the episode (its simulator and decision rule), and the validation (its held-out set and its real
// policy); the artifact's metadata stays with the model (models/admets/admets_training.h,
// models/aircraft/aircraft_training.h).
//
// The loop, in rounds of `episodes_per_round` episodes:
//   1. roll out the round's episodes with one frozen copy of the online network, episode k seeded
//      DeriveSeed(seed, 2^33 + k) with exploration Exploration(k), in parallel (the FanOut's
//      parts, each on `workers` threads); a failed episode stops training (kEpisodeFailure);
//   2. after the first round, fix the encoder's normalization to the mean and std of that round's
//      step vectors (the first round explores uniformly) and restart the DQN from there;
//   3. add the round's transitions to the replay buffer in episode order;
//   4. once the buffer holds warmup_transitions, round(K · updates_per_episode) DQN updates;
//   5. every validate_every episodes (and at the end when final_validation) validate the online
//      network; the best score's parameters are kept (Selected());
//   6. report progress, and every checkpoint_every episodes (and at the end) hand the resumable
//      state to the checkpoint hook.
// Every step is a function of the seed and the state, so the result is bit-identical for any
// number of threads and parts, and a run resumed from a checkpoint equals the straight run.
//
//   AdmetsEnvironment env(options, fan_out);           // a MetaEnvironment
//   meta::MetaTrainer trainer(loop_options, &env, fan_out);
//   if (resume) trainer.Restore(*resume);
//   meta::MetaSummary s = trainer.Run(hooks);
//   acquisition::AcquisitionNetwork best = trainer.Selected();
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "engine/acquisition/acquisition_network.h"
#include "engine/meta/dqn_trainer.h"
#include "engine/meta/fan_out.h"
#include "engine/meta/replay_buffer.h"

namespace safetune::meta {

struct MetaTrainingOptions {
  int episodes = 1;  // >= 1
  std::uint64_t seed = 0;
  int workers = 1;                   // threads of this process (any count, same result)
  int episodes_per_round = 1;        // K, >= 1
  double updates_per_episode = 0.0;  // DQN updates after each round: round(K · this), >= 0
  int warmup_transitions = 0;        // no update before the buffer holds this many
  int validate_every = 1;            // episodes, >= 1
  bool final_validation = true;      // also validate after the last round
  // Exploration(k): < 0 (uniform) in the first round, then linear from start to end over the
  // first decay_fraction of the episodes, constant after.
  double explore_start = 0.0, explore_end = 0.0, explore_decay_fraction = 1.0;
  acquisition::AcquisitionNetwork::Architecture architecture;
  DqnOptions dqn;  // its seed is replaced by DeriveSeed(seed, 0xd9)
  bool IsValid(std::string* why) const;
};

// One rolled-out episode, as the loop needs it.
struct Episode {
  std::vector<Transition> transitions;
  double info_gain = 0.0;
  bool ok = true;
  std::string message;  // when !ok
};
// Exact binary round trip (the FanOut's wire form).
std::string EncodeEpisode(const Episode& e);
Episode DecodeEpisode(const std::string& bytes);

class MetaEnvironment {
 public:
  virtual ~MetaEnvironment() = default;
  // Episode `index` rolled out with `net` (explore < 0: uniform). Called concurrently for
  // different indices: must be thread-safe and a function of its arguments.
  virtual Episode RunEpisode(const acquisition::AcquisitionNetwork& net, int index, double explore,
                             std::uint64_t seed) const = 0;
  // Scores `net` (higher is better) after `episodes_done` episodes and records the evaluation
  // as the model keeps it; nullopt (and *why) when it could not be evaluated. Called on every
  // part of the FanOut (it may fan out itself).
  virtual std::optional<double> Validate(const acquisition::AcquisitionNetwork& net,
                                         int episodes_done, std::string* why) = 0;
};

// The resumable state (the model's checkpoint adds its validation records around it).
struct MetaTrainingState {
  int episodes_done = 0;
  double seconds = 0.0;  // training wall time (this run plus resumed runs)
  acquisition::HistoryEncoder::Normalization normalization;
  DqnState dqn;                     // filled only when handed to the checkpoint hook
  Eigen::VectorXd best_parameters;  // empty until the first validation
  int best_episodes = -1;
  double best_score = 0.0;
};

struct MetaProgress {
  int episodes_done = 0, episodes_total = 0;
  double seconds = 0.0;
  double recent_info_gain = 0.0;  // mean episode information gain over the last round
  double recent_loss = 0.0;       // mean Bellman loss of the last round's applied updates
  bool validated = false;         // a validation ran after this round
};

struct MetaHooks {
  std::function<void(const MetaProgress&)> progress;         // after each round; may be empty
  int checkpoint_every = 0;                                  // episodes; 0: never
  std::function<void(const MetaTrainingState&)> checkpoint;  // may be empty
};

enum class MetaStatus { kOk = 0, kEpisodeFailure = 1, kValidationFailure = 2 };
std::string_view ToString(MetaStatus s);
struct MetaSummary {
  MetaStatus status = MetaStatus::kOk;
  std::string message;
  bool IsUsable() const { return status == MetaStatus::kOk; }
};

class MetaTrainer {
 public:
  // Preconditions: options.IsValid(); env outlives the trainer; fan_out may be null (this
  // process's threads only) and, when not, every part constructs and runs the same trainer.
  MetaTrainer(const MetaTrainingOptions& options, MetaEnvironment* env, const FanOut* fan_out);

  // Continue from a checkpoint (before Run). Precondition: its sizes match the architecture.
  void Restore(const MetaTrainingState& state);
  // Trains until options.episodes; stops at the first failed episode or validation.
  MetaSummary Run(const MetaHooks& hooks);

  const MetaTrainingState& state() const { return state_; }
  const DqnTrainer& dqn() const { return trainer_; }
  // The online network with the best validated parameters (the online one before any).
  acquisition::AcquisitionNetwork Selected() const;
  double Exploration(int episode) const;

 private:
  std::vector<Episode> RollOut(int first, int count) const;
  void Normalize(const std::vector<Episode>& first_round);
  double Update(int* applied);
  bool Validate(std::string* why);
  bool CheckpointDue(const MetaHooks& hooks, int last_checkpoint) const;

  MetaTrainingOptions options_;
  MetaEnvironment* env_;
  const FanOut* fan_out_;
  DqnOptions dqn_options_;
  acquisition::AcquisitionNetwork initial_;
  DqnTrainer trainer_;
  ParallelFor parallel_;
  MetaTrainingState state_;
  double seconds_before_ = 0.0;
};

// What a model type adds around the loop's types: its validation record (ADMETS's
// ValidationPoint, the aircraft's AircraftValidation) in the checkpoint and the progress, and
// the hooks that receive them. A model's environment keeps the records; Bind adds them.
template <typename Record>
struct MetaCheckpoint : MetaTrainingState {
  std::vector<Record> validation;
};
template <typename Record>
struct MetaProgressOf : MetaProgress {
  std::optional<Record> last_validation;
};
template <typename Record>
struct MetaRunHooks {
  std::function<void(const MetaProgressOf<Record>&)> progress;    // after each round; may be empty
  int checkpoint_every = 0;                                       // episodes; 0: never
  std::function<void(const MetaCheckpoint<Record>&)> checkpoint;  // may be empty
  // Where episodes and validations run: null = this process's threads; otherwise every part of
  // the FanOut runs the same training (and gets the same hooks called).
  const FanOut* fan_out = nullptr;

  // The loop's hooks, adding the validation records `records` points to (the environment's).
  MetaHooks Bind(const std::vector<Record>* records) const {
    MetaHooks h;
    if (progress)
      h.progress = [this, records](const MetaProgress& p) {
        MetaProgressOf<Record> full;
        static_cast<MetaProgress&>(full) = p;
        if (!records->empty()) full.last_validation = records->back();
        progress(full);
      };
    h.checkpoint_every = checkpoint_every;
    if (checkpoint)
      h.checkpoint = [this, records](const MetaTrainingState& s) {
        MetaCheckpoint<Record> c;
        static_cast<MetaTrainingState&>(c) = s;
        c.validation = *records;
        checkpoint(c);
      };
    return h;
  }
};

// Mean and std of each step entry over the last state of every episode (which holds its whole
// history); std floored at 1e-3; zero shift and unit scale when no episode has a transition.
acquisition::HistoryEncoder::Normalization NormalizationFrom(const std::vector<Episode>& episodes,
                                                             int step_size);

}  // namespace safetune::meta
