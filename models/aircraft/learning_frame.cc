#include "models/aircraft/learning_frame.h"

#include <cassert>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>

namespace safetune::aircraft {

namespace {
constexpr double kR2D = 180.0 / M_PI;
constexpr double kD2R = M_PI / 180.0;

// The 14-entry observation of a simulator state (GtmPlant::Observe's map).
Eigen::VectorXd Observation(const GtmState& x) {
  const AirData a = ComputeAirData(x);
  const Eigen::Vector3d e = EulerFromQuaternion(x.segment<4>(GtmIndex::kQ0));
  Eigen::VectorXd out(14);
  out << a.tas_fps, a.alpha_rad * kR2D, a.beta_rad * kR2D, x[GtmIndex::kP] * kR2D,
      x[GtmIndex::kQ] * kR2D, x[GtmIndex::kR] * kR2D, e[0] * kR2D, e[1] * kR2D, e[2] * kR2D,
      x[GtmIndex::kAltitude], x[GtmIndex::kElevator], x[GtmIndex::kAileron], x[GtmIndex::kRudder],
      x[GtmIndex::kEngine];
  return out;
}

// Observation without ψ.
Eigen::VectorXd WithoutPsi(const Eigen::VectorXd& obs) {
  Eigen::VectorXd s(LearningFrame::kStateSize);
  s << obs.head(8), obs.tail(5);
  return s;
}

}  // namespace

bool LearningFrameOptions::IsValid(std::string* why) const {
  TrimOptions t;
  t.keas = keas;
  t.altitude_ft = altitude_ft;
  if (!t.IsValid(why)) return false;
  if (hold_steps < 1 || hold_steps > 100) {
    *why = "hold_steps must be in [1, 100], got " + std::to_string(hold_steps);
    return false;
  }
  if (!control_half_range.allFinite() || control_half_range.minCoeff() <= 0.0) {
    *why = "control_half_range entries must be finite and > 0";
    return false;
  }
  if (!(l1_scale > 0.0) || !std::isfinite(l1_scale)) {
    *why = "l1_scale must be finite and > 0";
    return false;
  }
  if (!simulation.IsValid(why)) return false;
  return sphere.IsValid(why);
}

std::unique_ptr<LearningFrame> LearningFrame::Create(const LearningFrameOptions& options,
                                                     std::string* why) {
  if (!options.IsValid(why)) return nullptr;
  TrimOptions t;
  t.keas = options.keas;
  t.altitude_ft = options.altitude_ft;
  const TrimResult trim =
      TrimLevelFlight(GtmAircraft(DamageVector{}, options.simulation.aircraft), t);
  if (!trim.summary.IsUsable()) {
    *why = "nominal trim failed: " + trim.summary.BriefReport();
    return nullptr;
  }
  return std::unique_ptr<LearningFrame>(new LearningFrame(options, trim));
}

LearningFrame::LearningFrame(const LearningFrameOptions& options, const TrimResult& trim)
    : options_(options), trim_(trim), nominal_(DamageVector{}, options.simulation.aircraft) {
  trim_state_ = WithoutPsi(Observation(trim_.state));
  trim_state_(6) = 0.0;  // the centre is wings level (φ = 0), as the sphere's
  trim_state_(2) = 0.0;  // and β = 0
  radius_ = Eigen::VectorXd::Constant(kStateSize, std::numeric_limits<double>::infinity());
  const SafetySphereOptions& s = options_.sphere;
  radius_.head(kSphereDims) << s.speed_fraction * trim_.tas_fps, s.alpha_deg, s.beta_deg, s.p_deg_s,
      s.q_deg_s, s.r_deg_s, s.phi_deg, s.theta_deg, s.altitude_ft;
  half_width_ = radius_.head(kSphereDims);
  radius_.head(kSphereDims) *= options_.l1_scale;
}

double LearningFrame::hold_seconds() const {
  return options_.hold_steps * options_.simulation.substep_s *
         options_.simulation.substeps_per_step;
}

Eigen::VectorXd LearningFrame::StateFromObservation(const Eigen::VectorXd& obs) const {
  assert(obs.size() == 14);
  return WithoutPsi(obs) - trim_state_;
}

GtmControls LearningFrame::PhysicalControls(const Eigen::VectorXd& u) const {
  assert(u.size() == kControlSize);
  GtmControls c = trim_.controls + options_.control_half_range.cwiseProduct(u);
  return c;
}

GtmState LearningFrame::SimulatorState(const Eigen::VectorXd& x) const {
  assert(x.size() == kStateSize);
  const Eigen::VectorXd a = x + trim_state_;
  const double v = a(0), alpha = a(1) * kD2R, beta = a(2) * kD2R;
  GtmState s = GtmState::Zero();
  s[GtmIndex::kU] = v * std::cos(alpha) * std::cos(beta);
  s[GtmIndex::kV] = v * std::sin(beta);
  s[GtmIndex::kW] = v * std::sin(alpha) * std::cos(beta);
  s[GtmIndex::kP] = a(3) * kD2R;
  s[GtmIndex::kQ] = a(4) * kD2R;
  s[GtmIndex::kR] = a(5) * kD2R;
  s.segment<4>(GtmIndex::kQ0) = QuaternionFromEuler(a(6) * kD2R, a(7) * kD2R, 0.0);
  s[GtmIndex::kAltitude] = a(8);
  s[GtmIndex::kElevator] = a(9);
  s[GtmIndex::kAileron] = a(10);
  s[GtmIndex::kRudder] = a(11);
  s[GtmIndex::kEngine] = a(12);
  s[GtmIndex::kEngineRate] = 0.0;
  return s;
}

Eigen::VectorXd LearningFrame::StateOf(const GtmState& s) const {
  return WithoutPsi(Observation(s)) - trim_state_;
}

double LearningFrame::L1Distance(const Eigen::VectorXd& x) const {
  return x.head(kSphereDims).cwiseQuotient(radius_.head(kSphereDims)).cwiseAbs().sum();
}

double LearningFrame::L2Distance(const Eigen::VectorXd& x) const {
  return x.head(kSphereDims).cwiseQuotient(half_width_).norm();
}

bool LearningFrame::AlphaOk(const Eigen::VectorXd& x) const {
  return x(1) + trim_state_(1) < options_.sphere.alpha_max_deg;
}

Eigen::VectorXd LearningFrame::Step(const GtmAircraft& aircraft, const Eigen::VectorXd& x,
                                    const Eigen::VectorXd& u) const {
  GtmState s = SimulatorState(x);
  const GtmControls c = PhysicalControls(u);
  const int n = options_.hold_steps * options_.simulation.substeps_per_step;
  for (int k = 0; k < n; ++k) aircraft.Rk4Step(options_.simulation.substep_s, c, &s);
  return StateOf(s);
}

Eigen::VectorXd LearningFrame::NominalNext(const Eigen::VectorXd& x,
                                           const Eigen::VectorXd& u) const {
  return Step(nominal_, x, u);
}

ensemble::NominalStep LearningFrame::Nominal(const Eigen::VectorXd& x,
                                             const Eigen::VectorXd& u) const {
  ensemble::NominalStep n;
  n.value = NominalNext(x, u);
  n.state.resize(kStateSize, kStateSize);
  n.action.resize(kStateSize, kControlSize);
  // Central differences; steps in the state's units (deg, deg/s, ft, ft/s, %) and in scaled u.
  const double hx = 1e-3, hu = 1e-4;
  for (int d = 0; d < kStateSize; ++d) {
    Eigen::VectorXd xp = x, xm = x;
    xp(d) += hx;
    xm(d) -= hx;
    n.state.col(d) = (NominalNext(xp, u) - NominalNext(xm, u)) / (2.0 * hx);
  }
  for (int j = 0; j < kControlSize; ++j) {
    Eigen::VectorXd up = u, um = u;
    up(j) += hu;
    um(j) -= hu;
    n.action.col(j) = (NominalNext(x, up) - NominalNext(x, um)) / (2.0 * hu);
  }
  return n;
}

const char* ToString(DynamicsTarget target) {
  switch (target) {
    case DynamicsTarget::kResidual: return "residual";
    case DynamicsTarget::kDelta: return "delta";
  }
  return "unknown";
}

bool FromString(const std::string& text, DynamicsTarget* target) {
  for (DynamicsTarget t : {DynamicsTarget::kResidual, DynamicsTarget::kDelta}) {
    if (text == ToString(t)) {
      *target = t;
      return true;
    }
  }
  return false;
}

void TransitionLog::Add(const Eigen::VectorXd& x, const Eigen::VectorXd& u,
                        const Eigen::VectorXd& next, const Eigen::VectorXd& nominal) {
  states.push_back(x);
  actions.push_back(u);
  next_states.push_back(next);
  nominal_next.push_back(nominal);
}

ensemble::TransitionData MakeTargets(const TransitionLog& log, DynamicsTarget target) {
  const int n = log.size();
  ensemble::TransitionData data;
  data.inputs.resize(n, LearningFrame::kStateSize + LearningFrame::kControlSize);
  data.outputs.resize(n, LearningFrame::kStateSize);
  for (int i = 0; i < n; ++i) {
    data.inputs.row(i) << log.states[i].transpose(), log.actions[i].transpose();
    const Eigen::VectorXd& base =
        target == DynamicsTarget::kResidual ? log.nominal_next[i] : log.states[i];
    data.outputs.row(i) = (log.next_states[i] - base).transpose();
  }
  return data;
}

HeldOutTransitions MakeHeldOutTransitions(const LearningFrame& frame, const DamageVector& damage,
                                          int n, std::uint64_t seed) {
  assert(n >= 2);
  constexpr int kS = LearningFrame::kStateSize, kD = LearningFrame::kSphereDims;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> gauss(0.0, 1.0);
  GtmAircraft damaged(damage, frame.options().simulation.aircraft);
  damaged.ResolveOnsetJams(frame.trim().state);
  HeldOutTransitions set;
  set.states.resize(n, kS);
  set.actions.resize(n, LearningFrame::kControlSize);
  set.next_states.resize(n, kS);
  set.nominal_next.resize(n, kS);
  const Eigen::Vector4d& half = frame.options().control_half_range;
  for (int i = 0; i < n; ++i) {
    // Uniform in the plant's sphere (the L2 ball of the half-widths): a Gaussian direction
    // scaled by U^(1/D).
    Eigen::VectorXd e(kD);
    for (int d = 0; d < kD; ++d) e(d) = gauss(rng);
    e /= e.norm();
    const double scale = std::pow(unit(rng), 1.0 / kD);
    Eigen::VectorXd x = Eigen::VectorXd::Zero(kS);
    for (int d = 0; d < kD; ++d) x(d) = scale * e(d) * frame.radius()(d) / frame.options().l1_scale;
    for (int j = 0; j < 3; ++j) x(kD + j) = (2.0 * unit(rng) - 1.0) * 0.5 * half(j);
    x(12) = (2.0 * unit(rng) - 1.0) * 10.0;
    Eigen::VectorXd u(LearningFrame::kControlSize);
    for (int j = 0; j < u.size(); ++j) u(j) = 2.0 * unit(rng) - 1.0;
    set.states.row(i) = x.transpose();
    set.actions.row(i) = u.transpose();
    set.next_states.row(i) = frame.Step(damaged, x, u).transpose();
    set.nominal_next.row(i) = frame.NominalNext(x, u).transpose();
  }
  const Eigen::MatrixXd delta = set.next_states - set.states;
  const Eigen::RowVectorXd mean = delta.colwise().mean();
  set.delta_variance =
      ((delta.rowwise() - mean).array().square().colwise().sum() / static_cast<double>(n))
          .transpose();
  for (int d = 0; d < kS; ++d) set.delta_variance(d) = std::max(set.delta_variance(d), 1e-12);
  return set;
}

double NormalizedMse(const ensemble::Ensemble& ensemble, DynamicsTarget target,
                     const HeldOutTransitions& set) {
  Eigen::MatrixXd inputs(set.size(), set.states.cols() + set.actions.cols());
  inputs << set.states, set.actions;
  const ensemble::Ensemble::BatchPrediction p = ensemble.PredictBatch(inputs);
  const Eigen::MatrixXd& base = target == DynamicsTarget::kResidual ? set.nominal_next : set.states;
  const Eigen::MatrixXd err = base + p.mean - set.next_states;
  const Eigen::VectorXd mse = (err.array().square().colwise().sum() / set.size()).transpose();
  // The nine flight entries only (docs/decisions/aircraft.md: the servo and engine entries follow
  // known, undamaged actuator models, and the engine's unobserved lag rate makes their flight
  // residual a quantity the held-out set cannot contain).
  return mse.head(LearningFrame::kSphereDims)
      .cwiseQuotient(set.delta_variance.head(LearningFrame::kSphereDims))
      .mean();
}

}  // namespace safetune::aircraft
