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

namespace {

// A mode of one decoupled subsystem, to be located among the coupled roots.
struct Target {
  std::complex<double> l;
  int slot;  // 0 short period, 1 phugoid, 2 Dutch roll, 3 roll, 4 spiral
};

std::vector<std::complex<double>> UpperRoots(const Eigen::Matrix4d& m) {
  Eigen::EigenSolver<Eigen::Matrix4d> es(m, false);
  std::vector<std::complex<double>> out;
  for (int k = 0; k < 4; ++k) {
    if (es.eigenvalues()[k].imag() >= -kImagTol) out.push_back(es.eigenvalues()[k]);
  }
  return out;
}

}  // namespace

ModeSet ExtractModes(const LinearModel& model) {
  // Drop psi (index 8): states u v w p q r phi theta.
  const Eigen::Matrix<double, 8, 8> a8 = model.a.topLeftCorner<8, 8>();
  Eigen::EigenSolver<Eigen::Matrix<double, 8, 8>> es(a8, false);
  ModeSet out;
  std::vector<std::complex<double>> roots;  // upper half plane and real axis
  for (int k = 0; k < 8; ++k) {
    const std::complex<double> l = es.eigenvalues()[k];
    out.eigenvalues.push_back(l);
    if (l.imag() >= -kImagTol)
      roots.push_back(l.imag() > kImagTol ? l : std::complex<double>(l.real(), 0.0));
  }

  // Decoupled subsystems name the modes: longitudinal (u, w, q, theta), lateral (v, p, r, phi).
  const int lon[4] = {0, 2, 4, 7}, lat[4] = {1, 3, 5, 6};
  Eigen::Matrix4d a_lon, a_lat;
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) {
      a_lon(i, j) = a8(lon[i], lon[j]);
      a_lat(i, j) = a8(lat[i], lat[j]);
    }
  }
  auto by_mag = [](const std::complex<double>& a, const std::complex<double>& b) {
    return std::abs(a) < std::abs(b);
  };
  std::vector<Target> targets;
  {
    std::vector<std::complex<double>> r = UpperRoots(a_lon), cx;
    for (const auto& l : r)
      if (l.imag() > kImagTol) cx.push_back(l);
    std::sort(cx.begin(), cx.end(), by_mag);
    if (cx.size() == 2) {
      targets.push_back({cx[1], 0});
      targets.push_back({cx[0], 1});
    } else if (cx.size() == 1) {
      targets.push_back({cx[0], std::abs(cx[0]) < 1.0 ? 1 : 0});
    }
  }
  {
    std::vector<std::complex<double>> r = UpperRoots(a_lat), cx, re;
    for (const auto& l : r) (l.imag() > kImagTol ? cx : re).push_back(l);
    std::sort(cx.begin(), cx.end(), by_mag);
    std::sort(re.begin(), re.end(), by_mag);
    if (!cx.empty()) targets.push_back({cx.back(), 2});
    if (re.size() >= 2) {
      targets.push_back({re.back(), 3});
      targets.push_back({re.front(), 4});
    } else if (re.size() == 1) {
      targets.push_back({re[0], std::abs(re[0]) > 1.0 ? 3 : 4});
    }
  }
  // Greedy nearest assignment of targets to coupled roots.
  struct Pair {
    double d;
    int t, r;
  };
  std::vector<Pair> pairs;
  for (int t = 0; t < static_cast<int>(targets.size()); ++t)
    for (int r = 0; r < static_cast<int>(roots.size()); ++r)
      pairs.push_back({std::abs(targets[t].l - roots[r]), t, r});
  std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.d < b.d; });
  std::vector<bool> t_used(targets.size(), false), r_used(roots.size(), false);
  auto fill = [](const std::complex<double>& l, OscillatoryMode* m) {
    m->present = true;
    m->eigenvalue = l;
    const double wn = std::abs(l);
    m->freq_hz = wn / (2.0 * M_PI);
    m->damping = wn > 0.0 ? -l.real() / wn : 0.0;
  };
  for (const Pair& p : pairs) {
    if (t_used[p.t] || r_used[p.r]) continue;
    const std::complex<double> l = roots[p.r];
    const int slot = targets[p.t].slot;
    // An oscillatory mode needs a complex root, a real mode a real one; otherwise leave both.
    const bool complex_root = l.imag() > kImagTol;
    if ((slot <= 2) != complex_root) continue;
    t_used[p.t] = true;
    r_used[p.r] = true;
    if (slot == 0)
      fill(l, &out.short_period);
    else if (slot == 1)
      fill(l, &out.phugoid);
    else if (slot == 2)
      fill(l, &out.dutch_roll);
    else if (slot == 3)
      out.roll = RealMode{true, l.real()};
    else
      out.spiral = RealMode{true, l.real()};
  }
  for (std::size_t r = 0; r < roots.size(); ++r) {
    if (r_used[r]) continue;
    if (roots[r].imag() > kImagTol)
      out.other_complex.push_back(roots[r]);
    else
      out.other_real.push_back(roots[r].real());
  }
  return out;
}

}  // namespace safetune::aircraft
