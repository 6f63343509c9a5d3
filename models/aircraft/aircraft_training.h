// Aircraft meta-training (issue 12): the DQN of engine/meta over damaged-GTM flights, and the
// versioned artifact models/aircraft/acquisition.json that the bench's (and the server's) meta
// rule loads.
//
// Episode (RunAircraftTrainingEpisode): a damage drawn from DamageSampler on the TRAINING seed
// stream (DeriveSeed(seed, 2^32 + episode); the bench's held-out synthetic draws use the plain
// seeds 9001 + c, the NASA cases are never drawn), a flight (aircraft_bench.h Flight) from the
// damaged trim with the bench's initial excitations, then `decisions` decisions. Each decision is
// built from Decide's own pieces (PrepareDecision: refit, linearization, L1 chance spec, limits;
// EncoderSteps: the encoder's input) and chooses among a finite candidate set
// (SequenceCandidates: the anchor = safest sequence, seeded feasible draws of the whole set and
// feasible perturbations of the anchor, so near the sphere's edge there are some): the argmax of
// the MILP's objective λ1 Q(U, Z) + λ Φ⁻¹(p) (Q̄ is a constant), or with probability `explore` a
// uniform candidate; exploration never leaves the feasible set. Reward of decision t:
// (e_t − e_{t+1}) / e_0, e the nine-entry NMSE of the refitted ensemble on this damage's fixed,
// seeded held-out transitions (NormalizedMse); an episode's rewards sum to its information gain.
// The Bellman target's next candidates are the next decision's candidate set with λ Φ⁻¹(p) as
// bonus; the transition is terminal after the last decision, when the flight ends (diverged, α
// limit) or when the next state has no candidate (fail closed).
//
// Training (TrainAircraftAcquisition, the loop of engine/meta/meta_trainer.h): rounds of
// `episodes_per_round` episodes rolled out with one frozen copy of the online network on
// `workers` threads, their transitions added in episode order, then round(K · updates_per_episode)
// DQN updates with fixed gradient chunks: bit-identical for a seed whatever the worker count. The
// encoder's normalization is the mean/std of the first (uniformly exploring) round's steps.
// Validation every `validate_every` episodes and at the end runs the REAL meta rule (Decide →
// MILP) on held-out validation damages (DamageSampler on its own seed stream) through the bench's
// flights (EvaluatePolicy), with the sampled-argmax gap measured per decision; the network with
// the best pooled validation gain is returned. Validation's MILP limit is
// validation_time_limit_seconds (30 s), not the product's 1 s, so that it is a function of the
// seed; a record's time_limited_decisions says whether it ever bound.
//
// Artifact (kind "aircraft_acquisition", format_version 1):
//   {"format_version": 1, "kind": "aircraft_acquisition", "metadata": {...}, "network": {...}}
// The shipped Q is the trained Q times dqn.lambda1, so the product's λ1 = 1 decides as trained.
//
//   AircraftTrainingOptions o;  o.episodes = 400;  o.workers = 2;
//   AircraftTrainingSummary s;
//   std::optional<AircraftTrainingResult> r = TrainAircraftAcquisition(o, {}, nullptr, cbc, &s);
//   nlohmann::json doc = AircraftArtifactToJson(MakeAircraftArtifact(*r, o));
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
#include "engine/meta/meta_trainer.h"
#include "engine/milp/milp_solver.h"
#include "models/aircraft/aircraft_decision.h"
#include "models/aircraft/damage.h"
#include "models/aircraft/learning_frame.h"

namespace safetune::aircraft {

struct AircraftArtifact {
  acquisition::AcquisitionNetwork network;
  nlohmann::json metadata = nlohmann::json::object();
};
nlohmann::json AircraftArtifactToJson(const AircraftArtifact& artifact);
// nullopt (and *why) for another kind or version, a malformed network, one not of the aircraft's
// shape (action 4, outcome 13, query 4·T for T in [1, 4]) or a metadata member not an object.
std::optional<AircraftArtifact> AircraftArtifactFromJson(const nlohmann::json& doc,
                                                         std::string* why);

// Encoder for 4 controls and 13 states (LSTM 32, Z 16), Q over U (4·horizon) with 2×8 ReLU
// layers: the size that keeps the meta MILP inside the decision's time target
// (docs/decisions/aircraft.md).
acquisition::AcquisitionNetwork::Architecture AircraftArchitecture(int horizon);

struct AircraftTrainingOptions {
  int episodes = 400;  // >= 1
  std::uint64_t seed = 0;
  int workers = 2;                   // threads (any count, same result)
  int episodes_per_round = 4;        // K, >= 1
  double updates_per_episode = 8.0;  // DQN updates per episode, in [0, 1000]
  int warmup_transitions = 32;       // no update before the buffer holds this many
  // The flight: as the bench (aircraft_bench.h).
  int decisions = 10;               // M per episode, >= 1
  int initial_actions = 6;          // >= decision.min_transitions
  double initial_amplitude = 0.15;  // (0, 1]
  int held_out_transitions = 300;   // the reward's held-out set per damage, >= 2
  // Candidates per decision (SequenceCandidates): feasible draws + around the anchor + anchor.
  int candidate_draws = 32;
  int candidates_around_anchor = 32;
  // Exploration: probability of a uniform candidate, linear from start to end over the first
  // explore_decay_fraction of the episodes; the first round explores uniformly.
  double explore_start = 0.5, explore_end = 0.05;
  double explore_decay_fraction = 0.6;
  double reward_floor = 1e-6;  // reward denominator max(e_0, floor)
  // Rewards are clipped to [−reward_clip, reward_clip] (0: off). A refit on a flight that left
  // the held-out set's region can raise the error 10–100× in one decision (an episode "gain" of
  // −80 in the first minute of training); unclipped, those outliers dominate the Bellman targets.
  double reward_clip = 1.0;
  DecisionOptions decision;  // horizon, ε, limits, ensemble, MILP (policy ignored)
  LearningFrameOptions frame;
  DamageSampler::Options damage;  // the training distribution (and the validation one)
  acquisition::AcquisitionNetwork::Architecture architecture = AircraftArchitecture(2);
  meta::DqnOptions dqn = [] {
    meta::DqnOptions d;
    d.lambda1 = 3.0;  // Q against λ Φ⁻¹(p) (as ADMETS); the shipped Q is scaled by it
    d.gamma = 0.5;
    d.replay_capacity = 4000;  // a transition holds two histories (~20 KB)
    return d;
  }();
  // Validation on held-out damages (their own seed stream), through the real MILP.
  int validation_damages = 4;
  int validation_trials = 1;
  int validate_every = 40;  // episodes; validation also runs at the end
  int validation_gap_candidates = 64;
  // The validation MILP's wall-clock limit. The product's 1 s (DecisionOptions::DefaultMilp)
  // makes a validation, and so the selected network, depend on the machine's load whenever it
  // binds (seen in the worker-count test on the loaded machine); 30 s keeps validation a
  // function of the seed (time_limited_decisions in each record says whether it ever bound).
  double validation_time_limit_seconds = 30.0;
  std::uint64_t validation_seed = 0x5eed5a1e;

  bool IsValid(std::string* why) const;
};

struct AircraftValidation {
  int episodes = 0;        // training episodes before it
  nlohmann::json summary;  // the bench's policy row (EvaluatePolicy)
  double gain_pooled = 0.0;
  double seconds = 0.0;
};

// Progress after each round, the resumable state saved at round boundaries and the hooks
// (engine/meta/meta_trainer.h: the loop's, with the aircraft's validation records).
using AircraftTrainingProgress = meta::MetaProgressOf<AircraftValidation>;
using AircraftTrainingCheckpoint = meta::MetaCheckpoint<AircraftValidation>;
struct AircraftTrainingHooks : meta::MetaRunHooks<AircraftValidation> {
  bool final_validation = true;  // validate at the end (tests may skip it)
};

struct AircraftTrainingResult {
  acquisition::AcquisitionNetwork network;  // the best validated network (unscaled Q)
  Eigen::VectorXd final_parameters;         // the online network at the end
  int selected_episodes = -1;
  int episodes = 0;
  double seconds = 0.0;
  std::vector<AircraftValidation> validation;
  std::int64_t updates = 0;
  std::int64_t transitions = 0;
};

enum class AircraftTrainingStatus {
  kOk = 0,
  kInvalidOptions = 1,
  kEpisodeFailure = 2,
  kValidationFailure = 3
};
const char* ToString(AircraftTrainingStatus s);
struct AircraftTrainingSummary {
  AircraftTrainingStatus status = AircraftTrainingStatus::kOk;
  std::string message;
  bool IsUsable() const { return status == AircraftTrainingStatus::kOk; }
  std::string BriefReport() const;
};

struct AircraftEpisode {
  std::vector<meta::Transition> transitions;
  double initial_error = 0.0, final_error = 0.0, info_gain = 0.0;
  int decisions = 0;    // decisions taken
  int returned_l1 = 0;  // of them, x_{t+T} inside the L1 sphere
  std::string ended;    // "" or why the flight ended early / the episode stopped
  bool ok = true;       // false: the plant could not be built or the first fit failed
  std::string message;
};
// explore < 0: uniform over the candidates.
AircraftEpisode RunAircraftTrainingEpisode(const LearningFrame& frame,
                                           const acquisition::AcquisitionNetwork& net,
                                           const DamageVector& damage,
                                           const AircraftTrainingOptions& options, double explore,
                                           std::uint64_t seed, const MilpSolver& solver);

// The training damage of episode k, and the held-out validation damages.
DamageVector TrainingDamage(const AircraftTrainingOptions& options, int episode);
std::vector<std::pair<std::string, DamageVector>> ValidationDamages(
    const AircraftTrainingOptions& options);

std::optional<AircraftTrainingResult> TrainAircraftAcquisition(
    const AircraftTrainingOptions& options, const AircraftTrainingHooks& hooks,
    const AircraftTrainingCheckpoint* resume, const MilpSolver& solver,
    AircraftTrainingSummary* summary);

AircraftArtifact MakeAircraftArtifact(const AircraftTrainingResult& result,
                                      const AircraftTrainingOptions& options);

bool WriteAircraftCheckpoint(const std::filesystem::path& file, const AircraftTrainingCheckpoint& c,
                             std::string* why);
// nullopt for a missing, truncated or foreign file, or one for another network size.
std::optional<AircraftTrainingCheckpoint> ReadAircraftCheckpoint(const std::filesystem::path& file,
                                                                 int net_parameters, int step_size,
                                                                 std::string* why);

}  // namespace safetune::aircraft
