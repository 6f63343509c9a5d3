// The damage of one episode: a continuous damage vector for the GTM T2, its mass properties, a
// seeded sampling distribution, and its JSON form.
//
// The vector follows aircraft-gtm.md section 3.3: wing-tip span fraction lost on one side,
// fraction of the vertical tail lost, fraction of one horizontal stabiliser lost, per-surface
// effectiveness and jams, and per-engine thrust fractions. NASA's three measured cases that the
// continuous vector does not cover (rudder off, outboard flap off, elevator half off) can be
// switched on as whole cases. All aero and mass effects are deltas added to the nominal
// aircraft; a right-side case is the mirror image of NASA's left-side data (section 3.3).
//
//   DamageVector d;
//   d.wing_tip_fraction = 0.25;                   // GTM case 4 (left wing tip off)
//   std::string why;
//   if (!d.IsValid(&why)) { ... }
//   MassProperties m = ComputeMassProperties(d);  // W 56.94 lbf, CG moved 0.628 in right, ...
//
//   DamageSampler sampler(DamageSampler::Options{});     // section 3.4 defaults
//   std::mt19937_64 rng(42);
//   DamageVector episode = sampler.Sample(&rng);
//
// JSON (every member optional; unknown members are errors that name the field):
//   {"wing_tip": {"fraction": 0.25, "side": "left"}, "vertical_tail": {"fraction": 0.5},
//    "stabilizer": {"fraction": 1.0, "side": "left"},
//    "surfaces": {"rudder": {"effectiveness": 1.0, "jam_deg": 5.0},
//                 "aileron_left": {"jam": "onset"}},
//    "engines": {"left": 0.0, "right": 1.0},
//    "rudder_off": false, "outboard_flap_off": "left", "elevator_off": "right"}
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <random>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "models/model_type.h"

namespace safetune::aircraft {

enum class Side { kLeft = -1, kRight = 1 };
std::string ToString(Side side);
bool FromString(const std::string& s, Side* side);

// The five independently failing control surfaces.
enum class Surface { kAileronLeft = 0, kAileronRight, kElevatorLeft, kElevatorRight, kRudder };
inline constexpr int kNumSurfaces = 5;
std::string ToString(Surface s);  // "aileron_left", ...
bool FromString(const std::string& s, Surface* surface);

enum class JamMode {
  kNone = 0,  // the surface follows its servo
  kAtValue,   // stuck at SurfaceFault::jam_deg
  kAtOnset,   // stuck where it was when the damage occurred
};
std::string ToString(JamMode m);  // "none", "at_value", "at_onset"
bool FromString(const std::string& s, JamMode* mode);

// One surface's fault. The surface's aerodynamic increment is multiplied by `effectiveness`
// (0 = floating or missing, 1 = intact). Deflections are surface angles in degrees with the
// GTM signs: trailing edge down positive for ailerons and elevator halves, trailing edge left
// positive for the rudder. A hard-over is a jam at the position limit.
struct SurfaceFault {
  double effectiveness = 1.0;  // [0, 1]
  JamMode jam = JamMode::kNone;
  double jam_deg = 0.0;  // used when jam == kAtValue
};

struct DamageVector {
  double wing_tip_fraction = 0.0;  // eta_w in [0, 0.30]: fraction of the semispan lost
  Side wing_tip_side = Side::kLeft;
  double vertical_tail_fraction = 0.0;  // k_v in [0, 1]
  double stabilizer_fraction = 0.0;     // k_h in [0, 1]: fraction of one stabiliser lost
  Side stabilizer_side = Side::kLeft;
  std::array<SurfaceFault, kNumSurfaces> surfaces{};  // indexed by Surface
  double thrust_left = 1.0;                           // tau_L in [0, 1]
  double thrust_right = 1.0;                          // tau_R in [0, 1]
  // Whole NASA cases outside the continuous vector (tables D1, D3, D5).
  bool rudder_off = false;
  std::optional<Side> outboard_flap_off;
  std::optional<Side> elevator_off;

  // False (and *why naming the field) when a value is outside its range or not finite.
  bool IsValid(std::string* why) const;
  // True when the vector describes the intact aircraft.
  bool IsNominal() const;

  const SurfaceFault& fault(Surface s) const { return surfaces[static_cast<int>(s)]; }
  SurfaceFault& fault(Surface s) { return surfaces[static_cast<int>(s)]; }
};

// Mass properties in the ARS (x forward, y right, z down). Inertias are about the current CG
// with the GTM sign convention J = [[Ixx, -Ixy, -Ixz], [-Ixy, Iyy, -Iyz], [-Ixz, -Iyz, Izz]].
struct MassProperties {
  double weight_lbf = 0.0;
  double mass_slug = 0.0;
  Eigen::Vector3d cg_ft = Eigen::Vector3d::Zero();
  double ixx = 0.0, iyy = 0.0, izz = 0.0, ixz = 0.0, iyz = 0.0, ixy = 0.0;  // slug ft^2

  Eigen::Matrix3d InertiaTensor() const;
};

MassProperties NominalMassProperties();
// Nominal plus the scaled NASA deltas of each damage present (section 3.3: wing tip by k_M(eta)
// and k_I(eta), tail and stabiliser by their fractions; mirror rule for the right side).
// Precondition: damage.IsValid().
MassProperties ComputeMassProperties(const DamageVector& damage);

// The effectiveness each surface ends up with after the structural damage: a lost wing tip
// takes its aileron (e_aL *= 1 - min(eta/0.25, 1)), the vertical tail takes the rudder, a lost
// stabiliser takes its elevator half, and the whole NASA cases zero their surface.
std::array<double, kNumSurfaces> EffectiveSurfaceGains(const DamageVector& damage);

// Seeded per-episode damage distribution (section 3.4, "learnable but hard"). Each damage type
// is drawn independently with its probability, so mixtures occur; with `require_damage` a draw
// with no damage at all is repeated.
class DamageSampler {
 public:
  struct Options {
    double wing_tip_probability = 0.4;
    double wing_tip_min = 0.05, wing_tip_max = 0.28;
    double vertical_tail_probability = 0.2;
    double vertical_tail_min = 0.1, vertical_tail_max = 0.7;
    double stabilizer_probability = 0.2;
    double stabilizer_min = 0.2, stabilizer_max = 1.0;
    // One surface, chosen uniformly, loses effectiveness (U(effectiveness_min, 1)) or jams
    // (U(-jam_max_deg, jam_max_deg)), each with probability one half.
    double surface_fault_probability = 0.2;
    double effectiveness_min = 0.3;
    double jam_max_deg = 5.0;
    // Optional engine failure: one engine, chosen uniformly, at tau ~ U(0, engine_thrust_max).
    double engine_probability = 0.0;
    double engine_thrust_max = 0.5;
    bool require_damage = true;

    bool IsValid(std::string* why) const;
  };

  // Precondition: options.IsValid().
  explicit DamageSampler(const Options& options);
  // Deterministic given the generator's state; advances *rng.
  DamageVector Sample(std::mt19937_64* rng) const;

 private:
  Options options_;
};

// JSON of the form in the header comment. On failure returns std::nullopt and fills *error with
// the dotted path of the offending member ("damage.wing_tip.fraction") and what is wrong.
std::optional<DamageVector> DamageFromJson(const nlohmann::json& j, FieldError* error,
                                           const std::string& path = "damage");
nlohmann::json DamageToJson(const DamageVector& damage);

}  // namespace safetune::aircraft
