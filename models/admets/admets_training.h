// ADMETS meta-training: the episode of algorithm.md §4 on procedural synthetic rats, the DQN loop
// around engine/meta's trainer, and the versioned artifact file that ships the trained acquisition
// network (models/admets/acquisition.json).
//
// Episode (RunTrainingEpisode): a synthetic rat drawn by SampleSyntheticRat — NEVER one of the six
// real rats, which are the held-out test — is observed at the safe seeds {0, 0.5, 1} V, then for
// M = 15 steps: the GP (AdmetsSurrogate, MAP refit) gives the grid model, MetaHistorySteps the
// encoder's input, MetaDecisionSpec the allowed set (the policy's own), and the action is the
// argmax of the policy's objective λ1(Q − Q̄) + Φ by exact enumeration, perturbed by exploration
// noise (Gaussian in volts, or with a small probability a uniform allowed point) and projected
// back onto the allowed set (the nearest allowed grid point), so exploration never leaves the safe
// set or the hard limits. Reward r_t = (e_{t−1} − e_t) / max(e_0, floor) with engine/eval's error
// and floored denominator; the rewards of an episode sum to its information gain.
//
// Training (TrainAdmetsAcquisition, the loop of engine/meta/meta_trainer.h): rounds of
// `episodes_per_round` episodes, each rolled out with the same frozen copy of the online network
// and seeded DeriveSeed(seed, episode); rounds run on `workers` threads (and over the hooks'
// FanOut's processes) and their transitions enter the replay buffer in episode order, then a fixed
// number of DQN updates follows (their minibatch gradients split into fixed chunks). The result is
// therefore bit-identical for a given seed whatever the number of workers. The encoder's
// normalization constants are the mean and std of the step vectors of the first (uniformly
// exploring) round. Every `validate_every` episodes the online network is scored on a fixed set of
// held-out synthetic rats by RunReplay with the real MetaPolicy (the MILP); the network with the
// best pooled validation information gain is the one returned.
//
// Artifact document (kind "admets_acquisition", format_version 1):
//   {"format_version": 1, "kind": "admets_acquisition",
//    "metadata": {"seed", "episodes", "workers", "training_seconds", "validation": [...],
//                 "training_distribution": {...}, "options": {...}, ...},
//    "network": <engine/acquisition AcquisitionNetworkToJson>}
// The network must have the ADMETS shape (one action, one outcome, one query input).
//
//   AdmetsTrainingOptions o;  o.episodes = 2000;  o.seed = 0;  o.workers = 2;
//   TrainingSummary summary;
//   std::optional<TrainingResult> r = TrainAdmetsAcquisition(o, TrainingHooks{}, nullptr,
//   &summary); nlohmann::json doc = AcquisitionArtifactToJson(MakeArtifact(*r, o));
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/acquisition/acquisition_network.h"
#include "engine/meta/dqn_trainer.h"
#include "engine/meta/fan_out.h"
#include "engine/meta/meta_trainer.h"
#include "models/admets/admets_replay.h"
#include "models/admets/synthetic_rat.h"

namespace safetune::admets {

struct AcquisitionArtifact {
  acquisition::AcquisitionNetwork network;
  nlohmann::json metadata = nlohmann::json::object();
};

nlohmann::json AcquisitionArtifactToJson(const AcquisitionArtifact& artifact);
// nullopt (and *why naming the field) for another kind or version, a missing or malformed
// network, a network not of the ADMETS shape, or a metadata member that is not an object.
std::optional<AcquisitionArtifact> AcquisitionArtifactFromJson(const nlohmann::json& doc,
                                                               std::string* why);

struct AdmetsTrainingOptions {
  int episodes = 8000;  // training episodes, >= 1
  std::uint64_t seed = 0;
  int workers = 2;  // threads for rollouts, gradients and validation (any count, same result)
  int episodes_per_round = 8;        // K: episodes rolled out with one frozen snapshot, >= 1
  double updates_per_episode = 4.0;  // DQN updates after each round: round(K · this), >= 0
  int warmup_transitions = 256;      // no update before the buffer holds this many
  // Episode environment: space, limits, seeds, GP options; its steps are the episode's M.
  ReplayOptions environment;
  SyntheticRatOptions rats;  // the training distribution (algorithm.md §5)
  // Q's candidate inputs: [a; μ; σ; aμ; aσ] (policy::MetaQueryInputs with query_size 5).
  acquisition::AcquisitionNetwork::Architecture architecture = [] {
    acquisition::AcquisitionNetwork::Architecture a;
    a.query_size = 5;
    return a;
  }();
  // DQN defaults (engine/meta) except γ = 0.5 and λ1 = 3: the weight of Q against Φ in the policy's
  // argmax during training; the shipped Q is scaled by it (MakeArtifact). docs/decisions/meta.md.
  meta::DqnOptions dqn = [] {
    meta::DqnOptions d;
    d.lambda1 = 3.0;
    d.gamma = 0.5;  // session 3: with the expected reward, as good as 0 and 0.9 (meta.md)
    return d;
  }();
  // Reward denominator: max(e_0, reward_floor); 0 means the metric's floor, one grid step
  // (the spec's; heavy-tailed, see docs/decisions/meta.md).
  double reward_floor = 0.25;
  // Reward samples K: 0 = the realised reward (e_{t−1} − e_t)/den of the observation the episode
  // continues with; K >= 1 = its expectation over the observation noise, estimated from K
  // independent simulated observations at the chosen setting (the GP conditioned on each):
  // r_t = (e_{t−1} − mean_k e_t^(k))/den. E[r | s, a] — what Q estimates — is unchanged; the
  // single-observation noise of â* is averaged out. The episode still continues with its own
  // observation, so rewards sum to the episode's gain only in expectation.
  int reward_samples = 16;
  // Exploration: std (volts) of the Gaussian perturbation, linear from start to end over the
  // first explore_decay_fraction of the episodes; a uniform allowed point with probability
  // explore_uniform. The first round explores uniformly.
  double explore_std_start = 0.8, explore_std_end = 0.15;
  double explore_decay_fraction = 0.6;
  double explore_uniform = 0.1;
  // Validation on held-out synthetic rats (their own seed stream, never a training rat).
  int validation_rats = 192;
  int validation_trials = 2;
  int validate_every = 100;  // episodes; validation also runs at the end
  // Periodic validations decide by exact enumeration (MetaPolicy::Options::enumerate: the same
  // optimum as the MILP); the selected network is validated once more with the MILP (CBC).
  std::uint64_t validation_seed = 0x5eed5a1e;
  bool IsValid(std::string* why) const;
};

struct ValidationPoint {
  int episodes = 0;               // training episodes before this evaluation
  double info_gain_mean = 0.0;    // mean over rats of the per-trial mean information gain
  double info_gain_pooled = 0.0;  // 1 − Σ e_M / Σ e_0 over every validation trial
  double final_error = 0.0;
  double unsafe_rate = 0.0;
  double seconds = 0.0;  // wall time of this evaluation
};

// Progress after each round (the loop's, with the last validation), the resumable state saved at
// round boundaries (the loop's, with the validation curve), and the hooks that receive them and
// say where episodes and validations run (engine/meta/meta_trainer.h).
using TrainingProgress = meta::MetaProgressOf<ValidationPoint>;
using TrainingCheckpoint = meta::MetaCheckpoint<ValidationPoint>;
using TrainingHooks = meta::MetaRunHooks<ValidationPoint>;

struct TrainingResult {
  acquisition::AcquisitionNetwork network;  // the best validated network
  int selected_episodes = 0;                // when it was validated
  int episodes = 0;
  double seconds = 0.0;
  std::vector<ValidationPoint> validation;
  ValidationPoint bao_validation;            // the BaO baseline on the same validation rats
  ValidationPoint selected_milp_validation;  // the selected network decided by the MILP (CBC)
  std::uint64_t updates = 0;
};

enum class TrainingStatus {
  kOk = 0,
  kInvalidOptions = 1,
  kEpisodeFailure = 2,
  kValidationFailure = 3
};
std::string_view ToString(TrainingStatus s);
struct TrainingSummary {
  TrainingStatus status = TrainingStatus::kOk;
  std::string message;
  bool IsUsable() const { return status == TrainingStatus::kOk; }
  std::string BriefReport() const;
};

// One training episode. explore_std < 0 means uniform exploration over the allowed set.
struct EpisodeOutcome {
  std::vector<meta::Transition> transitions;
  double info_gain = 0.0;
  double initial_error = 0.0, final_error = 0.0;
  bool ok = true;
  std::string message;  // when !ok: the GP could not be conditioned
};
EpisodeOutcome RunTrainingEpisode(const acquisition::AcquisitionNetwork& net,
                                  const SyntheticRat& rat, const AdmetsTrainingOptions& options,
                                  double explore_std, std::uint64_t seed);

// The held-out validation rats: DeriveSeed(validation_seed, k) streams, k < validation_rats.
std::vector<SyntheticRat> ValidationRats(const AdmetsTrainingOptions& options);
// Scores `policy` on the validation rats with RunReplay (environment options, validation_trials
// trials each); rats run in parallel on `workers` threads, and over fan_out's parts when given
// (the same result).
std::optional<ValidationPoint> Validate(const policy::Policy& policy,
                                        const AdmetsTrainingOptions& options, int workers,
                                        std::string* why, const meta::FanOut* fan_out = nullptr);

std::optional<TrainingResult> TrainAdmetsAcquisition(const AdmetsTrainingOptions& options,
                                                     const TrainingHooks& hooks,
                                                     const TrainingCheckpoint* resume,
                                                     TrainingSummary* summary);

// The artifact: the network and metadata (seed, episodes, workers, training_seconds, validation
// curve, selected episode, BaO's validation score, the training distribution, the options).
AcquisitionArtifact MakeArtifact(const TrainingResult& result,
                                 const AdmetsTrainingOptions& options);

// Binary checkpoint files (exact doubles). Write returns false (and *why) on an I/O error; Read
// returns nullopt for a missing, truncated or foreign file or one written for other sizes
// (`net_parameters` = the online network's parameter count).
bool WriteTrainingCheckpoint(const std::filesystem::path& file, const TrainingCheckpoint& c,
                             std::string* why);
std::optional<TrainingCheckpoint> ReadTrainingCheckpoint(const std::filesystem::path& file,
                                                         int net_parameters, std::string* why);

}  // namespace safetune::admets
