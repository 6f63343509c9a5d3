// Matrices of the paper precursor's linear 747 (mschrum17/ActiveLearningRobotFailure,
// genTestingData.m and the ALFlight3 MATLAB Function block), as listed in aircraft-gtm.md §9.
#include "models/aircraft/linear_747.h"

#include <cmath>
#include <sstream>

namespace safetune::aircraft {

namespace {

// 1-based (row, col) setters keep the listing identical to the spec's.
struct Setter {
  Matrix747A* a;
  void operator()(int r, int c, double v) const { (*a)(r - 1, c - 1) = v; }
};

Matrix747A NominalA() {
  Matrix747A a = Matrix747A::Zero();
  Setter s{&a};
  s(1, 1, -0.02204);
  s(1, 2, 0.001422);
  s(1, 4, -32.17);
  s(2, 1, -0.05759);
  s(2, 2, -0.3943);
  s(2, 3, 871);
  s(3, 1, -9.5e-05);
  s(3, 2, -0.001793);
  s(3, 3, -0.5468);
  s(4, 3, 1);
  s(5, 5, -0.06399);
  s(5, 7, -1);
  s(5, 8, 0.03691);
  s(6, 5, -2.111);
  s(6, 6, -0.5048);
  s(6, 7, 0.193);
  s(7, 5, 0.7732);
  s(7, 6, 0.01087);
  s(7, 7, -0.1794);
  s(8, 6, 1);
  s(9, 7, 1);
  s(10, 1, 1);
  s(11, 2, 1);
  return a;
}

Matrix747B NominalB() {
  Matrix747B b = Matrix747B::Zero();
  b(0, 1) = 1.91e-05;   // thrust -> u
  b(1, 0) = -18.58;     // elevator -> w
  b(2, 0) = -1.2;       // elevator -> q
  b(4, 3) = 0.00839;    // rudder -> beta
  b(5, 2) = 0.1848;     // aileron -> p
  b(5, 3) = 0.1056;     // rudder -> p
  b(6, 2) = -0.008699;  // aileron -> r
  b(6, 3) = -0.4591;    // rudder -> r
  return b;
}

// "Afault1_2" before the Simulink block's factor 0.25 (full precision of genTestingData.m).
Matrix747A WingFaultA() {
  Matrix747A a = Matrix747A::Zero();
  Setter s{&a};
  s(1, 1, -0.0777422601610909);
  s(1, 2, 0.364315718281914);
  s(1, 4, -49.5311012194985);
  s(2, 2, -2.11693319505418);
  s(2, 3, -8.082029025490);
  s(3, 1, 0.00516641602336364);
  s(3, 2, -3.5543885272319);
  s(3, 3, -2.926680000000);
  s(3, 4, -2.37481704217243);
  s(4, 3, 1);
  s(5, 5, -1.73568157299046);
  s(5, 6, -0.00695689900121296);
  s(5, 7, -246.715568807515);
  s(5, 8, 49.5311012194985);
  s(6, 3, 32.90144280000);
  s(6, 4, 31.3713331270978);
  s(6, 5, -0.0210854784922154);
  s(6, 6, -0.00633571574984461);
  s(6, 7, 0.00174212652554297);
  s(7, 4, 13.2100000000000);
  s(7, 5, 0.0233794202315124);
  s(7, 6, -4.26083552968259e-05);
  s(7, 7, -0.00576851579403181);
  s(8, 6, 1);
  s(8, 7, 0.0479459770467924);
  s(9, 7, 1);
  s(10, 1, 1);
  s(11, 2, 1);
  return a;
}

Matrix747B WingFaultB() {
  Matrix747B b = Matrix747B::Zero();
  b(1, 0) = -0.11693319505418;
  b(2, 0) = -1.863280824027;
  b(4, 3) = -0.00412083182815909;
  b(5, 2) = 0.00602442242634726;
  b(5, 3) = 0.00602442242634726;
  b(6, 3) = -0.0221156677865658;
  return b;
}

}  // namespace

Matrix747A Linear747A(Linear747Damage damage) {
  switch (damage) {
    case Linear747Damage::kNone:
    case Linear747Damage::kAileron: return NominalA();
    case Linear747Damage::kVerticalStabilizer: {
      Matrix747A a = NominalA();
      a.row(4).setZero();
      a.row(5).setZero();
      a.row(6).setZero();
      a(4, 5) = -0.001108;
      a(4, 6) = -1;
      a(4, 7) = 0.03691;
      a(5, 4) = -1.235;
      a(5, 5) = -0.4818;
      a(5, 6) = 0.08911;
      a(6, 5) = -0.05193;
      return a;
    }
    case Linear747Damage::kWing: return 0.25 * WingFaultA();
  }
  return NominalA();
}

Matrix747B Linear747B(Linear747Damage damage) {
  switch (damage) {
    case Linear747Damage::kNone: return NominalB();
    case Linear747Damage::kAileron: {
      Matrix747B b = NominalB();
      b(5, 2) = 0.0;
      b(6, 2) = 0.0;
      return b;
    }
    case Linear747Damage::kVerticalStabilizer: {
      Matrix747B b = NominalB();
      b.col(3).setZero();
      b(5, 2) = 0.1879;
      b(6, 2) = 0.0;
      return b;
    }
    case Linear747Damage::kWing: return 0.25 * WingFaultB();
  }
  return NominalB();
}

bool Linear747PlantOptions::IsValid(std::string* why) const {
  std::ostringstream os;
  if (!(step_s > 0.0 && step_s <= 1.0)) {
    os << "step_s must be in (0, 1], got " << step_s;
  } else if (!(std::isfinite(damage_onset_s) && damage_onset_s >= 0.0)) {
    os << "damage_onset_s must be >= 0, got " << damage_onset_s;
  } else if (!initial_state.allFinite()) {
    os << "initial_state must be finite";
  } else {
    return true;
  }
  *why = os.str();
  return false;
}

std::unique_ptr<Linear747Plant> Linear747Plant::Create(const Options& options, std::string* why) {
  if (!options.IsValid(why)) return nullptr;
  return std::unique_ptr<Linear747Plant>(new Linear747Plant(options));
}

Linear747Plant::Linear747Plant(const Options& options)
    : options_(options),
      a_nominal_(Linear747A(Linear747Damage::kNone)),
      a_damaged_(a_nominal_),
      b_nominal_(Linear747B(Linear747Damage::kNone)),
      b_damaged_(b_nominal_),
      x_(options.initial_state) {}

const std::vector<std::string>& Linear747Plant::observation_names() const {
  static const std::vector<std::string> kNames = {"fvel",     "vvel",      "pitch_rate", "pitch",
                                                  "sideslip", "roll_rate", "yaw_rate",   "roll",
                                                  "yaw",      "x",         "z"};
  return kNames;
}

const std::vector<std::string>& Linear747Plant::control_names() const {
  static const std::vector<std::string> kNames = {"elevator", "thrust", "aileron", "rudder"};
  return kNames;
}

Eigen::VectorXd Linear747Plant::control_lower() const {
  Eigen::VectorXd v(4);
  v << -35.0, 0.0, -35.0, -35.0;
  return v;
}

Eigen::VectorXd Linear747Plant::control_upper() const {
  Eigen::VectorXd v(4);
  v << 35.0, 8e6, 35.0, 35.0;
  return v;
}

Eigen::VectorXd Linear747Plant::hold_controls() const { return Eigen::VectorXd::Zero(4); }

PlantStatus Linear747Plant::Reset(const PlantDamage& damage) {
  const Linear747Damage* d = std::get_if<Linear747Damage>(&damage);
  if (d == nullptr) {
    return {PlantStatus::Code::kInvalidArgument, "the linear 747 plant takes a Linear747Damage"};
  }
  damage_ = *d;
  a_damaged_ = Linear747A(damage_);
  b_damaged_ = Linear747B(damage_);
  x_ = options_.initial_state;
  steps_ = 0;
  return {};
}

PlantStatus Linear747Plant::Step(const Eigen::Ref<const Eigen::VectorXd>& controls) {
  if (controls.size() != 4) {
    return {PlantStatus::Code::kInvalidArgument,
            "expected 4 controls, got " + std::to_string(controls.size())};
  }
  if (!controls.allFinite())
    return {PlantStatus::Code::kInvalidArgument, "controls must be finite"};
  const Eigen::Vector4d u = controls;
  const bool damaged = time_s() >= options_.damage_onset_s - 1e-9;
  const State747 xdot = damaged ? State747(a_damaged_ * x_ + b_damaged_ * u)
                                : State747(a_nominal_ * x_ + b_nominal_ * u);
  x_ += options_.step_s * xdot;
  ++steps_;
  if (!x_.allFinite()) return {PlantStatus::Code::kDiverged, "the state is no longer finite"};
  return {};
}

void Linear747Plant::Observe(Eigen::Ref<Eigen::VectorXd> out) const { out = x_; }

}  // namespace safetune::aircraft
