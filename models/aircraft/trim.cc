#include "models/aircraft/trim.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <ceres/ceres.h>
#include <Eigen/Geometry>
#include <Eigen/LU>

#include "models/aircraft/gtm_data.h"

namespace safetune::aircraft {

namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

// Parameters: alpha (rad), beta (rad), elevator (deg), aileron (deg), rudder (deg) or phi (rad),
// per-engine thrust (lbf).
struct TrimPoint {
  GtmState state;
  GtmControls controls;
};

TrimPoint BuildTrimPoint(const GtmAircraft& aircraft, const double* x, double tas, double alt,
                         bool bank_free, double fixed_rudder_deg) {
  TrimPoint t;
  const double alpha = x[0], beta = x[1];
  const double phi = bank_free ? x[4] : 0.0;
  const double rudder = bank_free ? fixed_rudder_deg : x[4];
  GtmState& s = t.state;
  s.setZero();
  const double u = tas * std::cos(alpha) * std::cos(beta);
  const double v = tas * std::sin(beta);
  const double w = tas * std::sin(alpha) * std::cos(beta);
  s[GtmIndex::kU] = u;
  s[GtmIndex::kV] = v;
  s[GtmIndex::kW] = w;
  // Level flight: hdot = u sin(theta) - (v sin(phi) + w cos(phi)) cos(theta) = 0.
  const double theta = std::atan2(v * std::sin(phi) + w * std::cos(phi), u);
  s.segment<4>(GtmIndex::kQ0) = QuaternionFromEuler(phi, theta, 0.0);
  s[GtmIndex::kAltitude] = alt;
  s[GtmIndex::kElevator] = x[2];
  s[GtmIndex::kAileron] = x[3];
  s[GtmIndex::kRudder] = rudder;
  const double throttle = gtm::ThrottleForThrust(x[5]);
  s[GtmIndex::kEngine] = throttle;
  t.controls << x[2], x[3], rudder, throttle;
  (void)aircraft;
  return t;
}

struct TrimCost {
  const GtmAircraft* aircraft;
  double tas, alt, fixed_rudder_deg;
  bool bank_free;
  // Thrust outside the table is extrapolated linearly so that the solver sees a smooth problem;
  // the result is then flagged as outside the throttle range.
  bool operator()(const double* x, double* residual) const {
    TrimPoint t = BuildTrimPoint(*aircraft, x, tas, alt, bank_free, fixed_rudder_deg);
    GtmState xdot;
    aircraft->Derivative(t.state, t.controls, &xdot);
    const double table_thrust = gtm::ThrustPerEngine(t.controls[kThrottleCmd]);
    // Correct for the part of x[5] the table cannot produce (outside [0, 100] %).
    const double excess = x[5] - table_thrust;
    const double fl = aircraft->damage().thrust_left, fr = aircraft->damage().thrust_right;
    const MassProperties& m = aircraft->mass();
    for (int i = 0; i < 6; ++i) residual[i] = xdot[i];
    if (excess != 0.0) {
      const Eigen::Vector3d arm_l = gtm::LeftEnginePosition() - m.cg_ft;
      const Eigen::Vector3d arm_r = gtm::RightEnginePosition() - m.cg_ft;
      const double tl = fl * excess, tr = fr * excess;
      const Eigen::Vector3d moment(0.0, arm_l.z() * tl + arm_r.z() * tr,
                                   -arm_l.y() * tl - arm_r.y() * tr);
      const Eigen::Vector3d omega_dot = aircraft->inertia().inverse() * moment;
      residual[0] += (tl + tr) / m.mass_slug;
      for (int k = 0; k < 3; ++k) residual[3 + k] += omega_dot[k];
    }
    return true;
  }
};

}  // namespace

bool TrimOptions::IsValid(std::string* why) const {
  std::ostringstream os;
  if (!(keas >= 30.0 && keas <= 200.0)) {
    os << "keas must be in [30, 200], got " << keas;
  } else if (!(altitude_ft >= 0.0 && altitude_ft <= 30000.0)) {
    os << "altitude_ft must be in [0, 30000], got " << altitude_ft;
  } else if (!(std::abs(fixed_rudder_deg) <= gtm::kRudderMaxDeg)) {
    os << "fixed_rudder_deg must be within +-30, got " << fixed_rudder_deg;
  } else if (max_iterations < 1 || max_iterations > 10000) {
    os << "max_iterations must be in [1, 10000], got " << max_iterations;
  } else if (!(residual_tolerance > 0.0 && residual_tolerance < 1.0)) {
    os << "residual_tolerance must be in (0, 1), got " << residual_tolerance;
  } else {
    return true;
  }
  *why = os.str();
  return false;
}

std::string ToString(TrimSummary::Status s) {
  switch (s) {
    case TrimSummary::Status::kConverged: return "converged";
    case TrimSummary::Status::kControlLimitExceeded: return "control_limit_exceeded";
    case TrimSummary::Status::kNoConvergence: return "no_convergence";
    case TrimSummary::Status::kInvalidOptions: return "invalid_options";
  }
  return "unknown";
}

bool FromString(const std::string& s, TrimSummary::Status* status) {
  for (TrimSummary::Status v :
       {TrimSummary::Status::kConverged, TrimSummary::Status::kControlLimitExceeded,
        TrimSummary::Status::kNoConvergence, TrimSummary::Status::kInvalidOptions}) {
    if (ToString(v) == s) {
      *status = v;
      return true;
    }
  }
  return false;
}

std::string TrimSummary::BriefReport() const {
  std::ostringstream os;
  os << "trim: " << ToString(status) << ", max residual " << residual_max << ", " << iterations
     << " iterations" << (message.empty() ? "" : ": " + message);
  return os.str();
}

TrimResult TrimLevelFlight(const GtmAircraft& aircraft, const TrimOptions& options) {
  TrimResult out;
  std::string why;
  if (!options.IsValid(&why)) {
    out.summary.status = TrimSummary::Status::kInvalidOptions;
    out.summary.message = why;
    return out;
  }
  const bool rudder_dead = aircraft.IsJammed(Surface::kRudder) ||
                           aircraft.surface_gains()[static_cast<int>(Surface::kRudder)] == 0.0;
  const bool bank_free = options.bank_free || rudder_dead;
  double fixed_rudder = options.fixed_rudder_deg;
  if (aircraft.IsJammed(Surface::kRudder)) {
    GtmState probe = GtmState::Zero();
    fixed_rudder = aircraft.SurfaceDeflections(probe)[static_cast<int>(Surface::kRudder)];
  }
  const double tas = KeasToTas(options.keas, options.altitude_ft);
  const double keas_ratio = 80.0 / options.keas;
  // Starting point: lift coefficient ~ W / (qbar S) with CL_alpha ~ 4.9 per rad.
  double x[6] = {
      std::clamp(0.083 * keas_ratio * keas_ratio - 0.005, -0.05, 0.3), 0.0, 1.0, 0.0, 0.0, 4.0};

  TrimCost* functor = new TrimCost{&aircraft, tas, options.altitude_ft, fixed_rudder, bank_free};
  ceres::Problem problem;
  problem.AddResidualBlock(
      new ceres::NumericDiffCostFunction<TrimCost, ceres::CENTRAL, 6, 6>(functor), nullptr, x);
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = options.max_iterations;
  so.function_tolerance = 1e-30;
  so.gradient_tolerance = 1e-30;
  so.parameter_tolerance = 1e-16;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  so.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);

  double residual[6];
  (*functor)(x, residual);
  double rmax = 0.0;
  for (double r : residual) rmax = std::max(rmax, std::abs(r));
  out.summary.residual_max = rmax;
  out.summary.iterations = static_cast<int>(summary.iterations.size());

  const TrimPoint t =
      BuildTrimPoint(aircraft, x, tas, options.altitude_ft, bank_free, fixed_rudder);
  out.state = t.state;
  out.controls = t.controls;
  out.tas_fps = tas;
  out.alpha_deg = x[0] * kRadToDeg;
  out.beta_deg = x[1] * kRadToDeg;
  const Eigen::Vector3d euler = EulerFromQuaternion(t.state.segment<4>(GtmIndex::kQ0));
  out.phi_deg = euler[0] * kRadToDeg;
  out.theta_deg = euler[1] * kRadToDeg;
  const std::array<double, kNumSurfaces> s = aircraft.SurfaceDeflections(t.state);
  out.elevator_deg = x[2];
  out.aileron_deg = x[3];
  out.rudder_deg = s[static_cast<int>(Surface::kRudder)];
  out.bank_free = bank_free;
  const double per_engine = x[5];
  out.throttle_pct = gtm::ThrottleForThrust(per_engine);
  out.thrust_command_lbf = 2.0 * per_engine;
  out.thrust_lbf = (aircraft.damage().thrust_left + aircraft.damage().thrust_right) * per_engine;

  if (!std::isfinite(rmax) || rmax > options.residual_tolerance) {
    out.summary.status = TrimSummary::Status::kNoConvergence;
    std::ostringstream os;
    os << "no level-flight trim found at " << options.keas << " KEAS, " << options.altitude_ft
       << " ft (max |acceleration| " << rmax << "; ceres: " << summary.message << ")";
    out.summary.message = os.str();
    return out;
  }
  std::ostringstream limits;
  if (x[2] < gtm::kElevatorMinDeg || x[2] > gtm::kElevatorMaxDeg)
    limits << "elevator " << x[2] << " deg outside [-30, 20]; ";
  if (std::abs(x[3]) > gtm::kAileronMaxDeg) limits << "aileron " << x[3] << " deg outside +-20; ";
  if (!bank_free && std::abs(x[4]) > gtm::kRudderMaxDeg)
    limits << "rudder " << x[4] << " deg outside +-30; ";
  if (per_engine < gtm::kThrustLbf[0] || per_engine > gtm::kThrustLbf[gtm::kNumThrust - 1])
    limits << "thrust " << per_engine << " lbf per engine outside the throttle range; ";
  if (!limits.str().empty()) {
    out.summary.status = TrimSummary::Status::kControlLimitExceeded;
    out.summary.message = limits.str();
    out.summary.message.resize(out.summary.message.size() - 2);
    return out;
  }
  out.summary.status = TrimSummary::Status::kConverged;
  return out;
}

}  // namespace safetune::aircraft
