// The compact GTM T2 aerodynamic model (aircraft-gtm.md section 2.2) for one damage state.
//
// Coefficients are body-axis [CX CY CZ Cl Cm Cn] about the 25 % MAC reference point, linear
// interpolations in alpha of tables B1..B3 plus elevator (B4, per half) and aileron (B5, right
// surface; left by mirror) increments, the rudder derivatives, ram drag of both engines, and the
// damage increments of tables D1..D6 scaled as in section 3.3. Alpha is clamped to each table's
// grid (B: -5..20 deg, D: -5..16 deg); beta is clamped to +-beta_limit_deg.
//
// Construction folds the damage into per-node arrays, so Evaluate() does one grid search and a
// fixed number of multiply-adds; it allocates nothing and is safe to call from many threads.
//
//   AeroModel aero(damage);                       // damage: a valid DamageVector
//   AeroInput in;  in.alpha_deg = 4.75;  in.elevator_left_deg = in.elevator_right_deg = 1.0;
//   AeroCoefficients c = aero.Evaluate(in);       // c[kCZ] ~ -0.448
#pragma once

#include <array>

#include <Eigen/Core>

#include "models/aircraft/damage.h"
#include "models/aircraft/gtm_data.h"

namespace safetune::aircraft {

enum AeroAxis { kCX = 0, kCY, kCZ, kCl, kCm, kCn };
using AeroCoefficients = Eigen::Matrix<double, 6, 1>;

// Air-data and surface inputs. Surface angles are actual surface deflections in degrees (after
// servos and jams), GTM signs: trailing edge down for ailerons and elevator halves, trailing edge
// left for the rudder. Rates are normalised rate-hats.
struct AeroInput {
  double alpha_deg = 0.0;
  double beta_rad = 0.0;
  double p_hat = 0.0, q_hat = 0.0, r_hat = 0.0;
  double elevator_left_deg = 0.0, elevator_right_deg = 0.0;
  double aileron_left_deg = 0.0, aileron_right_deg = 0.0;
  double rudder_deg = 0.0;
};

class AeroModel {
 public:
  // Precondition: damage.IsValid(). beta_limit_deg > 0.
  explicit AeroModel(const DamageVector& damage = DamageVector{}, double beta_limit_deg = 45.0);

  AeroCoefficients Evaluate(const AeroInput& in) const;

  // Effectiveness of each surface after structural damage (EffectiveSurfaceGains).
  const std::array<double, kNumSurfaces>& surface_gains() const { return gains_; }

 private:
  bool has_damage_ = false;
  double beta_limit_rad_ = 0.0;
  std::array<double, kNumSurfaces> gains_{};
  // Damage folded onto the D grid: increments at beta = 0, beta-derivative increments, and the
  // rate-derivative multipliers and increments [coefficient][rate p, q, r].
  double dc_[gtm::kNumAlphaD][6] = {};
  double dc_beta_[gtm::kNumAlphaD][3] = {};
  double scale_[gtm::kNumAlphaD][6][3] = {};
  double inc_[gtm::kNumAlphaD][6][3] = {};
};

}  // namespace safetune::aircraft
