// Plant: the aircraft as the learning code sees it.
//
// A plant is reset with a damage case, stepped with held controls for one agent step, and
// observed. Two implementations share the interface:
//  - GtmPlant: the nonlinear GTM T2 (gtm_simulator.h) starting from its nominal level trim at
//    the configured speed and altitude, with the damage switched on at `damage_onset_s`;
//  - Linear747Plant: the seed-compatible linear Boeing 747 of the paper's precursor
//    (linear_747.h), Euler-stepped at 0.05 s, damage switched at t = 10 s.
//
//   std::string why;
//   std::unique_ptr<GtmPlant> plant = GtmPlant::Create(GtmPlant::Options{}, &why);
//   DamageVector d;  d.wing_tip_fraction = 0.2;
//   PlantStatus s = plant->Reset(PlantDamage{d});
//   Eigen::VectorXd u = plant->hold_controls();
//   Eigen::VectorXd y(plant->observation_size());
//   while (s.ok() && plant->time_s() < 5.0) { s = plant->Step(u); plant->Observe(y); }
//
// Controls are in physical units (see control_names()); control_lower()/control_upper() give
// the box the learning code should sample and plan in. Step() never allocates for GtmPlant;
// wrong-sized or non-finite controls are a status, not a crash.
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include <Eigen/Core>

#include "models/aircraft/damage.h"
#include "models/aircraft/gtm_simulator.h"
#include "models/aircraft/safety_sphere.h"
#include "models/aircraft/trim.h"

namespace safetune::aircraft {

// The 747 precursor's three damage types (its README numbering) plus the intact aircraft.
enum class Linear747Damage { kNone = 0, kWing = 1, kVerticalStabilizer = 2, kAileron = 3 };
std::string ToString(Linear747Damage d);
bool FromString(const std::string& s, Linear747Damage* d);

using PlantDamage = std::variant<DamageVector, Linear747Damage>;

struct PlantStatus {
  enum class Code { kOk = 0, kInvalidArgument, kDiverged };
  Code code = Code::kOk;
  std::string message;
  bool ok() const { return code == Code::kOk; }
};
std::string ToString(PlantStatus::Code c);  // "ok", "invalid_argument", "diverged"
bool FromString(const std::string& s, PlantStatus::Code* code);

class Plant {
 public:
  virtual ~Plant() = default;

  virtual std::string_view name() const = 0;
  virtual int observation_size() const = 0;
  virtual int control_size() const = 0;
  virtual const std::vector<std::string>& observation_names() const = 0;
  virtual const std::vector<std::string>& control_names() const = 0;
  virtual Eigen::VectorXd control_lower() const = 0;
  virtual Eigen::VectorXd control_upper() const = 0;
  // Controls that hold the initial (nominal) equilibrium.
  virtual Eigen::VectorXd hold_controls() const = 0;
  virtual double step_seconds() const = 0;

  // Restarts at t = 0 from the initial state with this damage case (effective at the plant's
  // onset time). kInvalidArgument when the damage is of the other plant's kind or invalid.
  virtual PlantStatus Reset(const PlantDamage& damage) = 0;
  // Advances one agent step with the controls held. kInvalidArgument (state unchanged) for a
  // wrong size or non-finite entries; kDiverged once the state is no longer finite.
  virtual PlantStatus Step(const Eigen::Ref<const Eigen::VectorXd>& controls) = 0;
  // Writes the observation; `out` must have observation_size() entries.
  virtual void Observe(Eigen::Ref<Eigen::VectorXd> out) const = 0;
  Eigen::VectorXd Observe() const;
  virtual double time_s() const = 0;
};

// The GTM T2. Observation (14): V ft/s, alpha, beta, p, q, r, phi, theta, psi (deg, deg/s),
// altitude ft, servo elevator, aileron, rudder (deg), engine throttle state (%). Controls (4):
// elevator, aileron, rudder commands (deg) and throttle (%).
struct GtmPlantOptions {
  double keas = 80.0;
  double altitude_ft = 800.0;
  double damage_onset_s = 0.0;  // >= 0; the damage switches on at the first step start >= it
  bool start_from_damaged_trim = false;  // curriculum: start at the damaged aircraft's own trim
  GtmSimulationOptions simulation;
  SafetySphereOptions safety;

  bool IsValid(std::string* why) const;
};

class GtmPlant final : public Plant {
 public:
  using Options = GtmPlantOptions;
  // nullptr (and *why) for invalid options or when the nominal aircraft cannot be trimmed.
  static std::unique_ptr<GtmPlant> Create(const Options& options, std::string* why);

  std::string_view name() const override { return "gtm_t2"; }
  int observation_size() const override { return 14; }
  int control_size() const override { return 4; }
  const std::vector<std::string>& observation_names() const override;
  const std::vector<std::string>& control_names() const override;
  Eigen::VectorXd control_lower() const override;
  Eigen::VectorXd control_upper() const override;
  Eigen::VectorXd hold_controls() const override;
  double step_seconds() const override { return sim_.step_s(); }
  PlantStatus Reset(const PlantDamage& damage) override;
  PlantStatus Step(const Eigen::Ref<const Eigen::VectorXd>& controls) override;
  using Plant::Observe;
  void Observe(Eigen::Ref<Eigen::VectorXd> out) const override;
  double time_s() const override { return sim_.time_s(); }

  // Fixed-size stepping for callers that hold GtmControls.
  PlantStatus StepFixed(const GtmControls& controls);
  const GtmSimulation& simulation() const { return sim_; }
  const TrimResult& nominal_trim() const { return trim_; }
  const SafetySphere& safety_sphere() const { return sphere_; }
  bool damage_active() const { return damage_active_; }

 private:
  GtmPlant(const Options& options, const TrimResult& trim);
  Options options_;
  TrimResult trim_;
  SafetySphere sphere_;
  GtmSimulation sim_;
  DamageVector damage_;
  bool damage_active_ = false;
};

}  // namespace safetune::aircraft
