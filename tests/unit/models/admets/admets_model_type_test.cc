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
  auto c =
      t.ValidateSessionConfig(json::parse(R"({"amplitude": {"max": 2.5}})"), json(), json(), &e);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->safety.hard_max, 2.5);
}

TEST(AdmetsModelType, EpsilonBoundsAreExclusiveZeroInclusiveHalf) {
  AdmetsModelType t;
  FieldError e;
  EXPECT_TRUE(t.ValidateSessionConfig(json(), json::parse(R"({"epsilon": 0.5})"), json(), &e));
  EXPECT_FALSE(
      t.ValidateSessionConfig(json(), json::parse(R"({"epsilon": 0.5000001})"), json(), &e));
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

// Declared-safe settings (issue 11): the seeds by default, each given one a grid point of the
// space, normalized (sorted, without duplicates), with field paths in every error.
TEST(AdmetsModelType, DeclaredSafeSettingsDefaultToTheSeedsThatAreGridPoints) {
  AdmetsModelType t;
  FieldError e;
  auto c = t.ValidateSessionConfig(json(), json(), json(), &e);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->safety.safe_settings, (std::vector<double>{0.0, 0.5, 1.0}));
  EXPECT_FALSE(c->safety.safe_below.has_value());
  EXPECT_EQ(c->safety.ToJson().at("safe_below"), json(nullptr));
  // A space whose grid misses 0 and 1 keeps only the seed that is a grid point.
  c = t.ValidateSessionConfig(json::parse(R"({"amplitude": {"min": 0.1, "max": 3, "step": 0.2}})"),
                              json(), json(), &e);
  ASSERT_TRUE(c) << e.message;
  EXPECT_EQ(c->safety.safe_settings, (std::vector<double>{0.5}));
  // [] declares none.
  c = t.ValidateSessionConfig(json(), json::parse(R"({"safe_settings": []})"), json(), &e);
  ASSERT_TRUE(c);
  EXPECT_TRUE(c->safety.safe_settings.empty());
  // Sorted, duplicates removed, safe_below kept.
  c = t.ValidateSessionConfig(
      json(), json::parse(R"({"safe_settings": [1.5, 0.25, 1.5], "safe_below": 0.8})"), json(), &e);
  ASSERT_TRUE(c) << e.message;
  EXPECT_EQ(c->safety.safe_settings, (std::vector<double>{0.25, 1.5}));
  ASSERT_TRUE(c->safety.safe_below.has_value());
  EXPECT_EQ(*c->safety.safe_below, 0.8);
  EXPECT_EQ(t.Describe().at("safety").at("safe_settings").at("default"),
            json::parse("[0.0, 0.5, 1.0]"));
}

TEST(AdmetsModelType, DeclaredSafeSettingsAreValidatedWithFieldPaths) {
  AdmetsModelType t;
  FieldError e;
  auto bad = [&](const char* safety) {
    e = FieldError{};
    return !t.ValidateSessionConfig(json(), json::parse(safety), json(), &e);
  };
  EXPECT_TRUE(bad(R"({"safe_settings": 0.5})"));
  EXPECT_EQ(e.field, "safety.safe_settings");
  EXPECT_EQ(e.kind, FieldError::Kind::kMalformed);
  EXPECT_TRUE(bad(R"({"safe_settings": [0, "1"]})"));
  EXPECT_EQ(e.field, "safety.safe_settings[1]");
  EXPECT_EQ(e.kind, FieldError::Kind::kMalformed);
  EXPECT_TRUE(bad(R"({"safe_settings": [0, 0.52]})"));
  EXPECT_EQ(e.field, "safety.safe_settings[1]");
  EXPECT_EQ(e.kind, FieldError::Kind::kInvalidValue);
  EXPECT_NE(e.message.find("must be a grid point"), std::string::npos) << e.message;
  EXPECT_NE(e.message.find("0.5 and 0.55"), std::string::npos) << e.message;
  EXPECT_TRUE(bad(R"({"safe_settings": [4.5]})"));
  EXPECT_EQ(e.field, "safety.safe_settings[0]");
  EXPECT_EQ(e.kind, FieldError::Kind::kInvalidValue);
  EXPECT_TRUE(bad(R"({"safe_settings": [-0.05]})"));
  EXPECT_EQ(e.field, "safety.safe_settings[0]");
  EXPECT_TRUE(bad(R"({"safe_below": 4.1})"));
  EXPECT_EQ(e.field, "safety.safe_below");
  EXPECT_EQ(e.kind, FieldError::Kind::kInvalidValue);
  EXPECT_TRUE(bad(R"({"safe_below": "1"})"));
  EXPECT_EQ(e.field, "safety.safe_below");
  EXPECT_EQ(e.kind, FieldError::Kind::kMalformed);
  EXPECT_TRUE(bad(R"({"safe_list": [1]})"));
  EXPECT_EQ(e.field, "safety.safe_list");
  // Declared settings above hard_max are accepted: the hard limit wins (a suggestion then says
  // that the limits exclude them).
  EXPECT_FALSE(bad(R"({"hard_max": 0.4, "safe_settings": [0.5, 1]})")) << e.message;
}

TEST(AdmetsModelType, SafetyPatchReplacesOrClearsTheDeclaredSafeSettings) {
  AdmetsModelType t;
  FieldError e;
  auto c = t.ValidateSessionConfig(json(), json::parse(R"({"safe_below": 0.5})"), json(), &e);
  ASSERT_TRUE(c);
  auto merged = t.ValidateSafetyPatch(*c, json::parse(R"({"safe_settings": [2, 0.75]})"), &e);
  ASSERT_TRUE(merged) << e.message;
  EXPECT_EQ(merged->safe_settings, (std::vector<double>{0.75, 2.0}));
  ASSERT_TRUE(merged->safe_below.has_value());  // untouched members keep their value
  EXPECT_EQ(merged->hard_max, c->safety.hard_max);
  merged =
      t.ValidateSafetyPatch(*c, json::parse(R"({"safe_below": null, "safe_settings": []})"), &e);
  ASSERT_TRUE(merged);
  EXPECT_FALSE(merged->safe_below.has_value());
  EXPECT_TRUE(merged->safe_settings.empty());
  EXPECT_FALSE(t.ValidateSafetyPatch(*c, json::parse(R"({"safe_settings": [0.33]})"), &e));
  EXPECT_EQ(e.field, "safety.safe_settings[0]");
  // Stored specs round-trip; one stored before declared settings existed declares nothing.
  const SafetySpec back = SafetySpec::FromStored(c->safety.ToJson());
  EXPECT_EQ(back.safe_settings, c->safety.safe_settings);
  EXPECT_EQ(back.safe_below, c->safety.safe_below);
  const SafetySpec old = SafetySpec::FromStored(
      json::parse(R"({"threshold": 0, "epsilon": 0.05, "hard_max": 4, "max_step": 1})"));
  EXPECT_TRUE(old.safe_settings.empty());
  EXPECT_FALSE(old.safe_below.has_value());
}

TEST(AdmetsModelType, RiskBudgetIsOffByDefaultAndValidated) {
  AdmetsModelType t;
  FieldError e;
  auto c = t.ValidateSessionConfig(json(), json(), json(), &e);
  ASSERT_TRUE(c);
  EXPECT_FALSE(c->safety.session_risk.has_value());
  EXPECT_EQ(c->safety.planned_steps, 15);
  EXPECT_EQ(c->safety.ToJson().at("session_risk"), json(nullptr));
  c = t.ValidateSessionConfig(json(), json::parse(R"({"session_risk": 0.03, "planned_steps": 20})"),
                              json(), &e);
  ASSERT_TRUE(c) << e.message;
  EXPECT_EQ(*c->safety.session_risk, 0.03);
  EXPECT_EQ(c->safety.planned_steps, 20);
  EXPECT_EQ(SafetySpec::FromStored(c->safety.ToJson()).session_risk, c->safety.session_risk);
  auto bad = [&](const char* safety) {
    e = FieldError{};
    return !t.ValidateSessionConfig(json(), json::parse(safety), json(), &e);
  };
  EXPECT_TRUE(bad(R"({"session_risk": 0})"));
  EXPECT_EQ(e.field, "safety.session_risk");
  EXPECT_EQ(e.kind, FieldError::Kind::kInvalidValue);
  EXPECT_TRUE(bad(R"({"session_risk": 0.6})"));
  EXPECT_EQ(e.field, "safety.session_risk");
  EXPECT_TRUE(bad(R"({"session_risk": "0.03"})"));
  EXPECT_EQ(e.kind, FieldError::Kind::kMalformed);
  EXPECT_TRUE(bad(R"({"planned_steps": 0})"));
  EXPECT_EQ(e.field, "safety.planned_steps");
  EXPECT_EQ(e.kind, FieldError::Kind::kInvalidValue);
  EXPECT_TRUE(bad(R"({"planned_steps": 1.5})"));
  EXPECT_EQ(e.field, "safety.planned_steps");
  EXPECT_EQ(e.kind, FieldError::Kind::kMalformed);
  // PATCH sets and clears it.
  auto merged = t.ValidateSafetyPatch(*c, json::parse(R"({"session_risk": null})"), &e);
  ASSERT_TRUE(merged);
  EXPECT_FALSE(merged->session_risk.has_value());
  EXPECT_EQ(merged->planned_steps, 20);
}

}  // namespace
}  // namespace safetune::admets
