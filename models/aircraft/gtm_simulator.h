// Flat-earth 6-DOF simulation of the (possibly damaged) GTM T2.
//
// GtmAircraft is one configured airframe: mass properties, full inertia tensor (damage makes
// Ixy, Iyz non-zero), the compact aero model, two engines with the thrust table and spool lag,
// and first-order servos (5 Hz, 300 deg/s, position limits). Its Derivative() is the state
// equation of aircraft-gtm.md section 4 about the current CG: aero moments are transferred from
// the 25 % MAC reference point, engine thrust acts along body x at the engine positions, gravity
// comes from the attitude quaternion, density from the ISA troposphere.
//
// GtmSimulation owns the time, the state and the aircraft, integrates with classical RK4 at a
// fixed substep (0.005 s) and advances one agent step (0.05 s = 10 substeps) per Step() with the
// controls held (zero-order hold). ApplyDamage() swaps the airframe mid-flight: the CG velocity
// is re-referenced to the new CG (v += omega x (r_cg,new - r_cg,old)) and "stuck at onset" jams
// freeze at the current servo positions. Nothing on the stepping path allocates.
//
//   GtmSimulation sim(GtmSimulation::Options{});
//   sim.Reset(trim.state, trim.controls);                  // e.g. from TrimLevelFlight()
//   DamageVector d;  d.wing_tip_fraction = 0.25;
//   sim.ApplyDamage(d);
//   for (int k = 0; k < 10; ++k) sim.Step(trim.controls);  // 0.5 s, controls frozen
//   double p_deg_s = sim.state()[GtmIndex::kP] * 180 / M_PI;
#pragma once

#include <array>
#include <string>

#include <Eigen/Core>

#include "models/aircraft/damage.h"
#include "models/aircraft/gtm_aero.h"

namespace safetune::aircraft {

// Layout of the 18-element state: body velocity of the CG (ft/s), body rates (rad/s), attitude
// quaternion (scalar first, NED -> body), north/east position and altitude (ft, altitude up),
// servo positions (deg: elevator, aileron command-equivalent, rudder) and the two engine lag
// states (throttle %, %/s).
struct GtmIndex {
  static constexpr int kU = 0, kV = 1, kW = 2, kP = 3, kQ = 4, kR = 5;
  static constexpr int kQ0 = 6, kQ1 = 7, kQ2 = 8, kQ3 = 9;
  static constexpr int kNorth = 10, kEast = 11, kAltitude = 12;
  static constexpr int kElevator = 13, kAileron = 14, kRudder = 15;
  static constexpr int kEngine = 16, kEngineRate = 17;
  static constexpr int kSize = 18;
};
using GtmState = Eigen::Matrix<double, GtmIndex::kSize, 1>;
// Commands: elevator (deg, TE down +), aileron (deg, + = right TE down / rolls left), rudder
// (deg, TE left +), throttle (%). Commands beyond the limits are clipped by the servos.
using GtmControls = Eigen::Matrix<double, 4, 1>;
enum ControlIndex { kElevatorCmd = 0, kAileronCmd = 1, kRudderCmd = 2, kThrottleCmd = 3 };

double AirDensity(double altitude_ft);              // slug/ft^3, ISA troposphere
double KeasToTas(double keas, double altitude_ft);  // ft/s, with NASA's 1.689 ft/s per kt
Eigen::Vector4d QuaternionFromEuler(double phi, double theta, double psi);  // rad
Eigen::Vector3d EulerFromQuaternion(const Eigen::Vector4d& q);              // (phi, theta, psi)

// Air data of a state: true airspeed (ft/s), alpha and beta (rad), dynamic pressure (psf).
struct AirData {
  double tas_fps = 0.0, alpha_rad = 0.0, beta_rad = 0.0, qbar_psf = 0.0;
};
AirData ComputeAirData(const GtmState& x);

struct GtmAircraftOptions {
  // Switches for verification runs (torque-free rotation, free fall); all on for flight.
  bool aerodynamics = true;
  bool propulsion = true;
  bool gravity = true;
  double beta_limit_deg = 45.0;  // beta clamp of the aero tables

  bool IsValid(std::string* why) const;
};

class GtmAircraft {
 public:
  using Options = GtmAircraftOptions;

  // Preconditions: damage.IsValid(), options.IsValid(). Jams "at onset" act as jams at 0 deg
  // until ResolveOnsetJams() is called (GtmSimulation does this at onset).
  explicit GtmAircraft(const DamageVector& damage = DamageVector{},
                       const Options& options = Options{});

  // xdot = f(x, u). Does not allocate.
  void Derivative(const GtmState& x, const GtmControls& u, GtmState* xdot) const;
  // Aero plus thrust force (body axes, lbf) and moment about the current CG (ft lbf) at x.
  void Loads(const GtmState& x, Eigen::Vector3d* force_body, Eigen::Vector3d* moment_cg) const;
  // One classical RK4 step of length h seconds, renormalising the quaternion.
  void Rk4Step(double h, const GtmControls& u, GtmState* x) const;

  // Actual surface deflections (deg) for servo positions in x, after jams, indexed by Surface.
  std::array<double, kNumSurfaces> SurfaceDeflections(const GtmState& x) const;
  // Fixes every "stuck at onset" jam at the surface position it has in x.
  void ResolveOnsetJams(const GtmState& x);
  bool IsJammed(Surface s) const { return jammed_[static_cast<int>(s)]; }
  // Effective aerodynamic gain of each surface (0 = no authority).
  const std::array<double, kNumSurfaces>& surface_gains() const { return aero_.surface_gains(); }

  const DamageVector& damage() const { return damage_; }
  const MassProperties& mass() const { return mass_; }
  const Eigen::Matrix3d& inertia() const { return inertia_; }
  const Options& options() const { return options_; }
  const AeroModel& aero() const { return aero_; }

 private:
  DamageVector damage_;
  Options options_;
  MassProperties mass_;
  Eigen::Matrix3d inertia_;
  Eigen::Matrix3d inertia_inv_;
  AeroModel aero_;
  Eigen::Vector3d ref_arm_;        // r_ref - r_cg
  Eigen::Vector3d engine_arm_[2];  // r_eng - r_cg, left then right
  double thrust_fraction_[2];
  std::array<bool, kNumSurfaces> jammed_{};
  std::array<bool, kNumSurfaces> jam_at_onset_{};
  std::array<double, kNumSurfaces> jam_deg_{};
};

// Damage onset: v_new = v_old + omega x (r_cg,new - r_cg,old); omega is continuous.
void ReferenceVelocityToNewCg(const MassProperties& before, const MassProperties& after,
                              GtmState* x);

struct GtmSimulationOptions {
  double substep_s = 0.005;    // RK4 step
  int substeps_per_step = 10;  // agent step = substeps_per_step * substep_s
  GtmAircraftOptions aircraft;

  bool IsValid(std::string* why) const;
};

class GtmSimulation {
 public:
  using Options = GtmSimulationOptions;

  // Precondition: options.IsValid().
  explicit GtmSimulation(const Options& options = Options{});

  // Starts at x0 with the intact aircraft (or `damage` from t = 0 without onset effects) and
  // time 0.
  void Reset(const GtmState& x0, const DamageVector& damage = DamageVector{});
  // Switches to the damaged airframe now. Precondition: damage.IsValid().
  void ApplyDamage(const DamageVector& damage);
  // One agent step with the controls held. Does not allocate.
  void Step(const GtmControls& u);

  const GtmState& state() const { return state_; }
  double time_s() const { return time_s_; }
  double step_s() const { return options_.substep_s * options_.substeps_per_step; }
  const GtmAircraft& aircraft() const { return aircraft_; }

 private:
  Options options_;
  GtmAircraft aircraft_;
  GtmState state_ = GtmState::Zero();
  double time_s_ = 0.0;
};

}  // namespace safetune::aircraft
