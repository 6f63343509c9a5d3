// Mass properties after damage (aircraft-gtm.md section 6.2), effectiveness rules, the sampling
// distribution and the damage JSON.
#include "models/aircraft/damage.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

namespace safetune::aircraft {
namespace {

constexpr double kIn = 1.0 / 12.0;
// Section 6.2 prints inertias to 4 decimals.
constexpr double kRounding = 5e-5 + 1e-12;

void ExpectCgShift(const MassProperties& m, double dx_in, double dy_in, double dz_in) {
  const MassProperties n = NominalMassProperties();
  EXPECT_NEAR(m.cg_ft.x() - n.cg_ft.x(), dx_in * kIn, 1e-12);
  EXPECT_NEAR(m.cg_ft.y() - n.cg_ft.y(), dy_in * kIn, 1e-12);
  EXPECT_NEAR(m.cg_ft.z() - n.cg_ft.z(), dz_in * kIn, 1e-12);
}

TEST(DamageMassTest, NominalMatchesGtmBaseParameters) {
  const MassProperties m = NominalMassProperties();
  EXPECT_DOUBLE_EQ(m.weight_lbf, 57.75);
  EXPECT_NEAR(m.mass_slug, 1.7949, kRounding);
  EXPECT_DOUBLE_EQ(m.cg_ft.x(), -4.7475);
  const Eigen::Matrix3d j = m.InertiaTensor();
  EXPECT_DOUBLE_EQ(j(0, 0), 1.221);
  EXPECT_DOUBLE_EQ(j(0, 2), -0.274);
  EXPECT_DOUBLE_EQ(j(0, 1), -0.006);
  EXPECT_DOUBLE_EQ(j(1, 2), 0.0);
}

TEST(DamageMassTest, LeftWingTip25MatchesSection62) {
  DamageVector d;
  d.wing_tip_fraction = 0.25;
  const MassProperties m = ComputeMassProperties(d);
  EXPECT_NEAR(m.weight_lbf, 56.940, 1e-9);
  ExpectCgShift(m, 0.148, 0.628, 0.032);
  EXPECT_NEAR(m.ixx, 0.9628, kRounding);
  EXPECT_NEAR(m.iyy, 4.6377, kRounding);
  EXPECT_NEAR(m.izz, 5.3130, kRounding);
  EXPECT_NEAR(m.ixz, 0.2711, kRounding);
  EXPECT_NEAR(m.iyz, -0.0135, kRounding);
  EXPECT_NEAR(m.ixy, -0.0540, kRounding);
}

TEST(DamageMassTest, RightWingTipIsTheMirror) {
  DamageVector d;
  d.wing_tip_fraction = 0.25;
  d.wing_tip_side = Side::kRight;
  const MassProperties m = ComputeMassProperties(d);
  EXPECT_NEAR(m.weight_lbf, 56.940, 1e-9);
  ExpectCgShift(m, 0.148, -0.628, 0.032);
  EXPECT_NEAR(m.ixx, 0.9628, kRounding);
  EXPECT_NEAR(m.iyz, 0.0135, kRounding);
  EXPECT_NEAR(m.ixy, 0.0660, kRounding);
}

TEST(DamageMassTest, VerticalTailAndStabilizerMatchSection62) {
  DamageVector v;
  v.vertical_tail_fraction = 1.0;
  const MassProperties mv = ComputeMassProperties(v);
  EXPECT_NEAR(mv.weight_lbf, 56.440, 1e-9);
  ExpectCgShift(mv, 1.166, 0.0, 0.277);
  EXPECT_NEAR(mv.ixx, 1.1859, kRounding);
  EXPECT_NEAR(mv.iyy, 4.0790, kRounding);
  EXPECT_NEAR(mv.izz, 5.0460, kRounding);
  EXPECT_NEAR(mv.ixz, 0.1429, kRounding);

  DamageVector s;
  s.stabilizer_fraction = 1.0;
  const MassProperties ms = ComputeMassProperties(s);
  EXPECT_NEAR(ms.weight_lbf, 57.160, 1e-9);
  ExpectCgShift(ms, 0.553, 0.088, 0.032);
  EXPECT_NEAR(ms.ixx, 1.2118, kRounding);
  EXPECT_NEAR(ms.iyy, 4.3819, kRounding);
  EXPECT_NEAR(ms.izz, 5.3065, kRounding);
  EXPECT_NEAR(ms.ixz, 0.2584, kRounding);
  EXPECT_NEAR(ms.iyz, -0.0027, kRounding);
  EXPECT_NEAR(ms.ixy, -0.0377, kRounding);
}

TEST(DamageMassTest, PartialDamageScalesWithShapeFunctions) {
  DamageVector d;
  d.wing_tip_fraction = 0.10;  // k_M = 0.346, k_I = 0.413
  const MassProperties m = ComputeMassProperties(d);
  EXPECT_NEAR(m.weight_lbf, 57.75 - 0.346 * 0.81, 1e-12);
  EXPECT_NEAR(m.ixx, 1.221 - 0.413 * 0.25821, 1e-12);
  DamageVector v;
  v.vertical_tail_fraction = 0.5;
  EXPECT_NEAR(ComputeMassProperties(v).weight_lbf, 57.75 - 0.655, 1e-12);
}

TEST(DamageGainsTest, StructuralDamageRemovesItsSurfaces) {
  DamageVector d;
  d.wing_tip_fraction = 0.125;
  d.vertical_tail_fraction = 0.4;
  d.stabilizer_fraction = 1.0;
  d.stabilizer_side = Side::kRight;
  d.fault(Surface::kAileronLeft).effectiveness = 0.8;
  const std::array<double, kNumSurfaces> e = EffectiveSurfaceGains(d);
  EXPECT_DOUBLE_EQ(e[static_cast<int>(Surface::kAileronLeft)], 0.8 * 0.5);
  EXPECT_DOUBLE_EQ(e[static_cast<int>(Surface::kAileronRight)], 1.0);
  EXPECT_DOUBLE_EQ(e[static_cast<int>(Surface::kRudder)], 0.6);
  EXPECT_DOUBLE_EQ(e[static_cast<int>(Surface::kElevatorRight)], 0.0);
  EXPECT_DOUBLE_EQ(e[static_cast<int>(Surface::kElevatorLeft)], 1.0);
}

TEST(DamageVectorTest, IsValidNamesTheField) {
  DamageVector d;
  std::string why;
  EXPECT_TRUE(d.IsValid(&why));
  EXPECT_TRUE(d.IsNominal());
  d.wing_tip_fraction = 0.31;
  EXPECT_FALSE(d.IsValid(&why));
  EXPECT_NE(why.find("wing_tip.fraction"), std::string::npos);
  d = DamageVector{};
  d.fault(Surface::kRudder).effectiveness = std::nan("");
  EXPECT_FALSE(d.IsValid(&why));
  EXPECT_NE(why.find("surfaces.rudder.effectiveness"), std::string::npos);
}

TEST(DamageSamplerTest, SeededAndWithinRanges) {
  DamageSampler::Options o;
  std::string why;
  ASSERT_TRUE(o.IsValid(&why)) << why;
  DamageSampler sampler(o);
  std::mt19937_64 a(7), b(7);
  int wing = 0, tail = 0;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    const DamageVector da = sampler.Sample(&a);
    const DamageVector db = sampler.Sample(&b);
    EXPECT_EQ(DamageToJson(da), DamageToJson(db));
    ASSERT_TRUE(da.IsValid(&why)) << why;
    EXPECT_FALSE(da.IsNominal());
    if (da.wing_tip_fraction > 0.0) {
      ++wing;
      EXPECT_GE(da.wing_tip_fraction, 0.05);
      EXPECT_LE(da.wing_tip_fraction, 0.28);
    }
    if (da.vertical_tail_fraction > 0.0) {
      ++tail;
      EXPECT_GE(da.vertical_tail_fraction, 0.1);
      EXPECT_LE(da.vertical_tail_fraction, 0.7);
    }
    for (const SurfaceFault& f : da.surfaces) {
      EXPECT_GE(f.effectiveness, 0.3);
      if (f.jam == JamMode::kAtValue) {
        EXPECT_LE(std::abs(f.jam_deg), 5.0);
      }
    }
  }
  // Conditional on some damage: P(wing) = 0.4 / (1 - 0.6 * 0.8^3) = 0.577, P(tail) = 0.289.
  EXPECT_NEAR(static_cast<double>(wing) / n, 0.577, 0.03);
  EXPECT_NEAR(static_cast<double>(tail) / n, 0.289, 0.03);
  std::mt19937_64 c(8);
  EXPECT_NE(DamageToJson(sampler.Sample(&c)), DamageToJson(sampler.Sample(&b)));
}

TEST(DamageEnumsTest, ToStringRoundTrips) {
  for (JamMode m : {JamMode::kNone, JamMode::kAtValue, JamMode::kAtOnset}) {
    JamMode back = JamMode::kNone;
    EXPECT_TRUE(FromString(ToString(m), &back));
    EXPECT_EQ(back, m);
  }
  for (int i = 0; i < kNumSurfaces; ++i) {
    Surface back = Surface::kRudder;
    EXPECT_TRUE(FromString(ToString(static_cast<Surface>(i)), &back));
    EXPECT_EQ(static_cast<int>(back), i);
  }
  Side side = Side::kLeft;
  EXPECT_TRUE(FromString("right", &side));
  EXPECT_EQ(side, Side::kRight);
  EXPECT_FALSE(FromString("up", &side));
}

TEST(DamageSamplerTest, OptionsIsValidNamesTheField) {
  DamageSampler::Options o;
  o.stabilizer_probability = 1.5;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("stabilizer_probability"), std::string::npos);
}

TEST(DamageJsonTest, ParsesEveryMemberAndRoundTrips) {
  const nlohmann::json j = nlohmann::json::parse(R"({
      "wing_tip": {"fraction": 0.2, "side": "right"},
      "vertical_tail": {"fraction": 0.5},
      "stabilizer": {"fraction": 0.3},
      "surfaces": {"rudder": {"jam_deg": 5}, "aileron_left": {"jam": "onset"},
                   "elevator_right": {"effectiveness": 0.4}},
      "engines": {"left": 0.0},
      "outboard_flap_off": "left"})");
  FieldError e;
  const std::optional<DamageVector> d = DamageFromJson(j, &e);
  ASSERT_TRUE(d.has_value()) << e.field << ": " << e.message;
  EXPECT_DOUBLE_EQ(d->wing_tip_fraction, 0.2);
  EXPECT_EQ(d->wing_tip_side, Side::kRight);
  EXPECT_EQ(d->stabilizer_side, Side::kLeft);
  EXPECT_EQ(d->fault(Surface::kRudder).jam, JamMode::kAtValue);
  EXPECT_DOUBLE_EQ(d->fault(Surface::kRudder).jam_deg, 5.0);
  EXPECT_EQ(d->fault(Surface::kAileronLeft).jam, JamMode::kAtOnset);
  EXPECT_DOUBLE_EQ(d->fault(Surface::kElevatorRight).effectiveness, 0.4);
  EXPECT_DOUBLE_EQ(d->thrust_left, 0.0);
  EXPECT_DOUBLE_EQ(d->thrust_right, 1.0);
  ASSERT_TRUE(d->outboard_flap_off.has_value());
  const std::optional<DamageVector> again = DamageFromJson(DamageToJson(*d), &e);
  ASSERT_TRUE(again.has_value());
  EXPECT_EQ(DamageToJson(*again), DamageToJson(*d));
}

TEST(DamageJsonTest, ErrorsNameTheField) {
  struct Case {
    const char* body;
    const char* field;
    FieldError::Kind kind;
  };
  const Case cases[] = {
      {R"({"wing_tip": {"fraction": 0.5}})", "damage.wing_tip.fraction",
       FieldError::Kind::kInvalidValue},
      {R"({"wing_tip": {"fraction": "big"}})", "damage.wing_tip.fraction",
       FieldError::Kind::kMalformed},
      {R"({"wing_tip": {"side": "left"}})", "damage.wing_tip.fraction",
       FieldError::Kind::kMalformed},
      {R"({"wing_tip": {"fraction": 0.1, "side": "up"}})", "damage.wing_tip.side",
       FieldError::Kind::kMalformed},
      {R"({"tail": 1})", "damage.tail", FieldError::Kind::kMalformed},
      {R"({"surfaces": {"flap": {}}})", "damage.surfaces.flap", FieldError::Kind::kMalformed},
      {R"({"surfaces": {"rudder": {"effectiveness": 2}}})", "damage.surfaces.rudder.effectiveness",
       FieldError::Kind::kInvalidValue},
      {R"({"surfaces": {"rudder": {"jam": "stuck"}}})", "damage.surfaces.rudder.jam",
       FieldError::Kind::kMalformed},
      {R"({"engines": {"right": -0.1}})", "damage.engines.right", FieldError::Kind::kInvalidValue},
      {R"({"rudder_off": 1})", "damage.rudder_off", FieldError::Kind::kMalformed},
      {R"([1, 2])", "damage", FieldError::Kind::kMalformed},
  };
  for (const Case& c : cases) {
    FieldError e;
    EXPECT_FALSE(DamageFromJson(nlohmann::json::parse(c.body), &e).has_value()) << c.body;
    EXPECT_EQ(e.field, c.field) << c.body << " -> " << e.message;
    EXPECT_EQ(e.kind, c.kind) << c.body;
  }
}

}  // namespace
}  // namespace safetune::aircraft
