// safety.confidence: the chance constraint's confidence rule as a session field (issue 11).
#include <cmath>
#include <optional>
#include <string>

#include <gtest/gtest.h>

#include "models/admets/admets_advisor.h"
#include "models/admets/admets_model_type.h"
#include "models/admets/admets_surrogate.h"

namespace safetune::admets {
namespace {

using nlohmann::json;

std::optional<AdmetsConfig> Create(const std::string& safety, FieldError* e) {
  return AdmetsModelType().ValidateSessionConfig(json(), json::parse(safety), json(), e);
}

bool SameRule(const policy::ConfidenceOptions& a, const policy::ConfidenceOptions& b) {
  return a.quantile == b.quantile && a.beta_scale == b.beta_scale &&
         a.student_dof_offset == b.student_dof_offset && a.monotone == b.monotone;
}

// Without safety.confidence a session decides with today's rule, and its stored and reported
// safety is what it was before the field existed (no "confidence" member).
TEST(AdmetsConfidence, AbsentMeansTheShippedRuleAndTheSpecIsUnchanged) {
  FieldError e;
  const std::optional<AdmetsConfig> c = Create("{}", &e);
  ASSERT_TRUE(c) << e.field << ": " << e.message;
  EXPECT_TRUE(c->safety.confidence.is_null());
  EXPECT_FALSE(c->safety.ToJson().contains("confidence"));
  EXPECT_TRUE(SameRule(ConfidenceOf(c->safety), AdmetsConfidence()));
  EXPECT_TRUE(SameRule(LimitsFromSpec(c->safety, AmplitudeSpace{}).confidence, AdmetsConfidence()));
  // A spec stored before the field existed reads the same way.
  const SafetySpec old = SafetySpec::FromStored(json::parse(
      R"({"threshold": 0, "epsilon": 0.05, "hard_max": 4, "max_step": 1, "safe_settings": [0, 0.5, 1],
          "safe_below": null, "session_risk": null, "planned_steps": 15})"));
  EXPECT_TRUE(old.confidence.is_null());
  EXPECT_TRUE(SameRule(ConfidenceOf(old), AdmetsConfidence()));
  // The model type describes the default.
  EXPECT_EQ(AdmetsModelType().Describe().at("safety").at("confidence").at("default"),
            json::parse(R"({"rule": "growing_beta", "scale": 0.35, "monotone": false})"));
}

TEST(AdmetsConfidence, ARuleIsStoredNormalizedAndRoundTrips) {
  FieldError e;
  std::optional<AdmetsConfig> c = Create(R"({"confidence": {"rule": "student_t"}})", &e);
  ASSERT_TRUE(c) << e.field << ": " << e.message;
  EXPECT_EQ(c->safety.confidence,
            json::parse(R"({"rule": "student_t", "scale": null, "monotone": false})"));
  const SafetySpec back = SafetySpec::FromStored(c->safety.ToJson());
  EXPECT_EQ(back.confidence, c->safety.confidence);
  const policy::ConfidenceOptions r = ConfidenceOf(back);
  EXPECT_EQ(r.quantile, policy::ConfidenceOptions::Quantile::kStudentT);
  EXPECT_EQ(r.student_dof_offset, 0.0);
  // Members left out take the default's values.
  c = Create(R"({"confidence": {"monotone": true}})", &e);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->safety.confidence,
            json::parse(R"({"rule": "growing_beta", "scale": 0.35, "monotone": true})"));
  c = Create(R"({"confidence": {"rule": "growing_beta", "scale": 0.5}})", &e);
  ASSERT_TRUE(c);
  EXPECT_EQ(ConfidenceOf(c->safety).beta_scale, 0.5);
  c = Create(R"({"confidence": {"rule": "gaussian", "scale": null}})", &e);
  ASSERT_TRUE(c);
  EXPECT_EQ(ConfidenceOf(c->safety).Multiplier(0.05, 18),
            ConfidenceOf(c->safety).Multiplier(0.05, 3));
  // null: the default.
  c = Create(R"({"confidence": null})", &e);
  ASSERT_TRUE(c);
  EXPECT_TRUE(c->safety.confidence.is_null());
}

// Every error names the member at fault.
TEST(AdmetsConfidence, ValidationErrorsNameTheField) {
  struct Case {
    const char* safety;
    const char* field;
    FieldError::Kind kind;
  };
  const Case cases[] = {
      {R"({"confidence": "student_t"})", "safety.confidence", FieldError::Kind::kMalformed},
      {R"({"confidence": {"rule": "laplace"}})", "safety.confidence.rule",
       FieldError::Kind::kInvalidValue},
      {R"({"confidence": {"rule": 2}})", "safety.confidence.rule", FieldError::Kind::kMalformed},
      {R"({"confidence": {"scale": 0}})", "safety.confidence.scale",
       FieldError::Kind::kInvalidValue},
      {R"({"confidence": {"scale": 11}})", "safety.confidence.scale",
       FieldError::Kind::kInvalidValue},
      {R"({"confidence": {"scale": "big"}})", "safety.confidence.scale",
       FieldError::Kind::kMalformed},
      {R"({"confidence": {"rule": "student_t", "scale": 0.35}})", "safety.confidence.scale",
       FieldError::Kind::kInvalidValue},
      {R"({"confidence": {"monotone": 1}})", "safety.confidence.monotone",
       FieldError::Kind::kMalformed},
      {R"({"confidence": {"beta": 1}})", "safety.confidence.beta", FieldError::Kind::kMalformed},
  };
  for (const Case& k : cases) {
    FieldError e;
    EXPECT_FALSE(Create(k.safety, &e)) << k.safety;
    EXPECT_EQ(e.field, k.field) << k.safety;
    EXPECT_EQ(e.kind, k.kind) << k.safety;
    EXPECT_FALSE(e.message.empty());
  }
}

TEST(AdmetsConfidence, PatchReplacesTheRuleOrClearsIt) {
  const AdmetsModelType t;
  FieldError e;
  std::optional<AdmetsConfig> c = Create("{}", &e);
  ASSERT_TRUE(c);
  std::optional<SafetySpec> s =
      t.ValidateSafetyPatch(*c, json::parse(R"({"confidence": {"rule": "gaussian"}})"), &e);
  ASSERT_TRUE(s) << e.field << ": " << e.message;
  EXPECT_EQ(s->confidence,
            json::parse(R"({"rule": "gaussian", "scale": null, "monotone": false})"));
  EXPECT_EQ(s->hard_max, c->safety.hard_max);  // the rest is kept
  c->safety = *s;
  EXPECT_FALSE(t.ValidateSafetyPatch(*c, json::parse(R"({"confidence": {"rule": "t"}})"), &e));
  EXPECT_EQ(e.field, "safety.confidence.rule");
  s = t.ValidateSafetyPatch(*c, json::parse(R"({"confidence": null})"), &e);
  ASSERT_TRUE(s);
  EXPECT_TRUE(s->confidence.is_null());
  EXPECT_FALSE(s->ToJson().contains("confidence"));
}

// Ten observations of a well-behaved rat, DS about 0.45 from 0 to 2 V: enough for certified
// points beyond the declared seeds, where the two rules' z (2.38 and t_10 = 1.81) differ.
AdviceInput InputWith(const SafetySpec& safety) {
  AdviceInput in;
  in.session_id = "ses_confidence";
  in.session_seed = 7;
  in.policy = "bao";
  in.safety = safety;
  for (int rep = 0; rep < 2; ++rep) {
    for (const auto& [a, ds] :
         {std::pair{0.0, 0.40}, {0.5, 0.45}, {1.0, 0.50}, {1.5, 0.45}, {2.0, 0.40}}) {
      in.observations.push_back({a, ds, "completed"});
    }
  }
  in.observation_count = static_cast<std::int64_t>(in.observations.size());
  return in;
}

// The same history under student_t and under the default gives another certified set, so
// another suggestion with another probability of safety; the provenance names the rule and z.
TEST(AdmetsConfidence, AStudentTSessionDecidesDifferentlyOnTheSameHistory) {
  FieldError e;
  const std::optional<AdmetsConfig> by_default = Create("{}", &e);
  const std::optional<AdmetsConfig> student =
      Create(R"({"confidence": {"rule": "student_t"}})", &e);
  ASSERT_TRUE(by_default && student);
  const AdmetsAdvisor advisor(std::nullopt, "no artifacts in this test");
  const Advice a = advisor.SuggestFor(InputWith(by_default->safety));
  const Advice b = advisor.SuggestFor(InputWith(student->safety));
  ASSERT_TRUE(a.IsUsable()) << a.message;
  ASSERT_TRUE(b.IsUsable()) << b.message;
  const double pa = a.provenance.at("predicted").at("probability_safe").get<double>();
  const double pb = b.provenance.at("predicted").at("probability_safe").get<double>();
  EXPECT_GT(std::abs(pa - pb), 1e-6) << a.setting << " vs " << b.setting;
  EXPECT_EQ(a.provenance.at("confidence").at("rule"), "growing_beta");
  EXPECT_EQ(a.provenance.at("confidence").at("scale"), 0.35);
  EXPECT_EQ(b.provenance.at("confidence").at("rule"), "student_t");
  EXPECT_TRUE(b.provenance.at("confidence").at("scale").is_null());
  // z for n = 10 observations at ε = 0.05.
  EXPECT_NEAR(a.provenance.at("confidence").at("z").get<double>(),
              AdmetsConfidence().Multiplier(0.05, 10), 1e-12);
  EXPECT_NEAR(b.provenance.at("confidence").at("z").get<double>(), 1.812461, 1e-5);  // t_10(0.95)
  EXPECT_NE(a.setting, b.setting);
  EXPECT_EQ(b.provenance.at("safety").at("confidence"), student->safety.confidence);
  EXPECT_FALSE(a.provenance.at("safety").contains("confidence"));
}

}  // namespace
}  // namespace safetune::admets
