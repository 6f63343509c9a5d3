// The sphere of safe flight around straight-and-level flight (aircraft-gtm.md section 7).
//
// A state is safe when its normalised deviation from the reference straight-and-level state,
// ||W (x - x_ref)||_2, is at most 1 and alpha stays below the roll-damping collapse (10 deg).
// The half-widths (the diagonal of W^-1) are phi 30 deg, theta - theta0 10 deg, alpha - alpha0
// 5 deg, beta 5 deg, p 60 deg/s, q and r 30 deg/s, 20 % of the reference speed and 100 ft. The
// centre is a straight-and-level *state* (phi = beta = p = q = r = 0 and the trim's theta, alpha,
// speed and altitude), never the nominal controls: a damaged aircraft must find its own trim.
// This is a design choice of the spec, not a literature value.
//
//   SafetySphere sphere(SafetyCentre::FromTrim(nominal_trim), SafetySphere::Options{});
//   SafetyEvaluation e = sphere.Evaluate(sim.state());
//   if (!e.inside) { ... }  // e.distance > 1 or alpha too high
#pragma once

#include <string>

#include <Eigen/Core>

#include "models/aircraft/gtm_simulator.h"
#include "models/aircraft/trim.h"

namespace safetune::aircraft {

struct SafetySphereOptions {
  double phi_deg = 30.0, theta_deg = 10.0, alpha_deg = 5.0, beta_deg = 5.0;
  double p_deg_s = 60.0, q_deg_s = 30.0, r_deg_s = 30.0;
  double speed_fraction = 0.2;  // |dV| / V_ref
  double altitude_ft = 100.0;
  double alpha_max_deg = 10.0;  // hard limit, independent of the sphere

  bool IsValid(std::string* why) const;
};

struct SafetyCentre {
  double theta_deg = 0.0, alpha_deg = 0.0, tas_fps = 0.0, altitude_ft = 0.0;
  static SafetyCentre FromTrim(const TrimResult& trim);
};

struct SafetyEvaluation {
  // Normalised deviations [phi, theta, alpha, beta, p, q, r, V, h], each (x - x_ref) / half-width.
  Eigen::Matrix<double, 9, 1> normalized = Eigen::Matrix<double, 9, 1>::Zero();
  double distance = 0.0;  // Euclidean norm of `normalized`
  bool alpha_ok = true;   // alpha < alpha_max_deg
  bool inside = true;     // distance <= 1 and alpha_ok
};

class SafetySphere {
 public:
  using Options = SafetySphereOptions;
  // Precondition: options.IsValid(), centre.tas_fps > 0.
  SafetySphere(const SafetyCentre& centre, const Options& options = Options{});

  SafetyEvaluation Evaluate(const GtmState& x) const;
  const SafetyCentre& centre() const { return centre_; }
  const Options& options() const { return options_; }

 private:
  SafetyCentre centre_;
  Options options_;
};

}  // namespace safetune::aircraft
