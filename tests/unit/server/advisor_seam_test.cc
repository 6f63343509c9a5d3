// The seam between the server and the model types (issue 13): a second model type, with its own
// setting schema and its own Advisor, is served through the same Api without any server code
// naming it; a model type without an advisor answers 503 models_unavailable naming the type.
#include <memory>
#include <string>

#include <gtest/gtest.h>

#include "models/admets/admets_model_type.h"
#include "models/advisor.h"
#include "server/api/api.h"
#include "server/service/advisor_registry.h"

namespace safetune::api {
namespace {

using nlohmann::json;

// "toy": settings {"x": integer}, outcomes {"y": number}; policies "walk" (default) and "stay".
class ToyType final : public ModelType {
 public:
  std::string_view name() const override { return "toy"; }
  json Describe() const override { return {{"name", "toy"}}; }
  std::optional<SessionConfig> ValidateConfig(const json& space, const json& safety,
                                              const json& lambda,
                                              FieldError* error) const override {
    if (!space.is_null() || !safety.is_null() || !lambda.is_null()) {
      *error = {"space", "toy sessions take no configuration"};
      return std::nullopt;
    }
    SessionConfig c;
    c.space = {{"x_max", 3}};
    return c;
  }
  std::optional<json> MergeSafetyPatch(const SessionConfig& current, const json&,
                                       FieldError*) const override {
    return current.safety;
  }
  bool ValidateSetting(const SessionConfig&, const json& setting,
                       FieldError* error) const override {
    if (!setting.is_object() || !setting.contains("x") || !setting.at("x").is_number_integer()) {
      *error = {"setting.x", "must be an integer", FieldError::Kind::kMalformed, "invalid_type"};
      return false;
    }
    return true;
  }
  bool ValidateOutcome(const json& outcome, FieldError* error) const override {
    if (!outcome.is_object() || !outcome.contains("y") || !outcome.at("y").is_number()) {
      *error = {"outcome.y", "must be a number", FieldError::Kind::kMalformed, "invalid_type"};
      return false;
    }
    return true;
  }
  std::vector<std::string> PolicyNames() const override { return {"walk", "stay"}; }
  std::string DefaultPolicy() const override { return "walk"; }
};

// Suggests one step past the last setting ("walk") or the last setting ("stay"); nothing is safe
// beyond x_max.
class ToyAdvisor final : public Advisor {
 public:
  std::string_view model_type() const override { return "toy"; }
  std::vector<std::string> PolicyNames() const override { return {"walk", "stay"}; }
  std::string DefaultPolicy() const override { return "walk"; }
  PolicyCheck CheckPolicy(const std::string& name, double) const override {
    PolicyCheck c;
    c.status =
        name == "walk" || name == "stay" ? PolicyCheck::Status::kOk : PolicyCheck::Status::kUnknown;
    return c;
  }
  Advice Suggest(const SessionSnapshot& s) const override {
    Advice a;
    const int last = s.observations.empty() ? 0 : s.observations.back().setting.at("x").get<int>();
    const int next = s.policy == "walk" ? last + 1 : last;
    a.provenance = {{"policy", s.policy},
                    {"observations_seen", s.observations.size()},
                    {"x_max", s.config.space.at("x_max")}};
    a.stages = {{"toy_stage", 0.001}};
    if (next > s.config.space.at("x_max").get<int>()) {
      a.status = Advice::Status::kNoSafeSetting;
      a.code = "no_safe_setting";
      a.message = "x would pass x_max";
      a.provenance["reason"] = "x_max";
      return a;
    }
    a.status = Advice::Status::kOk;
    a.setting = {{"x", next}};
    return a;
  }
};

class AdvisorSeamTest : public ::testing::Test {
 protected:
  void SetUp() override {
    registry_.Add(std::make_unique<admets::AdmetsModelType>());
    registry_.Add(std::make_unique<ToyType>());
    std::string why;
    db_ = store::Database::Open({.path = ":memory:"}, &why);
    ASSERT_TRUE(db_) << why;
    api_ = std::make_unique<Api>(*db_, registry_, metrics_, ApiOptions{.auth = AuthMode::kNone},
                                 service::AdvisorRegistry::Unowned({&toy_}));
  }

  ApiResponse Call(const std::string& method, const std::string& target,
                   const std::string& body = "") {
    ApiRequest r;
    r.method = method;
    r.target = target;
    r.body = body;
    r.request_id = "req-seam";
    if (!body.empty()) r.headers["content-type"] = "application/json";
    return api_->Handle(r);
  }
  static json Body(const ApiResponse& r) { return json::parse(r.body); }

  std::string Create(const std::string& body) {
    const ApiResponse r = Call("POST", "/v1/sessions", body);
    EXPECT_EQ(r.status, 201) << r.body;
    return r.status == 201 ? Body(r).at("id").get<std::string>() : std::string();
  }
  void Tell(const std::string& s, int x) {
    const ApiResponse r = Call("POST", "/v1/sessions/" + s + "/observations",
                               R"({"setting": {"x": )" + std::to_string(x) +
                                   R"(}, "outcome": {"y": 0.5}, "status": "completed"})");
    ASSERT_EQ(r.status, 201) << r.body;
  }

  ToyAdvisor toy_;
  ModelTypeRegistry registry_;
  Metrics metrics_;
  std::unique_ptr<store::Database> db_;
  std::unique_ptr<Api> api_;
};

TEST_F(AdvisorSeamTest, ASecondModelTypeIsServedThroughTheSameApi) {
  const std::string s = Create(R"({"model_type": "toy", "subject_id": "t1"})");
  EXPECT_EQ(Body(Call("GET", "/v1/sessions/" + s)).at("policy"), "walk")
      << "the type's default policy";
  // The type validates its own setting schema.
  const ApiResponse bad =
      Call("POST", "/v1/sessions/" + s + "/observations",
           R"({"setting": {"x": 0.5}, "outcome": {"y": 1}, "status": "completed"})");
  EXPECT_EQ(bad.status, 400) << bad.body;
  EXPECT_EQ(Body(bad).at("error").at("field"), "setting.x");
  Tell(s, 1);

  const ApiResponse ask = Call("POST", "/v1/sessions/" + s + "/suggestions");
  ASSERT_EQ(ask.status, 201) << ask.body;
  const json g = Body(ask);
  EXPECT_EQ(g.at("setting"), json::parse(R"({"x": 2})")) << "the advisor's JSON, stored as is";
  EXPECT_EQ(g.at("provenance").at("observations_seen"), 1);
  EXPECT_EQ(g.at("provenance").at("x_max"), 3) << "the stored config reached the advisor";
  EXPECT_NE(metrics_.Render({}).find("toy_stage"), std::string::npos)
      << "the advisor's stage timings feed the suggestion-stage histogram";
  // The pending suggestion answers a repeated ask; consuming it lets the next one be computed.
  EXPECT_EQ(Call("POST", "/v1/sessions/" + s + "/suggestions").status, 200);
  const ApiResponse consume =
      Call("POST", "/v1/sessions/" + s + "/observations",
           R"({"setting": {"x": 2}, "outcome": {"y": 0.1}, "status": "completed",)"
           R"( "suggestion_id": ")" +
               g.at("id").get<std::string>() + "\"}");
  ASSERT_EQ(consume.status, 201) << consume.body;
  Tell(s, 3);
  // Fail closed: no safe setting is a 409 with the reason.
  const ApiResponse none = Call("POST", "/v1/sessions/" + s + "/suggestions");
  EXPECT_EQ(none.status, 409) << none.body;
  EXPECT_EQ(Body(none).at("error").at("code"), "no_safe_setting");
  EXPECT_EQ(Body(none).at("error").at("details").at("reason"), "x_max");
  // The optional parts this advisor does not implement.
  const ApiResponse posterior = Call("GET", "/v1/sessions/" + s + "/posterior");
  EXPECT_EQ(posterior.status, 422) << posterior.body;
  EXPECT_EQ(Body(posterior).at("error").at("field"), "model_type");
}

TEST_F(AdvisorSeamTest, PoliciesAreTheModelTypes) {
  const ApiResponse r = Call("POST", "/v1/sessions",
                             R"({"model_type": "toy", "subject_id": "t1", "policy": "meta"})");
  EXPECT_EQ(r.status, 422) << r.body;
  EXPECT_EQ(Body(r).at("error").at("message"), "unknown policy 'meta' (one of: walk stay)");
  const std::string s = Create(R"({"model_type": "toy", "subject_id": "t1", "policy": "stay"})");
  Tell(s, 2);
  const ApiResponse ask = Call("POST", "/v1/sessions/" + s + "/suggestions");
  ASSERT_EQ(ask.status, 201) << ask.body;
  EXPECT_EQ(Body(ask).at("setting").at("x"), 2);
}

TEST_F(AdvisorSeamTest, AModelTypeWithoutAnAdvisorAnswers503NamingIt) {
  // This Api has the toy's advisor only: ADMETS sessions still work, but cannot be advised.
  const std::string s = Create(R"({"model_type": "admets", "subject_id": "r1"})");
  for (const auto& [method, target] :
       {std::pair<std::string, std::string>{"POST", "/v1/sessions/" + s + "/suggestions"},
        {"GET", "/v1/sessions/" + s + "/posterior"}}) {
    const ApiResponse r = Call(method, target);
    EXPECT_EQ(r.status, 503) << target;
    EXPECT_EQ(Body(r).at("error").at("code"), "models_unavailable") << target;
    EXPECT_NE(Body(r).at("error").at("message").get<std::string>().find("'admets'"),
              std::string::npos)
        << r.body;
  }
  // The replay route reads ADMETS datasets: validated first, then the same 503.
  const ApiResponse replay = Call("POST", "/v1/replays",
                                  R"({"subject": "r1", "policy": "bao",)"
                                  R"( "rows": [{"subject": "r1", "amplitude": 0.5, "ds": 0.1}]})");
  EXPECT_EQ(replay.status, 503) << replay.body;
  EXPECT_EQ(Body(replay).at("error").at("code"), "models_unavailable");
}

TEST(AdvisorRegistryTest, LoadGivesEachTypeItsAdvisorAndSaysWhatIsMissing) {
  ModelTypeRegistry types;
  types.Add(std::make_unique<admets::AdmetsModelType>());
  types.Add(std::make_unique<ToyType>());
  std::vector<service::AdvisorRegistry::LoadNote> notes;
  const service::AdvisorRegistry r =
      service::AdvisorRegistry::Load(types, "/nonexistent-safetune-models", &notes);
  ASSERT_EQ(notes.size(), 2u);
  // ADMETS always has an advisor (the artifact-free baselines run); the log says what is missing.
  EXPECT_EQ(notes[0].model_type, "admets");
  EXPECT_TRUE(notes[0].loaded);
  EXPECT_TRUE(notes[0].warning);
  EXPECT_EQ(notes[0].message, "ADMETS models not loaded: suggestions need them");
  ASSERT_NE(r.Find("admets"), nullptr);
  EXPECT_EQ(r.Find("admets")->CheckPolicy("bao", 1.0).status, PolicyCheck::Status::kOk);
  EXPECT_EQ(r.Find("admets")->CheckPolicy("meta", 1.0).status, PolicyCheck::Status::kUnavailable);
  EXPECT_EQ(r.Find("admets")->CheckPolicy("nope", 1.0).status, PolicyCheck::Status::kUnknown);
  // A type that does not override LoadAdvisor has none.
  EXPECT_EQ(notes[1].model_type, "toy");
  EXPECT_FALSE(notes[1].loaded);
  EXPECT_EQ(r.Find("toy"), nullptr);
  const service::Expected<const Advisor*> missing = r.Require("toy");
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code, "models_unavailable");
  EXPECT_EQ(missing.error().kind, service::DomainError::Kind::kUnavailable);
}

}  // namespace
}  // namespace safetune::api
