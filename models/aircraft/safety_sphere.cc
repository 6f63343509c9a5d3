#include "models/aircraft/safety_sphere.h"

#include <cmath>
#include <sstream>

namespace safetune::aircraft {

namespace {
constexpr double kR2D = 180.0 / M_PI;
}

bool SafetySphereOptions::IsValid(std::string* why) const {
  struct F {
    const char* name;
    double v;
  };
  for (const F& f : {F{"phi_deg", phi_deg}, F{"theta_deg", theta_deg}, F{"alpha_deg", alpha_deg},
                     F{"beta_deg", beta_deg}, F{"p_deg_s", p_deg_s}, F{"q_deg_s", q_deg_s},
                     F{"r_deg_s", r_deg_s}, F{"speed_fraction", speed_fraction},
                     F{"altitude_ft", altitude_ft}, F{"alpha_max_deg", alpha_max_deg}}) {
    if (!(std::isfinite(f.v) && f.v > 0.0)) {
      std::ostringstream os;
      os << f.name << " must be a positive number, got " << f.v;
      *why = os.str();
      return false;
    }
  }
  return true;
}

SafetyCentre SafetyCentre::FromTrim(const TrimResult& trim) {
  SafetyCentre c;
  c.theta_deg = trim.theta_deg;
  c.alpha_deg = trim.alpha_deg;
  c.tas_fps = trim.tas_fps;
  c.altitude_ft = trim.state[GtmIndex::kAltitude];
  return c;
}

SafetySphere::SafetySphere(const SafetyCentre& centre, const Options& options)
    : centre_(centre), options_(options) {}

SafetyEvaluation SafetySphere::Evaluate(const GtmState& x) const {
  SafetyEvaluation e;
  const AirData a = ComputeAirData(x);
  const Eigen::Vector3d euler = EulerFromQuaternion(x.segment<4>(GtmIndex::kQ0));
  const double alpha_deg = a.alpha_rad * kR2D;
  e.normalized << euler[0] * kR2D / options_.phi_deg,
      (euler[1] * kR2D - centre_.theta_deg) / options_.theta_deg,
      (alpha_deg - centre_.alpha_deg) / options_.alpha_deg, a.beta_rad * kR2D / options_.beta_deg,
      x[GtmIndex::kP] * kR2D / options_.p_deg_s, x[GtmIndex::kQ] * kR2D / options_.q_deg_s,
      x[GtmIndex::kR] * kR2D / options_.r_deg_s,
      (a.tas_fps - centre_.tas_fps) / (options_.speed_fraction * centre_.tas_fps),
      (x[GtmIndex::kAltitude] - centre_.altitude_ft) / options_.altitude_ft;
  e.distance = e.normalized.norm();
  e.alpha_ok = alpha_deg < options_.alpha_max_deg;
  e.inside = e.distance <= 1.0 && e.alpha_ok;
  return e;
}

}  // namespace safetune::aircraft
