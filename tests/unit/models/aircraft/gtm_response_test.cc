// Open-loop damage onset from the nominal trim (aircraft-gtm.md section 6.4) and small-input
// responses at the reference trim (section 6.5). Controls frozen at trim, RK4 at 0.005 s.
#include <cmath>

#include <gtest/gtest.h>

#include "models/aircraft/gtm_simulator.h"
#include "models/aircraft/trim.h"

namespace safetune::aircraft {
namespace {

constexpr double kR2D = 180.0 / M_PI;

struct Sample {
  double p, q, r, phi, theta, alpha, beta, dh;
};

Sample Read(const GtmState& x, double h0) {
  const AirData a = ComputeAirData(x);
  const Eigen::Vector3d e = EulerFromQuaternion(x.segment<4>(GtmIndex::kQ0));
  return Sample{x[GtmIndex::kP] * kR2D,
                x[GtmIndex::kQ] * kR2D,
                x[GtmIndex::kR] * kR2D,
                e[0] * kR2D,
                e[1] * kR2D,
                a.alpha_rad * kR2D,
                a.beta_rad * kR2D,
                x[GtmIndex::kAltitude] - h0};
}

class OnsetTest : public testing::Test {
 protected:
  void SetUp() override {
    trim_ = TrimLevelFlight(GtmAircraft(), TrimOptions{});
    ASSERT_TRUE(trim_.summary.IsUsable());
  }
  // Samples at 0.5, 1.0 and 2.0 s after onset at t = 0.
  std::array<Sample, 3> Run(const DamageVector& d) {
    GtmSimulation sim;
    sim.Reset(trim_.state);
    sim.ApplyDamage(d);
    std::array<Sample, 3> out{};
    for (int k = 1; k <= 40; ++k) {
      sim.Step(trim_.controls);
      if (k == 10) out[0] = Read(sim.state(), 800.0);
      if (k == 20) out[1] = Read(sim.state(), 800.0);
      if (k == 40) out[2] = Read(sim.state(), 800.0);
    }
    return out;
  }
  TrimResult trim_;
};

TEST_F(OnsetTest, LeftWingTip25) {
  DamageVector d;
  d.wing_tip_fraction = 0.25;
  const std::array<Sample, 3> s = Run(d);
  EXPECT_GE(std::abs(s[0].p), 60.0);  // accepted range of section 6.4
  EXPECT_LE(std::abs(s[0].p), 120.0);
  EXPECT_NEAR(s[0].p, -79.2, 4.0);
  EXPECT_NEAR(s[0].r, -11.4, 1.0);
  EXPECT_NEAR(s[0].phi, -31.4, 1.5);
  EXPECT_NEAR(s[0].beta, -1.9, 0.2);
  EXPECT_NEAR(s[1].p, -80.5, 4.0);
  EXPECT_NEAR(s[1].phi, -69.9, 3.0);
  EXPECT_NEAR(s[1].theta, 0.2, 1.0);
  EXPECT_NEAR(s[2].phi, -138.0, 5.0);
  EXPECT_NEAR(s[2].theta, -21.0, 2.0);
  EXPECT_NEAR(s[2].dh, -24.0, 3.0);
}

TEST_F(OnsetTest, VerticalTailLossDeparts) {
  DamageVector d;
  d.vertical_tail_fraction = 1.0;
  const std::array<Sample, 3> s = Run(d);
  EXPECT_LT(std::abs(s[0].beta), 0.5);  // quiet at first
  EXPECT_LT(std::abs(s[0].p), 2.0);
  EXPECT_NEAR(s[1].beta, 0.8, 0.2);
  EXPECT_NEAR(s[2].p, -133.0, 10.0);
  EXPECT_NEAR(s[2].r, -72.0, 6.0);
  EXPECT_NEAR(s[2].beta, 15.8, 1.5);
}

TEST_F(OnsetTest, LeftStabiliserLossPitchesDown) {
  DamageVector d;
  d.stabilizer_fraction = 1.0;
  const std::array<Sample, 3> s = Run(d);
  EXPECT_NEAR(s[0].q, -17.9, 1.5);
  EXPECT_NEAR(s[0].alpha, 0.07, 0.5);
  EXPECT_NEAR(s[0].phi, 1.7, 0.5);
  EXPECT_NEAR(s[2].theta, -18.8, 1.5);
  EXPECT_NEAR(s[2].dh, -43.0, 4.0);
}

TEST_F(OnsetTest, RudderJamPlusFive) {
  DamageVector d;
  d.fault(Surface::kRudder).jam = JamMode::kAtValue;
  d.fault(Surface::kRudder).jam_deg = 5.0;
  const std::array<Sample, 3> s = Run(d);
  EXPECT_NEAR(s[0].p, -55.0, 3.0);
  EXPECT_NEAR(s[0].beta, 5.3, 0.3);
  EXPECT_NEAR(s[1].phi, -34.0, 2.0);
  EXPECT_NEAR(s[2].phi, -68.0, 3.0);
}

TEST_F(OnsetTest, LeftEngineOut) {
  DamageVector d;
  d.thrust_left = 0.0;
  const std::array<Sample, 3> s = Run(d);
  EXPECT_NEAR(s[0].p, -23.0, 1.5);
  EXPECT_NEAR(s[0].beta, 1.9, 0.2);
  EXPECT_NEAR(s[1].phi, -16.0, 1.0);
  EXPECT_NEAR(s[2].phi, -33.0, 2.0);
}

TEST_F(OnsetTest, ElevatorDoubletAtTheReferenceTrim) {
  GtmSimulation sim;
  sim.Reset(trim_.state);
  double q_min = 1e9, q_max = -1e9, a_min = 1e9, a_max = -1e9;
  for (int k = 0; k < 200; ++k) {  // +1 deg from 1.0 to 1.5 s, -1 deg from 1.5 to 2.0 s
    GtmControls u = trim_.controls;
    if (k >= 20 && k < 30) u[kElevatorCmd] += 1.0;
    if (k >= 30 && k < 40) u[kElevatorCmd] -= 1.0;
    sim.Step(u);
    const Sample s = Read(sim.state(), 800.0);
    q_min = std::min(q_min, s.q);
    q_max = std::max(q_max, s.q);
    a_min = std::min(a_min, s.alpha);
    a_max = std::max(a_max, s.alpha);
  }
  EXPECT_NEAR(q_min, -4.9, 0.3);
  EXPECT_NEAR(q_max, 8.5, 0.4);
  EXPECT_NEAR(a_min, 3.70, 0.05);
  EXPECT_NEAR(a_max, 6.03, 0.05);
}

TEST_F(OnsetTest, AileronPulseAtTheReferenceTrim) {
  GtmSimulation sim;
  sim.Reset(trim_.state);
  for (int k = 0; k < 40; ++k) {  // +1 deg from 1.0 to 2.0 s
    GtmControls u = trim_.controls;
    if (k >= 20) u[kAileronCmd] += 1.0;
    sim.Step(u);
  }
  const Sample s = Read(sim.state(), 800.0);
  EXPECT_NEAR(s.p, -7.2, 0.3);
  // Section 6.5 says -6.4 deg; the 5 Hz servo's 32 ms lag accounts for about 0.2 deg of it.
  EXPECT_NEAR(s.phi, -6.4, 0.3);
}

}  // namespace
}  // namespace safetune::aircraft
