#include "models/aircraft/gtm_simulator.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Geometry>
#include <Eigen/LU>

#include "models/aircraft/gtm_data.h"

namespace safetune::aircraft {

namespace {
constexpr double kRadToDeg = 180.0 / M_PI;
}  // namespace

double AirDensity(double altitude_ft) {
  return gtm::kRhoSeaLevel * std::pow(1.0 - 6.8756e-6 * altitude_ft, 4.2559);
}

double KeasToTas(double keas, double altitude_ft) {
  return keas * gtm::kKnotToFps * std::sqrt(gtm::kRhoSeaLevel / AirDensity(altitude_ft));
}

Eigen::Vector4d QuaternionFromEuler(double phi, double theta, double psi) {
  const double cf = std::cos(0.5 * phi), sf = std::sin(0.5 * phi);
  const double ct = std::cos(0.5 * theta), st = std::sin(0.5 * theta);
  const double cp = std::cos(0.5 * psi), sp = std::sin(0.5 * psi);
  return Eigen::Vector4d(cf * ct * cp + sf * st * sp, sf * ct * cp - cf * st * sp,
                         cf * st * cp + sf * ct * sp, cf * ct * sp - sf * st * cp);
}

Eigen::Vector3d EulerFromQuaternion(const Eigen::Vector4d& q) {
  const double q0 = q[0], q1 = q[1], q2 = q[2], q3 = q[3];
  const double phi = std::atan2(2.0 * (q0 * q1 + q2 * q3), 1.0 - 2.0 * (q1 * q1 + q2 * q2));
  const double theta = std::asin(std::clamp(2.0 * (q0 * q2 - q1 * q3), -1.0, 1.0));
  const double psi = std::atan2(2.0 * (q0 * q3 + q1 * q2), 1.0 - 2.0 * (q2 * q2 + q3 * q3));
  return Eigen::Vector3d(phi, theta, psi);
}

AirData ComputeAirData(const GtmState& x) {
  AirData a;
  const double u = x[GtmIndex::kU], v = x[GtmIndex::kV], w = x[GtmIndex::kW];
  a.tas_fps = std::sqrt(u * u + v * v + w * w);
  a.alpha_rad = std::atan2(w, u);
  a.beta_rad = a.tas_fps > 0.0 ? std::asin(std::clamp(v / a.tas_fps, -1.0, 1.0)) : 0.0;
  a.qbar_psf = 0.5 * AirDensity(x[GtmIndex::kAltitude]) * a.tas_fps * a.tas_fps;
  return a;
}

bool GtmAircraftOptions::IsValid(std::string* why) const {
  if (!(beta_limit_deg > 0.0 && beta_limit_deg <= 90.0)) {
    std::ostringstream os;
    os << "beta_limit_deg must be in (0, 90], got " << beta_limit_deg;
    *why = os.str();
    return false;
  }
  return true;
}

GtmAircraft::GtmAircraft(const DamageVector& damage, const Options& options)
    : damage_(damage),
      options_(options),
      mass_(ComputeMassProperties(damage)),
      aero_(damage, options.beta_limit_deg) {
  inertia_ = mass_.InertiaTensor();
  inertia_inv_ = inertia_.inverse();
  ref_arm_ = gtm::AeroReferencePoint() - mass_.cg_ft;
  engine_arm_[0] = gtm::LeftEnginePosition() - mass_.cg_ft;
  engine_arm_[1] = gtm::RightEnginePosition() - mass_.cg_ft;
  thrust_fraction_[0] = damage.thrust_left;
  thrust_fraction_[1] = damage.thrust_right;
  for (int i = 0; i < kNumSurfaces; ++i) {
    const SurfaceFault& f = damage.surfaces[i];
    jammed_[i] = f.jam != JamMode::kNone;
    jam_at_onset_[i] = f.jam == JamMode::kAtOnset;
    jam_deg_[i] = f.jam == JamMode::kAtValue ? f.jam_deg : 0.0;
  }
}

std::array<double, kNumSurfaces> GtmAircraft::SurfaceDeflections(const GtmState& x) const {
  const double de = x[GtmIndex::kElevator], da = x[GtmIndex::kAileron], dr = x[GtmIndex::kRudder];
  std::array<double, kNumSurfaces> s = {-da, da, de, de,
                                        dr};  // aileron L, R, elevator L, R, rudder
  for (int i = 0; i < kNumSurfaces; ++i) {
    if (jammed_[i]) s[i] = jam_deg_[i];
  }
  return s;
}

void GtmAircraft::ResolveOnsetJams(const GtmState& x) {
  const double de = x[GtmIndex::kElevator], da = x[GtmIndex::kAileron], dr = x[GtmIndex::kRudder];
  const double servo[kNumSurfaces] = {-da, da, de, de, dr};
  for (int i = 0; i < kNumSurfaces; ++i) {
    if (jam_at_onset_[i]) {
      jam_deg_[i] = servo[i];
      jam_at_onset_[i] = false;
    }
  }
}

void GtmAircraft::Loads(const GtmState& x, Eigen::Vector3d* force, Eigen::Vector3d* moment) const {
  force->setZero();
  moment->setZero();
  if (options_.aerodynamics) {
    const AirData air = ComputeAirData(x);
    if (air.tas_fps > 1e-6) {
      const std::array<double, kNumSurfaces> s = SurfaceDeflections(x);
      AeroInput in;
      in.alpha_deg = air.alpha_rad * kRadToDeg;
      in.beta_rad = air.beta_rad;
      const double inv2v = 1.0 / (2.0 * air.tas_fps);
      in.p_hat = x[GtmIndex::kP] * gtm::kSpan * inv2v;
      in.q_hat = x[GtmIndex::kQ] * gtm::kChord * inv2v;
      in.r_hat = x[GtmIndex::kR] * gtm::kSpan * inv2v;
      in.aileron_left_deg = s[static_cast<int>(Surface::kAileronLeft)];
      in.aileron_right_deg = s[static_cast<int>(Surface::kAileronRight)];
      in.elevator_left_deg = s[static_cast<int>(Surface::kElevatorLeft)];
      in.elevator_right_deg = s[static_cast<int>(Surface::kElevatorRight)];
      in.rudder_deg = s[static_cast<int>(Surface::kRudder)];
      const AeroCoefficients c = aero_.Evaluate(in);
      const double qs = air.qbar_psf * gtm::kWingArea;
      const Eigen::Vector3d f_aero(qs * c[kCX], qs * c[kCY], qs * c[kCZ]);
      *force += f_aero;
      *moment += Eigen::Vector3d(qs * gtm::kSpan * c[kCl], qs * gtm::kChord * c[kCm],
                                 qs * gtm::kSpan * c[kCn]) +
                 ref_arm_.cross(f_aero);
    }
  }
  if (options_.propulsion) {
    const double lag_out =
        x[GtmIndex::kEngine] -
        (gtm::kEngineLagZeroCoef / gtm::kEngineLagOmega2) * x[GtmIndex::kEngineRate];
    const double per_engine = gtm::ThrustPerEngine(std::clamp(lag_out, 0.0, 100.0));
    for (int e = 0; e < 2; ++e) {
      const double t = thrust_fraction_[e] * per_engine;
      force->x() += t;
      // r x (t, 0, 0) = (0, r_z t, -r_y t)
      moment->y() += engine_arm_[e].z() * t;
      moment->z() -= engine_arm_[e].y() * t;
    }
  }
}

void GtmAircraft::Derivative(const GtmState& x, const GtmControls& u, GtmState* xdot) const {
  using I = GtmIndex;
  Eigen::Vector3d force, moment;
  Loads(x, &force, &moment);

  const double q0 = x[I::kQ0], q1 = x[I::kQ1], q2 = x[I::kQ2], q3 = x[I::kQ3];
  const double uu = x[I::kU], vv = x[I::kV], ww = x[I::kW];
  const double p = x[I::kP], q = x[I::kQ], r = x[I::kR];
  // Body-to-NED direction cosines.
  const double c11 = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, c12 = 2.0 * (q1 * q2 - q0 * q3),
               c13 = 2.0 * (q1 * q3 + q0 * q2);
  const double c21 = 2.0 * (q1 * q2 + q0 * q3), c22 = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3,
               c23 = 2.0 * (q2 * q3 - q0 * q1);
  const double c31 = 2.0 * (q1 * q3 - q0 * q2), c32 = 2.0 * (q2 * q3 + q0 * q1),
               c33 = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3;
  const double g = options_.gravity ? gtm::kGravity : 0.0;
  const double inv_m = 1.0 / mass_.mass_slug;

  (*xdot)[I::kU] = r * vv - q * ww + g * c31 + force.x() * inv_m;
  (*xdot)[I::kV] = p * ww - r * uu + g * c32 + force.y() * inv_m;
  (*xdot)[I::kW] = q * uu - p * vv + g * c33 + force.z() * inv_m;

  const Eigen::Vector3d omega(p, q, r);
  const Eigen::Vector3d h = inertia_ * omega;
  const Eigen::Vector3d omega_dot = inertia_inv_ * (moment - omega.cross(h));
  (*xdot)[I::kP] = omega_dot.x();
  (*xdot)[I::kQ] = omega_dot.y();
  (*xdot)[I::kR] = omega_dot.z();

  (*xdot)[I::kQ0] = 0.5 * (-q1 * p - q2 * q - q3 * r);
  (*xdot)[I::kQ1] = 0.5 * (q0 * p + q2 * r - q3 * q);
  (*xdot)[I::kQ2] = 0.5 * (q0 * q + q3 * p - q1 * r);
  (*xdot)[I::kQ3] = 0.5 * (q0 * r + q1 * q - q2 * p);

  (*xdot)[I::kNorth] = c11 * uu + c12 * vv + c13 * ww;
  (*xdot)[I::kEast] = c21 * uu + c22 * vv + c23 * ww;
  (*xdot)[I::kAltitude] = -(c31 * uu + c32 * vv + c33 * ww);

  // Servos: first order at 5 Hz toward the clipped command, rate limited.
  const double wa = 2.0 * M_PI * gtm::kActuatorBandwidthHz;
  const double rate = gtm::kActuatorRateLimitDegS;
  const double cmd[3] = {std::clamp(u[kElevatorCmd], gtm::kElevatorMinDeg, gtm::kElevatorMaxDeg),
                         std::clamp(u[kAileronCmd], -gtm::kAileronMaxDeg, gtm::kAileronMaxDeg),
                         std::clamp(u[kRudderCmd], -gtm::kRudderMaxDeg, gtm::kRudderMaxDeg)};
  for (int i = 0; i < 3; ++i) {
    (*xdot)[I::kElevator + i] = std::clamp(wa * (cmd[i] - x[I::kElevator + i]), -rate, rate);
  }
  // Engine spool lag on the throttle (%).
  const double thr = std::clamp(u[kThrottleCmd], 0.0, 100.0);
  (*xdot)[I::kEngine] = x[I::kEngineRate];
  (*xdot)[I::kEngineRate] = gtm::kEngineLagOmega2 * (thr - x[I::kEngine]) -
                            gtm::kEngineLagTwoZetaOmega * x[I::kEngineRate];
}

void GtmAircraft::Rk4Step(double h, const GtmControls& u, GtmState* x) const {
  GtmState k1, k2, k3, k4, tmp;
  Derivative(*x, u, &k1);
  tmp = *x + 0.5 * h * k1;
  Derivative(tmp, u, &k2);
  tmp = *x + 0.5 * h * k2;
  Derivative(tmp, u, &k3);
  tmp = *x + h * k3;
  Derivative(tmp, u, &k4);
  *x += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  const double n = std::sqrt(
      (*x)[GtmIndex::kQ0] * (*x)[GtmIndex::kQ0] + (*x)[GtmIndex::kQ1] * (*x)[GtmIndex::kQ1] +
      (*x)[GtmIndex::kQ2] * (*x)[GtmIndex::kQ2] + (*x)[GtmIndex::kQ3] * (*x)[GtmIndex::kQ3]);
  x->segment<4>(GtmIndex::kQ0) /= n;
}

void ReferenceVelocityToNewCg(const MassProperties& before, const MassProperties& after,
                              GtmState* x) {
  const Eigen::Vector3d omega = x->segment<3>(GtmIndex::kP);
  const Eigen::Vector3d dv = omega.cross(after.cg_ft - before.cg_ft);
  x->segment<3>(GtmIndex::kU) += dv;
}

bool GtmSimulationOptions::IsValid(std::string* why) const {
  if (!(substep_s > 0.0 && substep_s <= 0.05)) {
    std::ostringstream os;
    os << "substep_s must be in (0, 0.05], got " << substep_s;
    *why = os.str();
    return false;
  }
  if (substeps_per_step < 1 || substeps_per_step > 10000) {
    *why = "substeps_per_step must be in [1, 10000], got " + std::to_string(substeps_per_step);
    return false;
  }
  return aircraft.IsValid(why);
}

GtmSimulation::GtmSimulation(const Options& options)
    : options_(options), aircraft_(DamageVector{}, options.aircraft) {}

void GtmSimulation::Reset(const GtmState& x0, const DamageVector& damage) {
  aircraft_ = GtmAircraft(damage, options_.aircraft);
  aircraft_.ResolveOnsetJams(x0);
  state_ = x0;
  time_s_ = 0.0;
}

void GtmSimulation::ApplyDamage(const DamageVector& damage) {
  const MassProperties before = aircraft_.mass();
  aircraft_ = GtmAircraft(damage, options_.aircraft);
  aircraft_.ResolveOnsetJams(state_);
  ReferenceVelocityToNewCg(before, aircraft_.mass(), &state_);
}

void GtmSimulation::Step(const GtmControls& u) {
  for (int k = 0; k < options_.substeps_per_step; ++k) {
    aircraft_.Rk4Step(options_.substep_s, u, &state_);
  }
  time_s_ += options_.substep_s * options_.substeps_per_step;
}

}  // namespace safetune::aircraft
