// Steady level-flight trim of the GTM T2, with or without damage, solved with Ceres.
//
// A trim is the state and the controls at which the six body accelerations vanish in straight,
// level flight (flight-path angle 0) at a given equivalent airspeed and altitude. The unknowns
// are alpha, beta, elevator, aileron, per-engine thrust and either the rudder (wings level) or,
// when the rudder has no authority (jammed, or the vertical tail gone), the bank angle with the
// rudder held. Ceres (Levenberg-Marquardt, central-difference Jacobian) drives the residual below
// `residual_tolerance`.
//
//   GtmAircraft aircraft(damage);
//   TrimOptions opt;  opt.keas = 80;  opt.altitude_ft = 800;
//   TrimResult t = TrimLevelFlight(aircraft, opt);
//   if (!t.summary.IsUsable()) { std::cerr << t.summary.BriefReport(); }
//   sim.Reset(t.state);  sim.Step(t.controls);                 // holds trim
//
// The trim is reported even when it needs a control beyond its limit (status
// kControlLimitExceeded, e.g. a 30 % wing tip needs about -21.6 deg of aileron): the numbers say
// how far outside the envelope the damaged aircraft is.
#pragma once

#include <string>

#include "models/aircraft/gtm_simulator.h"

namespace safetune::aircraft {

struct TrimOptions {
  double keas = 80.0;          // equivalent airspeed, kt, in [30, 200]
  double altitude_ft = 800.0;  // in [0, 30000]
  // Rudder position (deg) used when the bank angle is solved for instead of the rudder.
  double fixed_rudder_deg = 0.0;
  // Force the bank-angle formulation even when the rudder has authority.
  bool bank_free = false;
  int max_iterations = 200;
  double residual_tolerance = 1e-10;  // max |acceleration| accepted, ft/s^2 and rad/s^2

  bool IsValid(std::string* why) const;
};

struct TrimSummary {
  enum class Status {
    kConverged = 0,
    kControlLimitExceeded,  // converged, but a surface or the throttle is outside its range
    kNoConvergence,
    kInvalidOptions,
  };
  Status status = Status::kInvalidOptions;
  std::string message;
  double residual_max = 0.0;  // max |acceleration| at the solution
  int iterations = 0;         // informational

  bool IsUsable() const { return status == Status::kConverged; }
  std::string BriefReport() const;
};
std::string ToString(TrimSummary::Status s);
bool FromString(const std::string& s, TrimSummary::Status* status);

struct TrimResult {
  TrimSummary summary;
  GtmState state = GtmState::Zero();           // servos and engine at their steady values
  GtmControls controls = GtmControls::Zero();  // the commands that hold the trim
  double tas_fps = 0.0;
  double alpha_deg = 0.0, beta_deg = 0.0, phi_deg = 0.0, theta_deg = 0.0;
  // Actual surface deflections (deg): elevator, aileron command-equivalent, rudder (for a jammed
  // rudder, its jam angle).
  double elevator_deg = 0.0, aileron_deg = 0.0, rudder_deg = 0.0;
  double throttle_pct = 0.0;
  double thrust_lbf = 0.0;          // total thrust produced (after engine failures)
  double thrust_command_lbf = 0.0;  // total thrust the throttle commands (2 x table)
  bool bank_free = false;           // true when phi was solved for and the rudder held
};

// Precondition: none; invalid options give status kInvalidOptions.
TrimResult TrimLevelFlight(const GtmAircraft& aircraft, const TrimOptions& options);

}  // namespace safetune::aircraft
