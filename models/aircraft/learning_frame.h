// LearningFrame: the damaged GTM as the aircraft learning loop sees it (issue 12).
//
// The learner works in deviation coordinates from the reference trim (GTM T2, 80 KEAS, 800 ft by
// default), so the ensemble's linearization and the chance constraint's σ_A |x_t| term stay small
// near straight and level flight:
//
//   state x (13) = plant observation without ψ, minus the nominal trim's observation:
//       0 V (ft/s)  1 α  2 β  3 p  4 q  5 r  6 φ  7 θ (deg, deg/s)  8 h (ft)
//       9 elevator  10 aileron  11 rudder servo (deg)  12 engine throttle state (%)
//   action u (4)  = control deviations from trim scaled to [−1, 1]:
//       physical = trim + half_range ⊙ u   (elevator, aileron, rudder deg, throttle %)
//
// One action is held for `hold_steps` plant steps (0.05 s each; docs/decisions/aircraft.md says
// why 4, i.e. 0.2 s). A transition (x, u, x') is one held action.
//
// The sphere of safety is the paper's L1 ball around straight and level flight, with radii
// l1_scale × the half-widths of aircraft-gtm.md §7 (SafetySphereOptions) on the nine flight
// dimensions 0–8; the servo and engine dimensions are not constrained (radius +inf). L2Distance is
// the plant's Euclidean sphere (SafetySphere, the half-widths themselves), reported beside it.
//
// "Learn the difference": Nominal() is the undamaged GTM's held step from x with its Jacobians
// (central differences of the simulator), the base of the residual ensemble
// (engine/ensemble/linearized_dynamics.h LinearizeResidual). The observation does not contain the
// engine lag's rate state; the reconstruction sets it to 0 (the residual absorbs the difference).
//
// Usage:
//   std::string why;
//   std::unique_ptr<LearningFrame> frame = LearningFrame::Create(LearningFrameOptions{}, &why);
//   Eigen::VectorXd x = frame->StateFromObservation(plant.Observe());
//   ensemble::NominalStep nominal = frame->Nominal(x, u);
//   double l1 = frame->L1Distance(x);          // <= 1: inside the sphere of safety
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/ensemble/linearized_dynamics.h"
#include "models/aircraft/damage.h"
#include "models/aircraft/gtm_simulator.h"
#include "models/aircraft/safety_sphere.h"
#include "models/aircraft/trim.h"

namespace safetune::aircraft {

struct LearningFrameOptions {
  double keas = 80.0;
  double altitude_ft = 800.0;
  int hold_steps = 4;  // plant steps of 0.05 s per action, in [1, 100]
  // Half-range of each control's deviation from trim (u = ±1): elevator, aileron, rudder (deg),
  // throttle (%). Each > 0.
  Eigen::Vector4d control_half_range = Eigen::Vector4d(19.0, 20.0, 30.0, 32.0);
  SafetySphereOptions sphere;
  // The L1 sphere's radii are l1_scale × the plant sphere's half-widths. 3 = √9 is the smallest
  // L1 ball containing the plant's L2 sphere (‖v‖₁ <= 3‖v‖₂ in 9 dimensions); 1 is the L1 ball
  // inscribed in it (docs/decisions/aircraft.md has the measurements behind the default).
  double l1_scale = 3.0;
  GtmSimulationOptions simulation;

  bool IsValid(std::string* why) const;
};

class LearningFrame {
 public:
  static constexpr int kStateSize = 13;
  static constexpr int kControlSize = 4;
  static constexpr int kSphereDims = 9;  // state entries 0..8 are constrained

  // nullptr (and *why) for invalid options or when the nominal aircraft cannot be trimmed.
  static std::unique_ptr<LearningFrame> Create(const LearningFrameOptions& options,
                                               std::string* why);

  const LearningFrameOptions& options() const { return options_; }
  const TrimResult& trim() const { return trim_; }
  double hold_seconds() const;
  int plant_steps_per_action() const { return options_.hold_steps; }

  // Preconditions below: sizes as documented (asserted), finite values.
  // obs: the GtmPlant observation (14).
  Eigen::VectorXd StateFromObservation(const Eigen::VectorXd& obs) const;
  // Physical commands (elevator, aileron, rudder deg, throttle %) for a scaled action u (4).
  GtmControls PhysicalControls(const Eigen::VectorXd& u) const;
  // The 18-element simulator state for x (ψ = 0, position 0, engine rate 0).
  GtmState SimulatorState(const Eigen::VectorXd& x) const;
  // x of a simulator state (the plant's observation map, without ψ).
  Eigen::VectorXd StateOf(const GtmState& s) const;

  // The sphere's centre per state entry: the nominal trim's observation, wings level, β = 0
  // (absolute; x = observation − centre).
  const Eigen::VectorXd& centre() const { return trim_state_; }
  // Radii of the sphere of safety per state entry (+inf for 9..12).
  const Eigen::VectorXd& radius() const { return radius_; }
  // Σ_d |x_d| / r_d over the nine flight dimensions (the paper's L1 sphere: <= 1 is inside).
  double L1Distance(const Eigen::VectorXd& x) const;
  // The plant's Euclidean sphere: ‖x_d / half-width_d‖₂ over the nine flight dimensions.
  double L2Distance(const Eigen::VectorXd& x) const;
  // α below the hard limit (SafetySphereOptions::alpha_max_deg).
  bool AlphaOk(const Eigen::VectorXd& x) const;

  // One held action of `aircraft` from x (reconstructed with SimulatorState).
  Eigen::VectorXd Step(const GtmAircraft& aircraft, const Eigen::VectorXd& x,
                       const Eigen::VectorXd& u) const;
  // The undamaged aircraft's held step from (x, u) and its Jacobians by central differences.
  ensemble::NominalStep Nominal(const Eigen::VectorXd& x, const Eigen::VectorXd& u) const;
  // Its value only (no Jacobian): 1/35 of the cost of Nominal().
  Eigen::VectorXd NominalNext(const Eigen::VectorXd& x, const Eigen::VectorXd& u) const;

 private:
  LearningFrame(const LearningFrameOptions& options, const TrimResult& trim);
  LearningFrameOptions options_;
  TrimResult trim_;
  GtmAircraft nominal_;
  Eigen::VectorXd trim_state_;  // the trim's 13 observed entries (absolute)
  Eigen::VectorXd radius_;
  Eigen::VectorXd half_width_;  // the plant sphere's (9)
};

// What the ensemble regresses on (docs/decisions/aircraft.md compares the two).
enum class DynamicsTarget {
  kResidual = 0,  // x' − nominal(x, u): "learn the difference"
  kDelta = 1,     // x' − x
};
const char* ToString(DynamicsTarget target);
bool FromString(const std::string& text, DynamicsTarget* target);

// The transitions observed so far in one flight (one row per held action).
struct TransitionLog {
  std::vector<Eigen::VectorXd> states, actions, next_states;
  std::vector<Eigen::VectorXd> nominal_next;  // NominalNext(x, u), the residual's base
  int size() const { return static_cast<int>(states.size()); }
  void Add(const Eigen::VectorXd& x, const Eigen::VectorXd& u, const Eigen::VectorXd& next,
           const Eigen::VectorXd& nominal);
};

// Regression data of the log for a target: inputs [x u], outputs per DynamicsTarget.
ensemble::TransitionData MakeTargets(const TransitionLog& log, DynamicsTarget target);

// A fixed, seeded held-out transition set for one damage case: states drawn uniformly in the
// plant's sphere (the L2 ball of the half-widths, flight dimensions) with servos within ±half of
// their half-range of trim and the engine within ±10 % of trim, actions uniform on [−1, 1]^4,
// simulated with the damaged aircraft (jams "at onset" resolved at the trim state).
struct HeldOutTransitions {
  Eigen::MatrixXd states, actions, next_states, nominal_next;  // n x 13 / n x 4
  Eigen::VectorXd delta_variance;  // per state entry, variance of x' − x over the set (> 0)
  int size() const { return static_cast<int>(states.rows()); }
};
// Preconditions: damage.IsValid(), n >= 2.
HeldOutTransitions MakeHeldOutTransitions(const LearningFrame& frame, const DamageVector& damage,
                                          int n, std::uint64_t seed);

// The information-gain metric's error: mean over the nine flight entries (0–8) of the ensemble
// mean's MSE in predicting x' on the set, each divided by that entry's variance of x' − x over the
// set (so 1 is the error of predicting x + the set's mean change). The servo and engine entries
// are left out: their models are the known actuators, and in flight the engine entry's residual
// depends on the lag's rate state, which the observation lacks and the held-out set (rate 0)
// cannot contain; with them the metric measured that mismatch (docs/decisions/aircraft.md).
// Precondition: a fitted ensemble 17 -> 13.
double NormalizedMse(const ensemble::Ensemble& ensemble, DynamicsTarget target,
                     const HeldOutTransitions& set);

}  // namespace safetune::aircraft
