// The seed-compatible linear Boeing 747 of the paper's precursor (aircraft-gtm.md section 9).
//
// Schrum & Gombolay, "When Your Robot Breaks: Active Learning During Plant Failure" (RA-L 2020),
// public MATLAB code mschrum17/ActiveLearningRobotFailure (`genTestingData.m`, `ALFlight3`). The
// matrices are that code's values: 11 states [u, w, q, theta, beta, p, r, phi, psi, x, z]
// (their units), 4 inputs [elevator, thrust, aileron, rudder], Euler discretisation at
// Ts = 0.05 s: x_{k+1} = x_k + Ts (A x_k + B u_k). Damage switches the matrices at t = 10 s. The
// wing-damage matrices are the code's "Afault1_2"/"Bfault1_2" multiplied by 0.25 as in the
// Simulink block; the older "Afault1" (entries ~1e6) is not used.
//
//   std::unique_ptr<Linear747Plant> p = Linear747Plant::Create(Linear747Plant::Options{}, &why);
//   p->Reset(PlantDamage{Linear747Damage::kAileron});
//   p->Step(u);   // Euler step with the nominal matrices until t = 10 s, damaged after
#pragma once

#include <memory>
#include <string>

#include <Eigen/Core>

#include "models/aircraft/plant.h"

namespace safetune::aircraft {

using Matrix747A = Eigen::Matrix<double, 11, 11>;
using Matrix747B = Eigen::Matrix<double, 11, 4>;
using State747 = Eigen::Matrix<double, 11, 1>;

Matrix747A Linear747A(Linear747Damage damage);
Matrix747B Linear747B(Linear747Damage damage);

struct Linear747PlantOptions {
  double step_s = 0.05;          // Ts of the seed
  double damage_onset_s = 10.0;  // "Damage is set to occur at 10 seconds"
  State747 initial_state = State747::Zero();

  bool IsValid(std::string* why) const;
};

class Linear747Plant final : public Plant {
 public:
  using Options = Linear747PlantOptions;
  static std::unique_ptr<Linear747Plant> Create(const Options& options, std::string* why);

  std::string_view name() const override { return "linear_747"; }
  int observation_size() const override { return 11; }
  int control_size() const override { return 4; }
  const std::vector<std::string>& observation_names() const override;
  const std::vector<std::string>& control_names() const override;
  // The seed MILP's box: surfaces within +-35, thrust within [0, 8e6]. Step() does not clip.
  Eigen::VectorXd control_lower() const override;
  Eigen::VectorXd control_upper() const override;
  Eigen::VectorXd hold_controls() const override;
  double step_seconds() const override { return options_.step_s; }
  PlantStatus Reset(const PlantDamage& damage) override;
  PlantStatus Step(const Eigen::Ref<const Eigen::VectorXd>& controls) override;
  using Plant::Observe;
  void Observe(Eigen::Ref<Eigen::VectorXd> out) const override;
  double time_s() const override { return static_cast<double>(steps_) * options_.step_s; }

  const State747& state() const { return x_; }

 private:
  explicit Linear747Plant(const Options& options);
  Options options_;
  Linear747Damage damage_ = Linear747Damage::kNone;
  Matrix747A a_nominal_, a_damaged_;
  Matrix747B b_nominal_, b_damaged_;
  State747 x_ = State747::Zero();
  long long steps_ = 0;
};

}  // namespace safetune::aircraft
