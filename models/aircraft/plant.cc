#include "models/aircraft/plant.h"

#include <cmath>
#include <sstream>

#include "models/aircraft/gtm_data.h"

namespace safetune::aircraft {

namespace {
constexpr double kR2D = 180.0 / M_PI;
}

std::string ToString(Linear747Damage d) {
  switch (d) {
    case Linear747Damage::kNone: return "none";
    case Linear747Damage::kWing: return "wing";
    case Linear747Damage::kVerticalStabilizer: return "vertical_stabilizer";
    case Linear747Damage::kAileron: return "aileron";
  }
  return "unknown";
}

bool FromString(const std::string& s, Linear747Damage* d) {
  for (Linear747Damage v : {Linear747Damage::kNone, Linear747Damage::kWing,
                            Linear747Damage::kVerticalStabilizer, Linear747Damage::kAileron}) {
    if (ToString(v) == s) {
      *d = v;
      return true;
    }
  }
  return false;
}

std::string ToString(PlantStatus::Code c) {
  switch (c) {
    case PlantStatus::Code::kOk: return "ok";
    case PlantStatus::Code::kInvalidArgument: return "invalid_argument";
    case PlantStatus::Code::kDiverged: return "diverged";
  }
  return "unknown";
}

bool FromString(const std::string& s, PlantStatus::Code* code) {
  for (PlantStatus::Code c : {PlantStatus::Code::kOk, PlantStatus::Code::kInvalidArgument,
                              PlantStatus::Code::kDiverged}) {
    if (ToString(c) == s) {
      *code = c;
      return true;
    }
  }
  return false;
}

Eigen::VectorXd Plant::Observe() const {
  Eigen::VectorXd y(observation_size());
  Observe(y);
  return y;
}

bool GtmPlantOptions::IsValid(std::string* why) const {
  TrimOptions t;
  t.keas = keas;
  t.altitude_ft = altitude_ft;
  if (!t.IsValid(why)) return false;
  if (!(std::isfinite(damage_onset_s) && damage_onset_s >= 0.0)) {
    std::ostringstream os;
    os << "damage_onset_s must be >= 0, got " << damage_onset_s;
    *why = os.str();
    return false;
  }
  if (!simulation.IsValid(why)) return false;
  return safety.IsValid(why);
}

std::unique_ptr<GtmPlant> GtmPlant::Create(const Options& options, std::string* why) {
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
  return std::unique_ptr<GtmPlant>(new GtmPlant(options, trim));
}

GtmPlant::GtmPlant(const Options& options, const TrimResult& trim)
    : options_(options),
      trim_(trim),
      sphere_(SafetyCentre::FromTrim(trim), options.safety),
      sim_(options.simulation) {
  sim_.Reset(trim_.state);
}

const std::vector<std::string>& GtmPlant::observation_names() const {
  static const std::vector<std::string> kNames = {
      "tas_fps",      "alpha_deg",   "beta_deg",   "p_deg_s",     "q_deg_s",
      "r_deg_s",      "phi_deg",     "theta_deg",  "psi_deg",     "altitude_ft",
      "elevator_deg", "aileron_deg", "rudder_deg", "throttle_pct"};
  return kNames;
}

const std::vector<std::string>& GtmPlant::control_names() const {
  static const std::vector<std::string> kNames = {"elevator_deg", "aileron_deg", "rudder_deg",
                                                  "throttle_pct"};
  return kNames;
}

Eigen::VectorXd GtmPlant::control_lower() const {
  Eigen::VectorXd v(4);
  v << gtm::kElevatorMinDeg, -gtm::kAileronMaxDeg, -gtm::kRudderMaxDeg, 0.0;
  return v;
}

Eigen::VectorXd GtmPlant::control_upper() const {
  Eigen::VectorXd v(4);
  v << gtm::kElevatorMaxDeg, gtm::kAileronMaxDeg, gtm::kRudderMaxDeg, 100.0;
  return v;
}

Eigen::VectorXd GtmPlant::hold_controls() const { return trim_.controls; }

PlantStatus GtmPlant::Reset(const PlantDamage& damage) {
  const DamageVector* d = std::get_if<DamageVector>(&damage);
  if (d == nullptr) {
    return {PlantStatus::Code::kInvalidArgument, "the GTM plant takes a DamageVector"};
  }
  std::string why;
  if (!d->IsValid(&why)) return {PlantStatus::Code::kInvalidArgument, "damage." + why};
  damage_ = *d;
  damage_active_ = false;
  if (options_.start_from_damaged_trim) {
    TrimOptions t;
    t.keas = options_.keas;
    t.altitude_ft = options_.altitude_ft;
    const GtmAircraft damaged(*d, options_.simulation.aircraft);
    const TrimResult dt = TrimLevelFlight(damaged, t);
    if (!dt.summary.IsUsable()) {
      return {PlantStatus::Code::kInvalidArgument,
              "the damaged aircraft has no usable trim: " + dt.summary.BriefReport()};
    }
    sim_.Reset(dt.state, *d);
    damage_active_ = true;
    return {};
  }
  sim_.Reset(trim_.state);
  if (options_.damage_onset_s <= 0.0) {
    sim_.ApplyDamage(damage_);
    damage_active_ = true;
  }
  return {};
}

PlantStatus GtmPlant::StepFixed(const GtmControls& u) {
  if (!u.allFinite()) return {PlantStatus::Code::kInvalidArgument, "controls must be finite"};
  if (!damage_active_ && sim_.time_s() >= options_.damage_onset_s - 1e-9) {
    sim_.ApplyDamage(damage_);
    damage_active_ = true;
  }
  sim_.Step(u);
  if (!sim_.state().allFinite()) {
    return {PlantStatus::Code::kDiverged, "the simulated state is no longer finite"};
  }
  return {};
}

PlantStatus GtmPlant::Step(const Eigen::Ref<const Eigen::VectorXd>& controls) {
  if (controls.size() != 4) {
    return {PlantStatus::Code::kInvalidArgument,
            "expected 4 controls, got " + std::to_string(controls.size())};
  }
  const GtmControls u = controls;
  return StepFixed(u);
}

void GtmPlant::Observe(Eigen::Ref<Eigen::VectorXd> out) const {
  const GtmState& x = sim_.state();
  const AirData a = ComputeAirData(x);
  const Eigen::Vector3d e = EulerFromQuaternion(x.segment<4>(GtmIndex::kQ0));
  out << a.tas_fps, a.alpha_rad * kR2D, a.beta_rad * kR2D, x[GtmIndex::kP] * kR2D,
      x[GtmIndex::kQ] * kR2D, x[GtmIndex::kR] * kR2D, e[0] * kR2D, e[1] * kR2D, e[2] * kR2D,
      x[GtmIndex::kAltitude], x[GtmIndex::kElevator], x[GtmIndex::kAileron], x[GtmIndex::kRudder],
      x[GtmIndex::kEngine];
}

}  // namespace safetune::aircraft
