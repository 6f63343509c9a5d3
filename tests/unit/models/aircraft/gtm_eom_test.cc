// Equations-of-motion checks that need no aero data (aircraft-gtm.md section 6.6), trim hold,
// damage onset re-referencing, servos and engine lag.
#include <cmath>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "models/aircraft/gtm_simulator.h"
#include "models/aircraft/modes.h"
#include "models/aircraft/trim.h"

namespace safetune::aircraft {
namespace {

GtmState LevelState(double u, double alt) {
  GtmState x = GtmState::Zero();
  x[GtmIndex::kU] = u;
  x.segment<4>(GtmIndex::kQ0) = QuaternionFromEuler(0.0, 0.0, 0.0);
  x[GtmIndex::kAltitude] = alt;
  return x;
}

GtmAircraft::Options NoLoads(bool gravity) {
  GtmAircraft::Options o;
  o.aerodynamics = false;
  o.propulsion = false;
  o.gravity = gravity;
  return o;
}

TEST(GtmEomTest, TorqueFreeRotationConservesMomentumAndEnergy) {
  DamageVector d;  // asymmetric tensor: Ixy and Iyz non-zero
  d.wing_tip_fraction = 0.25;
  d.stabilizer_fraction = 1.0;
  const GtmAircraft ac(d, NoLoads(false));
  ASSERT_NE(ac.inertia()(0, 1), 0.0);
  ASSERT_NE(ac.inertia()(1, 2), 0.0);
  GtmState x = LevelState(100.0, 1000.0);
  x.segment<3>(GtmIndex::kP) = Eigen::Vector3d(1.2, -0.7, 0.9);
  const GtmControls u = GtmControls::Zero();
  auto momentum = [&ac](const GtmState& s) {
    return (ac.inertia() * s.segment<3>(GtmIndex::kP)).norm();
  };
  auto energy = [&ac](const GtmState& s) {
    const Eigen::Vector3d w = s.segment<3>(GtmIndex::kP);
    return 0.5 * w.dot(ac.inertia() * w);
  };
  const double h0 = momentum(x), e0 = energy(x), v0 = x.segment<3>(GtmIndex::kU).norm();
  for (int k = 0; k < 2000; ++k) ac.Rk4Step(0.005, u, &x);  // 10 s
  EXPECT_NEAR(momentum(x) / h0 - 1.0, 0.0, 2e-12);          // measured 3e-13
  EXPECT_NEAR(energy(x) / e0 - 1.0, 0.0, 2e-12);            // measured 6e-13
  EXPECT_NEAR(x.segment<3>(GtmIndex::kU).norm() / v0 - 1.0, 0.0, 1e-10);
  // The body tumbles: the rate vector moved, so the check is not trivially satisfied.
  EXPECT_GT((x.segment<3>(GtmIndex::kP) - Eigen::Vector3d(1.2, -0.7, 0.9)).norm(), 0.1);
}

TEST(GtmEomTest, ZeroAeroZeroThrustFreeFall) {
  const GtmAircraft ac(DamageVector{}, NoLoads(true));
  GtmState x = LevelState(100.0, 1000.0);
  const GtmControls u = GtmControls::Zero();
  const double t = 3.0;
  for (int k = 0; k < 600; ++k) ac.Rk4Step(0.005, u, &x);
  const double g = 32.174;
  EXPECT_NEAR(x[GtmIndex::kU], 100.0, 1e-9);
  EXPECT_NEAR(x[GtmIndex::kW], g * t, 1e-9);
  EXPECT_NEAR(x[GtmIndex::kNorth], 100.0 * t, 1e-9);
  EXPECT_NEAR(x[GtmIndex::kAltitude], 1000.0 - 0.5 * g * t * t, 1e-9);
}

TEST(GtmEomTest, QuaternionAndEulerKinematicsAgree) {
  const GtmAircraft ac(DamageVector{}, NoLoads(false));
  const double angles[3][3] = {{0.3, -0.2, 1.0}, {-1.1, 0.6, -2.5}, {2.0, 1.2, 0.1}};
  for (const auto& a : angles) {
    GtmState x = LevelState(100.0, 500.0);
    x.segment<4>(GtmIndex::kQ0) = QuaternionFromEuler(a[0], a[1], a[2]);
    const Eigen::Vector3d back = EulerFromQuaternion(x.segment<4>(GtmIndex::kQ0));
    EXPECT_NEAR(back[0], a[0], 1e-12);
    EXPECT_NEAR(back[1], a[1], 1e-12);
    EXPECT_NEAR(back[2], a[2], 1e-12);
    x.segment<3>(GtmIndex::kP) = Eigen::Vector3d(0.4, -0.3, 0.2);
    GtmState xdot;
    ac.Derivative(x, GtmControls::Zero(), &xdot);
    const double h = 1e-6;
    const Eigen::Vector4d qp = x.segment<4>(GtmIndex::kQ0) + h * xdot.segment<4>(GtmIndex::kQ0);
    const Eigen::Vector4d qm = x.segment<4>(GtmIndex::kQ0) - h * xdot.segment<4>(GtmIndex::kQ0);
    const Eigen::Vector3d rate = (EulerFromQuaternion(qp) - EulerFromQuaternion(qm)) / (2 * h);
    State9 x9;
    x9 << 100, 0, 0, 0.4, -0.3, 0.2, a[0], a[1], a[2];
    const State9 e9 = EulerStateDerivative(ac, x9, Eigen::Vector4d::Zero(), 500.0);
    EXPECT_NEAR(rate[0], e9[6], 1e-7);
    EXPECT_NEAR(rate[1], e9[7], 1e-7);
    EXPECT_NEAR(rate[2], e9[8], 1e-7);
    // Navigation: NED velocity is the body velocity rotated by the attitude.
    const Eigen::Quaterniond q(x[GtmIndex::kQ0], x[GtmIndex::kQ1], x[GtmIndex::kQ2],
                               x[GtmIndex::kQ3]);
    const Eigen::Vector3d ned = q.toRotationMatrix() * Eigen::Vector3d(100, 0, 0);
    EXPECT_NEAR(xdot[GtmIndex::kNorth], ned.x(), 1e-10);
    EXPECT_NEAR(xdot[GtmIndex::kEast], ned.y(), 1e-10);
    EXPECT_NEAR(xdot[GtmIndex::kAltitude], -ned.z(), 1e-10);
  }
}

TEST(GtmEomTest, TrimHeldForSixtySecondsDoesNotDrift) {
  const GtmAircraft ac;
  const TrimResult t = TrimLevelFlight(ac, TrimOptions{});
  ASSERT_TRUE(t.summary.IsUsable()) << t.summary.BriefReport();
  EXPECT_LT(t.summary.residual_max, 1e-12);
  GtmSimulation sim;
  sim.Reset(t.state);
  for (int k = 0; k < 1200; ++k) sim.Step(t.controls);
  EXPECT_NEAR(sim.time_s(), 60.0, 1e-9);
  const GtmState& x = sim.state();
  double drift = 0.0;
  for (int i = 0; i < GtmIndex::kSize; ++i) {
    if (i == GtmIndex::kNorth || i == GtmIndex::kEast) continue;
    drift = std::max(drift, std::abs(x[i] - t.state[i]));
  }
  EXPECT_LT(drift, 1e-9);
  // The position advances with the trim's constant ground velocity (beta gives a small east part).
  GtmState xdot;
  ac.Derivative(t.state, t.controls, &xdot);
  EXPECT_NEAR(x[GtmIndex::kNorth], xdot[GtmIndex::kNorth] * 60.0, 1e-6);
  EXPECT_NEAR(x[GtmIndex::kEast], xdot[GtmIndex::kEast] * 60.0, 1e-8);
}

TEST(GtmEomTest, DamageOnsetReReferencesVelocityToTheNewCg) {
  const GtmAircraft nominal;
  const TrimResult t = TrimLevelFlight(nominal, TrimOptions{});
  GtmSimulation sim;
  GtmState x = t.state;
  x.segment<3>(GtmIndex::kP) = Eigen::Vector3d(0.3, -0.2, 0.1);
  sim.Reset(x);
  DamageVector d;
  d.vertical_tail_fraction = 1.0;
  sim.ApplyDamage(d);
  const Eigen::Vector3d dcg = ComputeMassProperties(d).cg_ft - NominalMassProperties().cg_ft;
  const Eigen::Vector3d expected =
      x.segment<3>(GtmIndex::kU) + Eigen::Vector3d(0.3, -0.2, 0.1).cross(dcg);
  EXPECT_NEAR((sim.state().segment<3>(GtmIndex::kU) - expected).norm(), 0.0, 1e-12);
  EXPECT_GT(dcg.norm(), 0.09);
  EXPECT_EQ(sim.state().segment<3>(GtmIndex::kP), x.segment<3>(GtmIndex::kP));
}

TEST(GtmEomTest, ServosAreFirstOrderRateAndPositionLimited) {
  const GtmAircraft ac(DamageVector{}, NoLoads(false));
  GtmState x = LevelState(100.0, 500.0);
  GtmControls u;
  u << 50.0, 2.0, -40.0, 0.0;  // elevator beyond +20, rudder beyond -30
  GtmState xdot;
  ac.Derivative(x, u, &xdot);
  EXPECT_DOUBLE_EQ(xdot[GtmIndex::kElevator], 300.0);                    // rate limited
  EXPECT_NEAR(xdot[GtmIndex::kAileron], 2.0 * M_PI * 5.0 * 2.0, 1e-12);  // linear: 62.8 deg/s
  EXPECT_DOUBLE_EQ(xdot[GtmIndex::kRudder], -300.0);
  for (int k = 0; k < 400; ++k) ac.Rk4Step(0.005, u, &x);
  EXPECT_NEAR(x[GtmIndex::kElevator], 20.0, 1e-9);
  EXPECT_NEAR(x[GtmIndex::kAileron], 2.0, 1e-9);
  EXPECT_NEAR(x[GtmIndex::kRudder], -30.0, 1e-9);
}

TEST(GtmEomTest, JamsOverrideTheServo) {
  DamageVector d;
  d.fault(Surface::kRudder).jam = JamMode::kAtValue;
  d.fault(Surface::kRudder).jam_deg = 5.0;
  d.fault(Surface::kAileronLeft).jam = JamMode::kAtOnset;
  GtmAircraft ac(d);
  GtmState x = LevelState(100.0, 500.0);
  x[GtmIndex::kAileron] = 3.0;
  x[GtmIndex::kRudder] = -7.0;
  ac.ResolveOnsetJams(x);
  x[GtmIndex::kAileron] = -9.0;
  const std::array<double, kNumSurfaces> s = ac.SurfaceDeflections(x);
  EXPECT_DOUBLE_EQ(s[static_cast<int>(Surface::kRudder)], 5.0);
  EXPECT_DOUBLE_EQ(s[static_cast<int>(Surface::kAileronLeft)], -3.0);  // left TE up at onset
  EXPECT_DOUBLE_EQ(s[static_cast<int>(Surface::kAileronRight)], -9.0);
}

TEST(GtmEomTest, EngineLagHasUnitGainAndANonMinimumPhaseStart) {
  GtmAircraft::Options o = NoLoads(false);
  o.propulsion = true;
  const GtmAircraft ac(DamageVector{}, o);
  GtmState x = LevelState(100.0, 500.0);
  x[GtmIndex::kEngine] = 30.0;
  GtmControls u;
  u << 0, 0, 0, 60.0;
  Eigen::Vector3d f0, m0, f1, m1;
  ac.Loads(x, &f0, &m0);
  ac.Rk4Step(0.005, u, &x);
  ac.Loads(x, &f1, &m1);
  EXPECT_LT(f1.x(), f0.x());  // thrust first dips: zero at +4.96 1/s
  for (int k = 0; k < 8000; ++k) ac.Rk4Step(0.005, u, &x);
  EXPECT_NEAR(x[GtmIndex::kEngine], 60.0, 1e-6);
  ac.Loads(x, &f1, &m1);
  EXPECT_NEAR(f1.x(), 2.0 * 8.028, 1e-5);
}

}  // namespace
}  // namespace safetune::aircraft
