#include "models/aircraft/modes.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Eigenvalues>

namespace safetune::aircraft {

namespace {
constexpr double kImagTol = 1e-7;
}

State9 EulerStateDerivative(const GtmAircraft& aircraft, const State9& x9,
                            const Eigen::Vector4d& inputs, double altitude_ft) {
  GtmState s = GtmState::Zero();
  s.segment<6>(GtmIndex::kU) = x9.head<6>();
  const double phi = x9[6], theta = x9[7], psi = x9[8];
  s.segment<4>(GtmIndex::kQ0) = QuaternionFromEuler(phi, theta, psi);
  s[GtmIndex::kAltitude] = altitude_ft;
  s[GtmIndex::kElevator] = inputs[0];
  s[GtmIndex::kAileron] = inputs[1];
  s[GtmIndex::kRudder] = inputs[2];
  s[GtmIndex::kEngine] = inputs[3];
  GtmControls u;
  u << inputs[0], inputs[1], inputs[2], inputs[3];
  GtmState sdot;
  aircraft.Derivative(s, u, &sdot);
  State9 out;
  out.head<6>() = sdot.segment<6>(GtmIndex::kU);
  const double p = x9[3], q = x9[4], r = x9[5];
  const double sf = std::sin(phi), cf = std::cos(phi), tt = std::tan(theta), ct = std::cos(theta);
  out[6] = p + (q * sf + r * cf) * tt;
  out[7] = q * cf - r * sf;
  out[8] = (q * sf + r * cf) / ct;
  return out;
}

LinearModel Linearize(const GtmAircraft& aircraft, const TrimResult& trim) {
  LinearModel lin;
  const GtmState& s = trim.state;
  lin.tas_fps = trim.tas_fps;
  lin.x0.head<6>() = s.segment<6>(GtmIndex::kU);
  const Eigen::Vector3d euler = EulerFromQuaternion(s.segment<4>(GtmIndex::kQ0));
  lin.x0.tail<3>() = euler;
  const Eigen::Vector4d u0(s[GtmIndex::kElevator], s[GtmIndex::kAileron], s[GtmIndex::kRudder],
                           s[GtmIndex::kEngine]);
  const double alt = s[GtmIndex::kAltitude];
  // Steps: 1e-4 of the speed for velocities, 1e-5 rad(/s) for rates and angles.
  const double hv = 1e-4 * std::max(trim.tas_fps, 1.0);
  for (int j = 0; j < 9; ++j) {
    const double h = j < 3 ? hv : 1e-5;
    State9 xp = lin.x0, xm = lin.x0;
    xp[j] += h;
    xm[j] -= h;
    lin.a.col(j) = (EulerStateDerivative(aircraft, xp, u0, alt) -
                    EulerStateDerivative(aircraft, xm, u0, alt)) /
                   (2.0 * h);
  }
  for (int j = 0; j < 4; ++j) {
    const double h = 1e-4;
    Eigen::Vector4d up = u0, um = u0;
    up[j] += h;
    um[j] -= h;
    lin.b.col(j) = (EulerStateDerivative(aircraft, lin.x0, up, alt) -
                    EulerStateDerivative(aircraft, lin.x0, um, alt)) /
                   (2.0 * h);
  }
  return lin;
}

ModeSet ExtractModes(const LinearModel& model) {
  // Drop psi (index 8): rows/cols 0..7.
  const Eigen::Matrix<double, 8, 8> a8 = model.a.topLeftCorner<8, 8>();
  Eigen::EigenSolver<Eigen::Matrix<double, 8, 8>> es(a8, true);
  const Eigen::Matrix<std::complex<double>, 8, 1> lambda = es.eigenvalues();
  const Eigen::Matrix<std::complex<double>, 8, 8> vec = es.eigenvectors();
  const double v_ref = std::max(model.tas_fps, 1.0);

  struct Root {
    std::complex<double> l;
    bool longitudinal;
  };
  std::vector<Root> complex_lon, complex_lat, real_lon, real_lat;
  ModeSet out;
  for (int k = 0; k < 8; ++k) {
    const std::complex<double> l = lambda[k];
    out.eigenvalues.push_back(l);
    if (l.imag() < -kImagTol) continue;  // keep one root of each pair
    const double mag = std::max(std::abs(l), 1e-3);
    // Scaled participation: [u v w] / V, [p q r] / |lambda|, [phi theta] as is.
    const double scale[8] = {1.0 / v_ref, 1.0 / v_ref, 1.0 / v_ref, 1.0 / mag,
                             1.0 / mag,   1.0 / mag,   1.0,         1.0};
    double lon = 0.0, lat = 0.0;
    for (int i = 0; i < 8; ++i) {
      const double e = std::norm(vec(i, k)) * scale[i] * scale[i];
      if (i == 0 || i == 2 || i == 4 || i == 7) lon += e;
      else lat += e;
    }
    const Root r{l, lon >= lat};
    const bool is_complex = l.imag() > kImagTol;
    if (is_complex) (r.longitudinal ? complex_lon : complex_lat).push_back(r);
    else (r.longitudinal ? real_lon : real_lat).push_back(r);
  }
  auto by_mag = [](const Root& a, const Root& b) { return std::abs(a.l) < std::abs(b.l); };
  std::sort(complex_lon.begin(), complex_lon.end(), by_mag);
  std::sort(complex_lat.begin(), complex_lat.end(), by_mag);
  std::sort(real_lat.begin(), real_lat.end(), by_mag);
  auto fill = [](const Root& r, OscillatoryMode* m) {
    m->present = true;
    m->eigenvalue = r.l;
    const double wn = std::abs(r.l);
    m->freq_hz = wn / (2.0 * M_PI);
    m->damping = -r.l.real() / wn;
  };
  if (complex_lon.size() >= 2) {
    fill(complex_lon.back(), &out.short_period);
    fill(complex_lon.front(), &out.phugoid);
    for (std::size_t i = 1; i + 1 < complex_lon.size(); ++i) out.other_complex.push_back(complex_lon[i].l);
  } else if (complex_lon.size() == 1) {
    // One longitudinal pair: the phugoid is slow (well under 1 rad/s), the short period is not.
    fill(complex_lon[0], std::abs(complex_lon[0].l) < 1.0 ? &out.phugoid : &out.short_period);
  }
  if (!complex_lat.empty()) {
    fill(complex_lat.back(), &out.dutch_roll);
    for (std::size_t i = 0; i + 1 < complex_lat.size(); ++i) out.other_complex.push_back(complex_lat[i].l);
  }
  if (real_lat.size() >= 2) {
    out.spiral = RealMode{true, real_lat.front().l.real()};
    out.roll = RealMode{true, real_lat.back().l.real()};
    for (std::size_t i = 1; i + 1 < real_lat.size(); ++i) out.other_real.push_back(real_lat[i].l.real());
  } else if (real_lat.size() == 1) {
    const double l = real_lat[0].l.real();
    (std::abs(l) > 1.0 ? out.roll : out.spiral) = RealMode{true, l};
  }
  for (const Root& r : real_lon) out.other_real.push_back(r.l.real());
  return out;
}

}  // namespace safetune::aircraft
