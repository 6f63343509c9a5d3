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
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/acquisition/acquisition_network.h"
#include "engine/milp/milp_solver.h"
#include "models/aircraft/aircraft_decision.h"
#include "models/aircraft/learning_frame.h"

namespace safetune::aircraft {

enum class HeldOutKind { kSynthetic = 0, kNasa = 1 };

struct AircraftBenchOptions {
  std::string plant = "gtm";  // "gtm" (the 747 row is not implemented yet)
  HeldOutKind held_out = HeldOutKind::kNasa;
  int synthetic_cases = 4;    // >= 1, for kSynthetic
  bool include_stress = true; // kNasa: the 100 % vertical tail stress case
  std::vector<AircraftPolicy> policies = {AircraftPolicy::kPassive, AircraftPolicy::kUncertainty,
                                          AircraftPolicy::kDiversity, AircraftPolicy::kRandom};
  int trials = 2;              // per damage case, >= 1
  int decisions = 30;          // M >= 1
  int initial_actions = 6;     // >= DecisionOptions::min_transitions
  double initial_amplitude = 0.15;  // excitation ± about the hold controls (scaled), (0, 1]
  int held_out_transitions = 1000;  // >= 2
  std::uint64_t seed = 9001;   // held-out damage, held-out sets, trial streams
  bool compare_targets = false;  // add the residual-vs-Δx comparison
  DecisionOptions decision;    // policy and seed are set per run
  LearningFrameOptions frame;
  const acquisition::AcquisitionNetwork* meta = nullptr;  // not owned; required for kMeta

  bool IsValid(std::string* why) const;
};

// The whole evaluation as JSON: {"options": ..., "cases": [...], "policies": {name: summary},
// "stress": {...}, "dynamics_targets": [...]}. nullptr-free; *why on invalid options or when the
// frame cannot be built (then the JSON is null).
nlohmann::json RunAircraftBench(const AircraftBenchOptions& options, const MilpSolver& solver,
                                std::string* why);

// The residual-vs-Δx comparison alone: per damage case and data size n, the held-out error of
// each target's ensemble fitted on the same n random-action transitions from the flight.
nlohmann::json CompareDynamicsTargets(const LearningFrame& frame,
                                      const std::vector<std::pair<std::string, DamageVector>>& cases,
                                      const std::vector<int>& sizes, const DecisionOptions& options,
                                      int held_out_transitions, std::uint64_t seed);

}  // namespace safetune::aircraft
