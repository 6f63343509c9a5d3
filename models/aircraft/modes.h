// Numerical linearisation of the GTM about a trim and extraction of the classical modes.
//
// The linear model is taken on the nine non-navigation states x9 = [u v w p q r phi theta psi]
// (ft/s, rad/s, rad) with Euler-angle kinematics, the controls held at their trim deflections
// and the altitude fixed, by central differences (aircraft-gtm.md section 6). Inputs of B9 are
// the actual surface deflections [elevator, aileron, rudder] in deg and the throttle in %.
//
// Modes come from the eigenvalues of A9 without the heading row and column (psi is a pure
// integrator and adds an exact zero root). Each eigenvector is split into a longitudinal part
// (u, w, q, theta) and a lateral part (v, p, r, phi) with velocities scaled by 1/V and rates by
// 1/|lambda|; the larger part names the mode. Longitudinal complex pairs: the faster is the short
// period, the slower the phugoid. Lateral: the complex pair is the Dutch roll, the real root of
// largest magnitude the roll mode, the real root of smallest magnitude the spiral. A mode that
// does not appear (e.g. the Dutch roll of a tail-less aircraft splits into real roots) is marked
// absent and its roots stay in `other_real`.
//
//   TrimResult t = TrimLevelFlight(aircraft, TrimOptions{});
//   LinearModel lin = Linearize(aircraft, t);
//   ModeSet m = ExtractModes(lin);
//   m.short_period.freq_hz;   // 1.14 Hz at 80 KEAS
#pragma once

#include <complex>
#include <vector>

#include <Eigen/Core>

#include "models/aircraft/trim.h"

namespace safetune::aircraft {

using State9 = Eigen::Matrix<double, 9, 1>;

struct LinearModel {
  Eigen::Matrix<double, 9, 9> a = Eigen::Matrix<double, 9, 9>::Zero();
  Eigen::Matrix<double, 9, 4> b = Eigen::Matrix<double, 9, 4>::Zero();
  State9 x0 = State9::Zero();  // trim point
  double tas_fps = 0.0;
};

// Precondition: trim.summary.status is kConverged or kControlLimitExceeded.
LinearModel Linearize(const GtmAircraft& aircraft, const TrimResult& trim);

// d/dt x9 at (x9, surfaces, throttle) with the trim's altitude: the function Linearize()
// differentiates. `inputs` = [elevator_deg, aileron_deg, rudder_deg, throttle_pct].
State9 EulerStateDerivative(const GtmAircraft& aircraft, const State9& x9,
                            const Eigen::Vector4d& inputs, double altitude_ft);

struct OscillatoryMode {
  bool present = false;
  std::complex<double> eigenvalue;  // the root with positive imaginary part
  double freq_hz = 0.0;             // natural frequency |lambda| / 2 pi
  double damping = 0.0;             // -Re(lambda) / |lambda|
};
struct RealMode {
  bool present = false;
  double eigenvalue = 0.0;  // 1/s
};

struct ModeSet {
  OscillatoryMode short_period, phugoid, dutch_roll;
  RealMode roll, spiral;
  std::vector<std::complex<double>> eigenvalues;    // all 8 roots (heading integrator excluded)
  std::vector<double> other_real;                   // real roots not assigned to roll or spiral
  std::vector<std::complex<double>> other_complex;  // complex roots not assigned (upper half)
};

ModeSet ExtractModes(const LinearModel& model);

}  // namespace safetune::aircraft
