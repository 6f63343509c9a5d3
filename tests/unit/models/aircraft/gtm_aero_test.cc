// The compact aero model against the representative values of aircraft-gtm.md section 2.2 and
// the damage rules of section 3.3 (mirror rule, per-half elevator arm, fin loss).
#include <cmath>

#include <gtest/gtest.h>

#include "models/aircraft/gtm_aero.h"

namespace safetune::aircraft {
namespace {

constexpr double kD2R = M_PI / 180.0;

AeroInput At(double alpha_deg) {
  AeroInput in;
  in.alpha_deg = alpha_deg;
  return in;
}

TEST(GtmAeroTest, RepresentativeValuesAtFourDegrees) {
  const AeroModel aero;
  const AeroCoefficients c = aero.Evaluate(At(4.0));
  EXPECT_NEAR(c[kCX], -0.0097 - 0.020, 1e-12);  // ram drag of both engines included
  EXPECT_NEAR(c[kCZ], -0.3770, 1e-12);
  EXPECT_NEAR(c[kCm], 0.0460, 1e-12);
  EXPECT_NEAR(c[kCl], 0.0, 1e-15);

  AeroInput b = At(4.0);
  b.beta_rad = 0.01;
  const AeroCoefficients cb = aero.Evaluate(b);
  EXPECT_NEAR(cb[kCY] / 0.01, -1.0107, 1e-9);
  EXPECT_NEAR(cb[kCl] / 0.01, -0.1420, 1e-9);
  EXPECT_NEAR(cb[kCn] / 0.01, 0.2176, 1e-9);

  // Both ailerons, +-5 deg: Clda = -0.078 per rad (table B2).
  AeroInput ap = At(4.0), am = At(4.0);
  ap.aileron_right_deg = 5.0, ap.aileron_left_deg = -5.0;
  am.aileron_right_deg = -5.0, am.aileron_left_deg = 5.0;
  const double clda = (aero.Evaluate(ap)[kCl] - aero.Evaluate(am)[kCl]) / (10.0 * kD2R);
  EXPECT_NEAR(clda, -0.0780, 0.001);

  // Rudder (TE left positive): Cndr = -0.1694, CYdr = +0.3378 per rad.
  AeroInput r = At(4.0);
  r.rudder_deg = -5.0;
  const AeroCoefficients cr = aero.Evaluate(r);
  EXPECT_NEAR(cr[kCn] / (-5.0 * kD2R), -0.1694, 1e-9);
  EXPECT_NEAR(cr[kCY] / (-5.0 * kD2R), 0.3378, 1e-9);

  // Pitch damping: Cmq = -41.6279 per unit q-hat.
  AeroInput q = At(4.0);
  q.q_hat = 0.001;
  EXPECT_NEAR((aero.Evaluate(q)[kCm] - c[kCm]) / 0.001, -41.6279, 1e-9);
}

TEST(GtmAeroTest, AlphaIsClampedAtTheTableEdges) {
  const AeroModel aero;
  EXPECT_EQ(aero.Evaluate(At(35.0)), aero.Evaluate(At(20.0)));
  EXPECT_EQ(aero.Evaluate(At(-30.0)), aero.Evaluate(At(-5.0)));
}

TEST(GtmAeroTest, RightWingTipIsTheMirrorOfTheLeft) {
  DamageVector l, r;
  l.wing_tip_fraction = r.wing_tip_fraction = 0.25;
  r.wing_tip_side = Side::kRight;
  const AeroModel nominal, left(l), right(r);
  for (double alpha : {-3.0, 4.0, 7.5, 15.0}) {
    const AeroCoefficients n = nominal.Evaluate(At(alpha));
    const AeroCoefficients dl = left.Evaluate(At(alpha)) - n;
    const AeroCoefficients dr = right.Evaluate(At(alpha)) - n;
    for (int i : {kCX, kCZ, kCm}) EXPECT_NEAR(dr[i], dl[i], 1e-15) << alpha;
    for (int i : {kCY, kCl, kCn}) EXPECT_NEAR(dr[i], -dl[i], 1e-15) << alpha;
  }
  // Section 3.2 at 4 deg: dCl -0.0111 (left wing down), dCZ +0.040; Clp x 0.73.
  const AeroCoefficients d4 = left.Evaluate(At(4.0)) - nominal.Evaluate(At(4.0));
  EXPECT_NEAR(d4[kCl], -0.0111, 1e-12);
  EXPECT_NEAR(d4[kCZ], 0.0404, 1e-12);
  AeroInput p = At(4.0);
  p.p_hat = 0.01;
  const double clp_n = (nominal.Evaluate(p)[kCl] - nominal.Evaluate(At(4.0))[kCl]) / 0.01;
  const double clp_l = (left.Evaluate(p)[kCl] - left.Evaluate(At(4.0))[kCl]) / 0.01;
  EXPECT_NEAR(clp_l / clp_n, 0.73, 1e-9);
  // A 25 % tip takes the whole left aileron.
  EXPECT_EQ(left.surface_gains()[static_cast<int>(Surface::kAileronLeft)], 0.0);
}

TEST(GtmAeroTest, VerticalTailLossMakesCnBetaNegative) {
  DamageVector v;
  v.vertical_tail_fraction = 1.0;
  const AeroModel aero(v);
  AeroInput b = At(4.0);
  b.beta_rad = 0.01;
  const double cnb = (aero.Evaluate(b)[kCn] - aero.Evaluate(At(4.0))[kCn]) / 0.01;
  EXPECT_NEAR(cnb, 0.2176 - 0.3046, 1e-9);  // -0.087
  AeroInput r = At(4.0);
  r.rudder_deg = 10.0;
  EXPECT_EQ(aero.Evaluate(r), aero.Evaluate(At(4.0)));  // no rudder authority left
}

TEST(GtmAeroTest, ElevatorHalvesCarryAHalfEachWithARollArm) {
  DamageVector d;
  d.fault(Surface::kElevatorRight).effectiveness = 0.0;
  const AeroModel nominal, one_half(d);
  AeroInput e = At(4.0);
  e.elevator_left_deg = e.elevator_right_deg = 10.0;
  const AeroCoefficients both = nominal.Evaluate(e) - nominal.Evaluate(At(4.0));
  const AeroCoefficients left = one_half.Evaluate(e) - one_half.Evaluate(At(4.0));
  EXPECT_NEAR(both[kCm], -0.3098, 1e-12);
  EXPECT_NEAR(both[kCl], 0.0, 1e-15);  // the arms cancel
  EXPECT_NEAR(left[kCm], 0.5 * -0.3098, 1e-12);
  EXPECT_NEAR(left[kCl], -0.05 * 0.5 * -0.0838, 1e-12);
  EXPECT_NEAR(left[kCn], 0.05 * 0.5 * 0.0004, 1e-12);
}

}  // namespace
}  // namespace safetune::aircraft
