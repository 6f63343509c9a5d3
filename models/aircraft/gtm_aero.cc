// Compact GTM T2 aero model; the tables are NASA GTM_DesignSim data (LAR-17625-1, NASA Open
// Source Agreement 1.3), see gtm_data.h.
#include "models/aircraft/gtm_aero.h"

#include <algorithm>
#include <cmath>

namespace safetune::aircraft {

namespace {

constexpr double kDegToRad = M_PI / 180.0;

// Folds `k` times NASA damage table `c` into the node arrays. Longitudinal increments (CX, CZ,
// Cm) are scaled by k_lon, lateral ones (CY, Cl, Cn and the beta derivatives) by k_lat, rate
// multipliers s become 1 + k_rate (s - 1), rate increments scale by k_lat for lateral and k_lon
// for longitudinal coefficients. A right-side case negates the lateral increments at beta = 0 and
// the lateral rate increments (mirror rule, section 3.3); beta derivatives and multipliers stay.
struct Fold {
  double k_lon, k_lat, k_rate;
  bool mirror;
};

bool IsLateral(int axis) { return axis == kCY || axis == kCl || axis == kCn; }

}  // namespace

AeroModel::AeroModel(const DamageVector& damage, double beta_limit_deg)
    : beta_limit_rad_(beta_limit_deg * kDegToRad), gains_(EffectiveSurfaceGains(damage)) {
  for (int n = 0; n < gtm::kNumAlphaD; ++n)
    for (int i = 0; i < 6; ++i)
      for (int r = 0; r < 3; ++r) scale_[n][i][r] = 1.0;

  auto fold = [this](gtm::NasaCase c, const Fold& f) {
    has_damage_ = true;
    const gtm::DamageTable& t = gtm::kDamageTables[static_cast<int>(c)];
    for (int n = 0; n < gtm::kNumAlphaD; ++n) {
      const gtm::DamageRow& row = t.rows[n];
      for (int i = 0; i < 6; ++i) {
        const double k = IsLateral(i) ? f.k_lat : f.k_lon;
        const double sign = (f.mirror && IsLateral(i)) ? -1.0 : 1.0;
        dc_[n][i] += sign * k * row.dc[i];
        for (int r = 0; r < 3; ++r) {
          scale_[n][i][r] *= 1.0 + f.k_rate * (row.scale[i][r] - 1.0);
          inc_[n][i][r] += sign * k * row.inc[i][r];
        }
      }
      for (int b = 0; b < 3; ++b) dc_beta_[n][b] += f.k_lat * row.dc_beta[b];
    }
  };

  if (damage.wing_tip_fraction > 0.0) {
    const double eta = damage.wing_tip_fraction;
    fold(gtm::NasaCase::kLeftWingTipOff,
         Fold{gtm::Interp1(gtm::kEtaGrid, gtm::kEtaLift, gtm::kNumEta, eta),
              gtm::Interp1(gtm::kEtaGrid, gtm::kEtaRoll, gtm::kNumEta, eta),
              gtm::Interp1(gtm::kEtaGrid, gtm::kEtaRollDamping, gtm::kNumEta, eta),
              damage.wing_tip_side == Side::kRight});
  }
  if (damage.vertical_tail_fraction > 0.0) {
    const double k = damage.vertical_tail_fraction;
    fold(gtm::NasaCase::kVerticalTailOff, Fold{k, k, k, false});
  }
  if (damage.stabilizer_fraction > 0.0) {
    const double k = damage.stabilizer_fraction;
    fold(gtm::NasaCase::kLeftStabilizerOff, Fold{k, k, k, damage.stabilizer_side == Side::kRight});
  }
  if (damage.rudder_off) fold(gtm::NasaCase::kRudderOff, Fold{1.0, 1.0, 1.0, false});
  if (damage.outboard_flap_off) {
    fold(gtm::NasaCase::kLeftOutboardFlapOff,
         Fold{1.0, 1.0, 1.0, *damage.outboard_flap_off == Side::kRight});
  }
  if (damage.elevator_off) {
    fold(gtm::NasaCase::kLeftElevatorOff,
         Fold{1.0, 1.0, 1.0, *damage.elevator_off == Side::kRight});
  }
}

AeroCoefficients AeroModel::Evaluate(const AeroInput& in) const {
  const gtm::AlphaIndex ib = gtm::AlphaIndex::OnGrid(gtm::kAlphaB, gtm::kNumAlphaB, in.alpha_deg);
  const double beta = std::clamp(in.beta_rad, -beta_limit_rad_, beta_limit_rad_);
  const double rates[3] = {in.p_hat, in.q_hat, in.r_hat};

  // Baseline (B1..B3).
  const double cx0 = ib.Interp(&gtm::kTableB1[0][1], 7);
  const double cz0 = ib.Interp(&gtm::kTableB1[0][2], 7);
  const double cm0 = ib.Interp(&gtm::kTableB1[0][3], 7);
  double base_rate[6][3] = {};
  base_rate[kCX][1] = ib.Interp(&gtm::kTableB1[0][4], 7);
  base_rate[kCZ][1] = ib.Interp(&gtm::kTableB1[0][5], 7);
  base_rate[kCm][1] = ib.Interp(&gtm::kTableB1[0][6], 7);
  base_rate[kCY][0] = ib.Interp(&gtm::kTableB3[0][1], 7);
  base_rate[kCl][0] = ib.Interp(&gtm::kTableB3[0][2], 7);
  base_rate[kCn][0] = ib.Interp(&gtm::kTableB3[0][3], 7);
  base_rate[kCY][2] = ib.Interp(&gtm::kTableB3[0][4], 7);
  base_rate[kCl][2] = ib.Interp(&gtm::kTableB3[0][5], 7);
  base_rate[kCn][2] = ib.Interp(&gtm::kTableB3[0][6], 7);
  double cy_beta = ib.Interp(&gtm::kTableB2[0][1], 10);
  double cl_beta = ib.Interp(&gtm::kTableB2[0][2], 10);
  double cn_beta = ib.Interp(&gtm::kTableB2[0][3], 10);
  const double cy_dr = ib.Interp(&gtm::kTableB2[0][4], 10);
  const double cl_dr = ib.Interp(&gtm::kTableB2[0][5], 10);
  const double cn_dr = ib.Interp(&gtm::kTableB2[0][6], 10);

  AeroCoefficients c;
  c << cx0 - 2.0 * gtm::kRamDragPerEngine, 0.0, cz0, 0.0, cm0, 0.0;

  if (has_damage_) {
    const gtm::AlphaIndex id = gtm::AlphaIndex::OnGrid(gtm::kAlphaD, gtm::kNumAlphaD, in.alpha_deg);
    for (int i = 0; i < 6; ++i) c[i] += id.Interp(&dc_[0][i], 6);
    cy_beta += id.Interp(&dc_beta_[0][0], 3);
    cl_beta += id.Interp(&dc_beta_[0][1], 3);
    cn_beta += id.Interp(&dc_beta_[0][2], 3);
    for (int i = 0; i < 6; ++i) {
      for (int r = 0; r < 3; ++r) {
        const double deriv =
            base_rate[i][r] * id.Interp(&scale_[0][i][r], 18) + id.Interp(&inc_[0][i][r], 18);
        c[i] += deriv * rates[r];
      }
    }
  } else {
    for (int i = 0; i < 6; ++i)
      for (int r = 0; r < 3; ++r) c[i] += base_rate[i][r] * rates[r];
  }
  c[kCY] += cy_beta * beta;
  c[kCl] += cl_beta * beta;
  c[kCn] += cn_beta * beta;

  // Rudder (linear derivatives, per rad).
  const double e_rud = gains_[static_cast<int>(Surface::kRudder)];
  const double dr = in.rudder_deg * kDegToRad;
  c[kCY] += e_rud * cy_dr * dr;
  c[kCl] += e_rud * cl_dr * dr;
  c[kCn] += e_rud * cn_dr * dr;

  // Elevator: each half carries half of B4, with a roll/yaw arm of +-0.05 b (right half +).
  const double half_defl[2] = {in.elevator_left_deg, in.elevator_right_deg};
  const double half_gain[2] = {gains_[static_cast<int>(Surface::kElevatorLeft)],
                               gains_[static_cast<int>(Surface::kElevatorRight)]};
  for (int h = 0; h < 2; ++h) {
    static constexpr double kGrid[gtm::kNumElevatorB4] = {-30, -20, -10, 0, 10, 20};
    const gtm::AlphaIndex ix = gtm::AlphaIndex::OnGrid(kGrid, gtm::kNumElevatorB4, half_defl[h]);
    const double k = 0.5 * half_gain[h];
    const double dcx = k * ix.Interp(&gtm::kTableB4[0][1], 4);
    const double dcz = k * ix.Interp(&gtm::kTableB4[0][2], 4);
    const double dcm = k * ix.Interp(&gtm::kTableB4[0][3], 4);
    const double arm = h == 0 ? -0.05 : 0.05;
    c[kCX] += dcx;
    c[kCZ] += dcz;
    c[kCm] += dcm;
    c[kCl] += arm * dcz;
    c[kCn] -= arm * dcx;
  }

  // Ailerons: right surface from B5, left surface mirrored by M = diag(1,-1,1,-1,1,-1).
  static constexpr double kAilGrid[gtm::kNumAileronB5] = {-30, -20, -10, 0, 10, 20, 30};
  const double ail_defl[2] = {in.aileron_right_deg, in.aileron_left_deg};
  const double ail_gain[2] = {gains_[static_cast<int>(Surface::kAileronRight)],
                              gains_[static_cast<int>(Surface::kAileronLeft)]};
  for (int s = 0; s < 2; ++s) {
    const gtm::AlphaIndex ia = gtm::AlphaIndex::OnGrid(kAilGrid, gtm::kNumAileronB5, ail_defl[s]);
    for (int i = 0; i < 6; ++i) {
      const double mirror = (s == 1 && IsLateral(i)) ? -1.0 : 1.0;
      c[i] += ail_gain[s] * mirror * ia.Interp(&gtm::kTableB5[0][1 + i], 7);
    }
  }
  return c;
}

}  // namespace safetune::aircraft
