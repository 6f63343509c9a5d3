// `safetune bench aircraft`: the paper's aircraft evaluation (issue 12) over the decision
// function (aircraft_decision.h), every rule on the same damaged flights.
//
// A trial is one flight of the GTM T2 plant (80 KEAS, 800 ft; damage on at t = 0, from the damaged
// aircraft's own level trim when it has one, else from the nominal trim):
//   1. an initial set of `initial_actions` seeded small excitations about the hold controls,
//   2. `decisions` decisions, each applying its T actions (each held frame.hold_seconds()),
//      refit after each decision (inside the next Decide). A decision that fails closed applies
//      the hold controls for its T actions (the bench's pilot; counted, never hidden).
//   3. the error e_t of the ensemble mean on the damage case's fixed, seeded held-out transition
//      set (NormalizedMse) before each decision and after the last.
// A trial ends early when the plant diverges or α reaches its hard limit.
//
// Metrics (per rule): information gain (e_0 − e_M)/e_0 per trial (mean, 95 % CI) and pooled
// Σ(e_0 − e_M)/Σ e_0; the gain curve per decision and per batch of three transitions; the
// return-to-sphere rate, L1 (the paper's) and L2 (the plant's sphere), per decision and per trial
// (all decisions of the trial returned); decision times (linearize + encode + optimize + verify,
// refit excluded) median and p95, refit median; the statuses of failed decisions.
//
// Held-out damage: `synthetic` draws from DamageSampler with a seed never used in training or
// selection (9001 + case), or `nasa`: the measured cases rudder off, left outboard flap off, left
// elevator off, 25 % left wing tip and 100 % left stabilizer, plus 100 % vertical tail reported
// apart as a stress case. Common random numbers: every rule sees the same damage, initial set and
// decision seeds in a trial.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/acquisition/acquisition_network.h"
#include "engine/meta/fan_out.h"
#include "engine/milp/milp_solver.h"
#include "models/aircraft/aircraft_decision.h"
#include "models/aircraft/learning_frame.h"
#include "models/aircraft/plant.h"

namespace safetune::aircraft {

enum class HeldOutKind { kSynthetic = 0, kNasa = 1 };

struct AircraftBenchOptions {
  std::string plant = "gtm";  // "gtm" (the 747 row is not implemented yet)
  HeldOutKind held_out = HeldOutKind::kNasa;
  int synthetic_cases = 4;     // >= 1, for kSynthetic
  bool include_stress = true;  // kNasa: the 100 % vertical tail stress case
  std::vector<AircraftPolicy> policies = {AircraftPolicy::kPassive, AircraftPolicy::kUncertainty,
                                          AircraftPolicy::kDiversity, AircraftPolicy::kRandom};
  int trials = 2;                   // per damage case, >= 1
  int decisions = 30;               // M >= 1
  int initial_actions = 6;          // >= DecisionOptions::min_transitions
  double initial_amplitude = 0.15;  // excitation ± about the hold controls (scaled), (0, 1]
  int held_out_transitions = 1000;  // >= 2
  std::uint64_t seed = 9001;        // held-out damage, held-out sets, trial streams
  bool compare_targets = false;     // add the residual-vs-Δx comparison
  DecisionOptions decision;         // policy and seed are set per run
  LearningFrameOptions frame;
  const acquisition::AcquisitionNetwork* meta = nullptr;  // not owned; required for kMeta

  bool IsValid(std::string* why) const;
};

// How a flight starts: the damaged aircraft's hold controls (scaled, clipped to the box) and
// whether the plant can start from its own level trim (else the nominal trim's controls, 0).
struct FlightStart {
  Eigen::VectorXd hold = Eigen::VectorXd::Zero(4);
  bool damaged_trim = false;
};
FlightStart StartOf(const LearningFrame& frame, const DamageVector& damage);

// One flight of the damaged GTM plant in the frame's coordinates (the bench's and meta-training's
// episodes): Apply holds a scaled action for the frame's hold and logs the transition; the flight
// ends (alive() false, ended() says why) when the plant diverges or α reaches its hard limit.
class Flight {
 public:
  // When the plant cannot be built or reset, alive() is false and ended() starts with "plant:".
  Flight(const LearningFrame& frame, const DamageVector& damage, const FlightStart& start);
  bool alive() const { return alive_; }
  const std::string& ended() const { return ended_; }
  const Eigen::VectorXd& x() const { return x_; }
  const TransitionLog& log() const { return log_; }
  const FlightStart& start() const { return start_; }
  // The plant's observation now (the GtmPlant's 14 entries, psi included: what a client of the
  // service sends as the aircraft's state); empty when the plant could not be built.
  Eigen::VectorXd observation() const;
  // Precondition: u has 4 entries in [-1, 1]. Nothing happens once the flight ended.
  void Apply(const Eigen::VectorXd& u);
  // The initial set: `count` excitations uniform ±amplitude about the hold controls (clipped to
  // the box) from std::mt19937_64(seed); returns the last action applied (the hold when none).
  Eigen::VectorXd Excite(int count, double amplitude, std::uint64_t seed);

 private:
  const LearningFrame* frame_;
  FlightStart start_;
  std::unique_ptr<GtmPlant> plant_;
  Eigen::VectorXd x_;
  TransitionLog log_;
  bool alive_ = true;
  std::string ended_;
};

// The held-out NASA cases (aircraft-gtm.md §6.3): rudder off, left outboard flap off, left
// elevator off, 25 % left wing tip, 100 % left stabilizer, and with `stress` the 100 % vertical
// tail (its name contains "stress").
std::vector<std::pair<std::string, DamageVector>> NasaCases(bool stress);

// Every trial of `policy` on `cases` (the bench's flights and seed streams from options.seed:
// case c, trial t uses the same held-out set and trial seed as RunAircraftBench), summarized as
// one policy row of the bench; cases run concurrently on `workers` threads, and over fan_out's
// processes when given (the result does not depend on either). With
// options.decision.gap_candidates > 0 (meta) the row also has the
// sampled-argmax gap: sampled_gap_median / _max (MILP value − best sampled value per decision)
// and sampled_better_decisions (the sampled candidate beat the MILP's answer, e.g. at a time
// limit). meta-training validates with it.
nlohmann::json EvaluatePolicy(const LearningFrame& frame,
                              const std::vector<std::pair<std::string, DamageVector>>& cases,
                              AircraftPolicy policy, const AircraftBenchOptions& options,
                              const MilpSolver& solver, int workers,
                              const meta::FanOut* fan_out = nullptr);

// The whole evaluation as JSON: {"options": ..., "cases": [...], "policies": {name: summary},
// "stress": {...}, "dynamics_targets": [...]}. nullptr-free; *why on invalid options or when the
// frame cannot be built (then the JSON is null).
// The (case, policy) runs of `trials` trials each are spread over fan_out's processes when given
// (every process returns the same JSON, bit-identical to the one-process run but for timings).
nlohmann::json RunAircraftBench(const AircraftBenchOptions& options, const MilpSolver& solver,
                                std::string* why, const meta::FanOut* fan_out = nullptr);

// The residual-vs-Δx comparison alone: per damage case and data size n, the held-out error of
// each target's ensemble fitted on the same n random-action transitions from the flight.
nlohmann::json CompareDynamicsTargets(
    const LearningFrame& frame, const std::vector<std::pair<std::string, DamageVector>>& cases,
    const std::vector<int>& sizes, const DecisionOptions& options, int held_out_transitions,
    std::uint64_t seed);

}  // namespace safetune::aircraft
