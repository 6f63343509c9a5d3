// The Plant interface: the GTM plant (reset with a damage case, step, observe, onset time,
// errors as statuses), the seed-compatible linear 747 (section 9 matrices and Euler step), the
// safety sphere (section 7) and the open-loop run helpers behind the CLI.
#include <cmath>

#include <gtest/gtest.h>

#include "models/aircraft/linear_747.h"
#include "models/aircraft/plant.h"
#include "models/aircraft/safety_sphere.h"
#include "models/aircraft/sim_json.h"

namespace safetune::aircraft {
namespace {

std::unique_ptr<GtmPlant> MakeGtm(const GtmPlant::Options& o = GtmPlant::Options{}) {
  std::string why;
  std::unique_ptr<GtmPlant> p = GtmPlant::Create(o, &why);
  EXPECT_NE(p, nullptr) << why;
  return p;
}

TEST(GtmPlantTest, NominalResetHoldsTrimAndReportsShapes) {
  std::unique_ptr<GtmPlant> p = MakeGtm();
  ASSERT_NE(p, nullptr);
  EXPECT_EQ(p->observation_size(), 14);
  EXPECT_EQ(p->control_size(), 4);
  EXPECT_EQ(static_cast<int>(p->observation_names().size()), 14);
  EXPECT_DOUBLE_EQ(p->step_seconds(), 0.05);
  ASSERT_TRUE(p->Reset(PlantDamage{DamageVector{}}).ok());
  const Eigen::VectorXd y0 = p->Observe();
  EXPECT_NEAR(y0[0], 136.72, 0.01);
  EXPECT_NEAR(y0[1], 4.75, 0.01);
  for (int k = 0; k < 100; ++k) ASSERT_TRUE(p->Step(p->hold_controls()).ok());
  EXPECT_NEAR(p->time_s(), 5.0, 1e-9);
  EXPECT_LT((p->Observe() - y0).norm(), 1e-9);
  EXPECT_TRUE(p->safety_sphere().Evaluate(p->simulation().state()).inside);
}

TEST(GtmPlantTest, DamageOnsetTimeAndRejectedInputs) {
  GtmPlant::Options o;
  o.damage_onset_s = 1.0;
  std::unique_ptr<GtmPlant> p = MakeGtm(o);
  ASSERT_NE(p, nullptr);
  DamageVector d;
  d.wing_tip_fraction = 0.25;
  ASSERT_TRUE(p->Reset(PlantDamage{d}).ok());
  // Undamaged during the first second; the step starting at t = 1.0 s is the first damaged one.
  for (int k = 0; k < 20; ++k) {
    p->Step(p->hold_controls());
    EXPECT_LT(std::abs(p->Observe()[3]), 1e-6) << k;
  }
  EXPECT_FALSE(p->damage_active());
  p->Step(p->hold_controls());
  EXPECT_TRUE(p->damage_active());
  EXPECT_GT(std::abs(p->Observe()[3]), 10.0);  // roll rate 0.05 s after onset, deg/s

  Eigen::VectorXd bad(3);
  bad.setZero();
  EXPECT_EQ(p->Step(bad).code, PlantStatus::Code::kInvalidArgument);
  Eigen::VectorXd nan = p->hold_controls();
  nan[1] = std::nan("");
  EXPECT_EQ(p->Step(nan).code, PlantStatus::Code::kInvalidArgument);
  EXPECT_EQ(p->Reset(PlantDamage{Linear747Damage::kWing}).code,
            PlantStatus::Code::kInvalidArgument);
  DamageVector invalid;
  invalid.vertical_tail_fraction = 2.0;
  const PlantStatus s = p->Reset(PlantDamage{invalid});
  EXPECT_EQ(s.code, PlantStatus::Code::kInvalidArgument);
  EXPECT_NE(s.message.find("vertical_tail.fraction"), std::string::npos);
}

TEST(GtmPlantTest, StartFromDamagedTrimHoldsTheNewEquilibrium) {
  GtmPlant::Options o;
  o.start_from_damaged_trim = true;
  std::unique_ptr<GtmPlant> p = MakeGtm(o);
  DamageVector d;
  d.wing_tip_fraction = 0.2;
  ASSERT_TRUE(p->Reset(PlantDamage{d}).ok());
  const TrimResult t = TrimLevelFlight(GtmAircraft(d), TrimOptions{});
  Eigen::VectorXd u = t.controls;
  const Eigen::VectorXd y0 = p->Observe();
  for (int k = 0; k < 40; ++k) ASSERT_TRUE(p->Step(u).ok());
  EXPECT_LT((p->Observe() - y0).norm(), 1e-8);
  EXPECT_NEAR(y0[11], t.aileron_deg, 1e-12);
}

TEST(SafetySphereTest, NormalisedDeviationAndAlphaLimit) {
  const TrimResult t = TrimLevelFlight(GtmAircraft(), TrimOptions{});
  const SafetySphere sphere(SafetyCentre::FromTrim(t));
  EXPECT_NEAR(sphere.Evaluate(t.state).distance, 0.0, 5e-3);  // tiny trim beta only
  GtmState x = t.state;
  x.segment<4>(GtmIndex::kQ0) = QuaternionFromEuler(15.0 * M_PI / 180.0, 0.0829, 0.0);
  x[GtmIndex::kP] = 30.0 * M_PI / 180.0;
  SafetyEvaluation e = sphere.Evaluate(x);
  EXPECT_NEAR(e.normalized[0], 0.5, 1e-9);
  EXPECT_NEAR(e.normalized[4], 0.5, 1e-12);
  EXPECT_TRUE(e.inside);
  x[GtmIndex::kAltitude] += 100.0;
  e = sphere.Evaluate(x);
  EXPECT_NEAR(e.normalized[8], 1.0, 1e-12);
  EXPECT_GT(e.distance, 1.0);
  EXPECT_FALSE(e.inside);
  // Alpha beyond 10 deg is unsafe even where a wider alpha half-width keeps it in the sphere.
  SafetySphere::Options wide;
  wide.alpha_deg = 20.0;
  const SafetySphere loose(SafetyCentre::FromTrim(t), wide);
  GtmState y = t.state;
  const double v = t.tas_fps, a = 11.0 * M_PI / 180.0;
  y[GtmIndex::kU] = v * std::cos(a);
  y[GtmIndex::kW] = v * std::sin(a);
  y[GtmIndex::kV] = 0.0;
  const SafetyEvaluation ey = loose.Evaluate(y);
  EXPECT_LT(ey.distance, 1.0);
  EXPECT_FALSE(ey.alpha_ok);
  EXPECT_FALSE(ey.inside);
  std::string why;
  wide.q_deg_s = 0.0;
  EXPECT_FALSE(wide.IsValid(&why));
  EXPECT_NE(why.find("q_deg_s"), std::string::npos);
}

TEST(SafetySphereTest, WingTipOnsetLeavesTheSphereOpenLoop) {
  std::unique_ptr<GtmPlant> p = MakeGtm();
  DamageVector d;
  d.wing_tip_fraction = 0.25;
  ASSERT_TRUE(p->Reset(PlantDamage{d}).ok());
  int steps_inside = 0;
  for (int k = 0; k < 40; ++k) {
    p->Step(p->hold_controls());
    if (p->safety_sphere().Evaluate(p->simulation().state()).inside) ++steps_inside;
  }
  EXPECT_LT(steps_inside, 10);  // |p| passes 60 deg/s within 0.3 s
}

TEST(PlantEnumsTest, ToStringRoundTrips) {
  for (PlantStatus::Code c : {PlantStatus::Code::kOk, PlantStatus::Code::kInvalidArgument,
                              PlantStatus::Code::kDiverged}) {
    PlantStatus::Code back = PlantStatus::Code::kOk;
    EXPECT_TRUE(FromString(ToString(c), &back));
    EXPECT_EQ(back, c);
  }
  for (Linear747Damage d : {Linear747Damage::kNone, Linear747Damage::kWing,
                            Linear747Damage::kVerticalStabilizer, Linear747Damage::kAileron}) {
    Linear747Damage back = Linear747Damage::kNone;
    EXPECT_TRUE(FromString(ToString(d), &back));
    EXPECT_EQ(back, d);
  }
}

TEST(Linear747Test, MatricesMatchSection9) {
  const Matrix747A a = Linear747A(Linear747Damage::kNone);
  EXPECT_DOUBLE_EQ(a(0, 0), -0.02204);
  EXPECT_DOUBLE_EQ(a(0, 3), -32.17);
  EXPECT_DOUBLE_EQ(a(1, 2), 871);
  EXPECT_DOUBLE_EQ(a(5, 4), -2.111);
  EXPECT_DOUBLE_EQ(a(6, 4), 0.7732);
  EXPECT_DOUBLE_EQ(a(9, 0), 1);
  EXPECT_DOUBLE_EQ(a(10, 1), 1);
  EXPECT_EQ((a.array() != 0.0).count(), 23);
  const Matrix747B b = Linear747B(Linear747Damage::kNone);
  EXPECT_DOUBLE_EQ(b(0, 1), 1.91e-05);
  EXPECT_DOUBLE_EQ(b(1, 0), -18.58);
  EXPECT_DOUBLE_EQ(b(6, 3), -0.4591);
  EXPECT_EQ((b.array() != 0.0).count(), 8);

  const Matrix747B ba = Linear747B(Linear747Damage::kAileron);
  EXPECT_EQ(Linear747A(Linear747Damage::kAileron), a);
  EXPECT_DOUBLE_EQ(ba(5, 2), 0.0);
  EXPECT_DOUBLE_EQ(ba(6, 2), 0.0);
  EXPECT_DOUBLE_EQ(ba(5, 3), 0.1056);

  const Matrix747A av = Linear747A(Linear747Damage::kVerticalStabilizer);
  const Matrix747B bv = Linear747B(Linear747Damage::kVerticalStabilizer);
  EXPECT_EQ(av.topRows<4>(), a.topRows<4>());
  EXPECT_DOUBLE_EQ(av(4, 4), 0.0);
  EXPECT_DOUBLE_EQ(av(4, 5), -0.001108);
  EXPECT_DOUBLE_EQ(av(5, 4), -1.235);
  EXPECT_DOUBLE_EQ(av(6, 5), -0.05193);
  EXPECT_DOUBLE_EQ(av(6, 4), 0.0);
  EXPECT_TRUE(bv.col(3).isZero());
  EXPECT_DOUBLE_EQ(bv(5, 2), 0.1879);
  EXPECT_DOUBLE_EQ(bv(6, 2), 0.0);

  const Matrix747A aw = Linear747A(Linear747Damage::kWing);
  const Matrix747B bw = Linear747B(Linear747Damage::kWing);
  EXPECT_NEAR(aw(0, 0), 0.25 * -0.07774, 0.25 * 1e-5);
  EXPECT_NEAR(aw(0, 3), 0.25 * -49.5311, 0.25 * 1e-4);
  EXPECT_NEAR(aw(2, 1), 0.25 * -3.55439, 0.25 * 1e-5);
  EXPECT_NEAR(aw(4, 6), 0.25 * -246.7156, 0.25 * 1e-4);
  EXPECT_NEAR(aw(5, 2), 0.25 * 32.90144, 0.25 * 1e-5);
  EXPECT_NEAR(aw(6, 3), 0.25 * 13.21, 1e-12);
  EXPECT_NEAR(aw(7, 6), 0.25 * 0.047946, 0.25 * 1e-6);
  EXPECT_NEAR(bw(2, 0), 0.25 * -1.86328, 0.25 * 1e-5);
  EXPECT_NEAR(bw(6, 3), 0.25 * -0.0221157, 0.25 * 1e-7);
}

TEST(Linear747Test, EulerStepAndDamageAtTenSeconds) {
  std::string why;
  Linear747Plant::Options o;
  o.initial_state << 10, -5, 0.5, 1, 2, -1, 0.3, 4, -2, 100, 50;
  std::unique_ptr<Linear747Plant> p = Linear747Plant::Create(o, &why);
  ASSERT_NE(p, nullptr) << why;
  ASSERT_TRUE(p->Reset(PlantDamage{Linear747Damage::kWing}).ok());
  Eigen::Vector4d u(3.0, 50000.0, -2.0, 1.0);
  State747 x = o.initial_state;
  const Matrix747A an = Linear747A(Linear747Damage::kNone), aw = Linear747A(Linear747Damage::kWing);
  const Matrix747B bn = Linear747B(Linear747Damage::kNone), bw = Linear747B(Linear747Damage::kWing);
  for (int k = 0; k < 210; ++k) {
    const bool damaged = k >= 200;  // t = 10 s
    x = x + 0.05 * ((damaged ? aw : an) * x + (damaged ? bw : bn) * u);
    ASSERT_TRUE(p->Step(u).ok());
    Eigen::VectorXd y = p->Observe();
    ASSERT_EQ(y.size(), 11);
    EXPECT_NEAR((y - x).norm(), 0.0, 1e-9 * (1.0 + x.norm())) << "step " << k;
  }
  EXPECT_NEAR(p->time_s(), 10.5, 1e-12);
  EXPECT_EQ(p->Reset(PlantDamage{DamageVector{}}).code, PlantStatus::Code::kInvalidArgument);
  Linear747Plant::Options bad;
  bad.step_s = 0.0;
  EXPECT_EQ(Linear747Plant::Create(bad, &why), nullptr);
  EXPECT_NE(why.find("step_s"), std::string::npos);
}

TEST(SimJsonTest, TrimAndModesJsonHaveTheCliFields) {
  const GtmAircraft ac;
  const TrimOptions o;
  const TrimResult t = TrimLevelFlight(ac, o);
  const nlohmann::json j = TrimToJson(t, o);
  for (const char* k : {"alpha_deg", "elevator_deg", "aileron_deg", "rudder_deg", "throttle_pct",
                        "thrust_lbf", "status"}) {
    EXPECT_TRUE(j.contains(k)) << k;
  }
  EXPECT_NEAR(j.at("alpha_deg").get<double>(), 4.75, 0.1);
  const nlohmann::json m = ModesToJson(ExtractModes(Linearize(ac, t)));
  EXPECT_NEAR(m.at("short_period").at("freq_hz").get<double>(), 1.143, 0.03);
  EXPECT_TRUE(m.at("phugoid").contains("damping"));
  EXPECT_LT(m.at("roll").at("eig").get<double>(), -6.0);
  EXPECT_TRUE(m.at("spiral").contains("eig"));
}

TEST(SimJsonTest, ControlScheduleCsvAndJson) {
  std::string why;
  std::optional<ControlSchedule> s =
      ParseControlSchedule("t_s,aileron_deg\n0,0\n1.0, 1.0\n2.0,0\n", &why);
  ASSERT_TRUE(s.has_value()) << why;
  ASSERT_EQ(s->times_s.size(), 3u);
  EXPECT_TRUE(std::isnan(s->controls[1][kElevatorCmd]));
  EXPECT_DOUBLE_EQ(s->controls[1][kAileronCmd], 1.0);
  std::optional<ControlSchedule> j = ParseControlSchedule(
      R"([{"t_s": 0, "throttle_pct": 50}, {"t_s": 2, "rudder_deg": -3}])", &why);
  ASSERT_TRUE(j.has_value()) << why;
  EXPECT_DOUBLE_EQ(j->controls[1][kRudderCmd], -3.0);
  EXPECT_FALSE(ParseControlSchedule("t_s,flaps\n0,1\n", &why).has_value());
  EXPECT_NE(why.find("flaps"), std::string::npos);
  EXPECT_FALSE(ParseControlSchedule("t_s,aileron_deg\n1,0\n0.5,1\n", &why).has_value());
  EXPECT_NE(why.find("line 3"), std::string::npos);
  EXPECT_FALSE(ParseControlSchedule("t_s\nabc\n", &why).has_value());
}

TEST(SimJsonTest, OpenLoopRunReproducesTheAileronPulse) {
  std::string why;
  const std::optional<ControlSchedule> s =
      ParseControlSchedule("t_s,aileron_deg\n1.0,0.411\n2.0,-0.589\n", &why);
  ASSERT_TRUE(s.has_value()) << why;
  RunOptions o;
  o.seconds = 2.0;
  const RunHistory h = RunOpenLoop(o, DamageVector{}, &*s);
  ASSERT_TRUE(h.ok) << h.message;
  ASSERT_EQ(h.time_s.size(), 41u);
  EXPECT_NEAR(h.time_s.back(), 2.0, 1e-9);
  EXPECT_NEAR(h.observations.back()[3], -7.2, 0.3);  // p = -7.2 deg/s (section 6.5)
  const nlohmann::json j = RunHistoryToJson(h);
  EXPECT_EQ(j.at("time_s").size(), 41u);
  EXPECT_EQ(j.at("observations").at("phi_deg").size(), 41u);
  RunOptions bad;
  bad.seconds = -1.0;
  const RunHistory hb = RunOpenLoop(bad, DamageVector{}, nullptr);
  EXPECT_FALSE(hb.ok);
  EXPECT_NE(hb.message.find("seconds"), std::string::npos);
}

}  // namespace
}  // namespace safetune::aircraft
