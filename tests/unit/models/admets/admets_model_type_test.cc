#include "models/admets/admets_model_type.h"

#include <gtest/gtest.h>

namespace safetune::admets {
namespace {

using nlohmann::json;

TEST(AdmetsModelType, DefaultsFollowTheDomainFacts) {
  AdmetsModelType t;
  FieldError e;
  auto c = t.ValidateSessionConfig(json(), json(), json(), &e);
  ASSERT_TRUE(c) << e.field << " " << e.message;
  const AmplitudeSpace s = AdmetsModelType::SpaceOf(*c);
  EXPECT_EQ(s.min, 0.0);
  EXPECT_EQ(s.max, 4.0);
  EXPECT_EQ(s.step, 0.05);
  EXPECT_EQ(c->safety.threshold, 0.0);
  EXPECT_EQ(c->safety.hard_max, 4.0);
  EXPECT_GT(c->safety.epsilon, 0.0);
  EXPECT_LE(c->safety.epsilon, 0.5);
  EXPECT_EQ(t.Describe().at("safe_seed_settings").size(), 3u);
}

TEST(AdmetsModelType, HardMaxDefaultsToTheSpaceMaximum) {
  AdmetsModelType t;
  FieldError e;
  auto c = t.ValidateSessionConfig(json::parse(R"({"amplitude": {"max": 2.5}})"), json(), json(), &e);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->safety.hard_max, 2.5);
}

TEST(AdmetsModelType, EpsilonBoundsAreExclusiveZeroInclusiveHalf) {
  AdmetsModelType t;
  FieldError e;
  EXPECT_TRUE(t.ValidateSessionConfig(json(), json::parse(R"({"epsilon": 0.5})"), json(), &e));
  EXPECT_FALSE(t.ValidateSessionConfig(json(), json::parse(R"({"epsilon": 0.5000001})"), json(), &e));
  EXPECT_EQ(e.field, "safety.epsilon");
  EXPECT_EQ(e.kind, FieldError::Kind::kInvalidValue);
  EXPECT_FALSE(t.ValidateSessionConfig(json(), json::parse(R"({"epsilon": 0})"), json(), &e));
  EXPECT_TRUE(t.ValidateSessionConfig(json(), json::parse(R"({"epsilon": 1e-9})"), json(), &e));
}

TEST(AdmetsModelType, SettingsMustLieInTheSpaceAndOutcomesInMinusOneOne) {
  AdmetsModelType t;
  FieldError e;
  auto c = t.ValidateSessionConfig(json::parse(R"({"amplitude": {"min": 0.5, "max": 3}})"), json(),
                                   json(), &e);
  ASSERT_TRUE(c);
  EXPECT_TRUE(t.ValidateSetting(*c, json::parse(R"({"amplitude": 0.5})"), &e));
  EXPECT_TRUE(t.ValidateSetting(*c, json::parse(R"({"amplitude": 3})"), &e));
  EXPECT_FALSE(t.ValidateSetting(*c, json::parse(R"({"amplitude": 0.49})"), &e));
  EXPECT_EQ(e.field, "setting.amplitude");
  EXPECT_FALSE(t.ValidateSetting(*c, json::parse(R"({})"), &e));
  EXPECT_EQ(e.kind, FieldError::Kind::kMalformed);
  EXPECT_FALSE(t.ValidateSetting(*c, json::parse(R"([1])"), &e));
  EXPECT_TRUE(t.ValidateOutcome(json::parse(R"({"ds": -1})"), &e));
  EXPECT_TRUE(t.ValidateOutcome(json::parse(R"({"ds": 1})"), &e));
  EXPECT_FALSE(t.ValidateOutcome(json::parse(R"({"ds": -1.01})"), &e));
  EXPECT_FALSE(t.ValidateOutcome(json::parse(R"({"ds": null})"), &e));
}

TEST(AdmetsModelType, SafetyPatchMergesAndRevalidates) {
  AdmetsModelType t;
  FieldError e;
  auto c = t.ValidateSessionConfig(json(), json(), json(), &e);
  ASSERT_TRUE(c);
  auto merged = t.ValidateSafetyPatch(*c, json::parse(R"({"hard_max": 2})"), &e);
  ASSERT_TRUE(merged);
  EXPECT_EQ(merged->hard_max, 2.0);
  EXPECT_EQ(merged->epsilon, c->safety.epsilon);
  EXPECT_FALSE(t.ValidateSafetyPatch(*c, json::parse(R"({"hard_max": 5})"), &e));
  EXPECT_FALSE(t.ValidateSafetyPatch(*c, json::parse(R"({"hard": 1})"), &e));
  EXPECT_EQ(e.kind, FieldError::Kind::kMalformed);
}

}  // namespace
}  // namespace safetune::admets
