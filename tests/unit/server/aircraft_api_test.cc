// The aircraft model type through the one API (issue 13 item 4), driven through Api::Handle:
// its documents are the type's, validation names the field and writes nothing, the ask's state
// is the type's business (ADMETS refuses one exactly as before), and meta is refused clearly
// by an advisor without a network (the shipped network: tests/unit/models/aircraft).
// The flight itself (transitions, suggestions, restart) is tests/integration/aircraft.sh.
#include <memory>
#include <string>

#include <gtest/gtest.h>

#include "models/aircraft/aircraft_advisor.h"
#include "server/api/api.h"
#include "server/service/advisor_registry.h"

namespace safetune::api {
namespace {

using nlohmann::json;

// The trim state of the default reference (80 KEAS, 800 ft), near enough for validation.
json TrimState() {
  return {{"tas_fps", 136.7},     {"alpha_deg", 4.75},   {"beta_deg", 0.0},
          {"p_deg_s", 0.0},       {"q_deg_s", 0.0},      {"r_deg_s", 0.0},
          {"phi_deg", 0.0},       {"theta_deg", 4.75},   {"psi_deg", 0.0},
          {"altitude_ft", 800.0}, {"elevator_deg", 1.0}, {"aileron_deg", -0.59},
          {"rudder_deg", 0.0},    {"throttle_pct", 32.7}};
}

class AircraftApiTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string why;
    db_ = store::Database::Open({.path = ":memory:"}, &why);
    ASSERT_TRUE(db_) << why;
    api_ = std::make_unique<Api>(*db_, registry_, metrics_, ApiOptions{.auth = AuthMode::kNone},
                                 service::AdvisorRegistry::Unowned({&advisor_}));
  }
  ApiResponse Call(const std::string& method, const std::string& target,
                   const std::string& body = "") {
    ApiRequest r;
    r.method = method;
    r.target = target;
    r.body = body;
    r.request_id = "req-aircraft";
    if (!body.empty()) r.headers["content-type"] = "application/json";
    return api_->Handle(r);
  }
  static json Body(const ApiResponse& r) { return json::parse(r.body); }
  static json Error(const ApiResponse& r) { return Body(r).at("error"); }
  std::int64_t Rows() {
    store::Database::Lease c = db_->Acquire();
    store::Statement st = c->Prepare(
        "SELECT (SELECT count(*) FROM observations) + (SELECT count(*) FROM suggestions)");
    st.Step();
    return st.Int(0);
  }
  std::string Create(const std::string& extra = "") {
    const ApiResponse r =
        Call("POST", "/v1/sessions",
             R"({"model_type": "aircraft", "subject_id": "gtm-1", "seed": 3)" + extra + "}");
    EXPECT_EQ(r.status, 201) << r.body;
    return r.status == 201 ? Body(r).at("id").get<std::string>() : std::string();
  }

  aircraft::AircraftAdvisor advisor_;
  ModelTypeRegistry registry_ = ModelTypeRegistry::BuiltIn();
  Metrics metrics_;
  std::unique_ptr<store::Database> db_;
  std::unique_ptr<Api> api_;
};

TEST_F(AircraftApiTest, TheSessionHoldsTheTypesNormalizedDocuments) {
  const std::string s =
      Create(R"(, "space": {"horizon": 3}, "safety": {"half_widths": {"phi_deg": 20}})");
  const json got = Body(Call("GET", "/v1/sessions/" + s));
  EXPECT_EQ(got.at("policy"), "uncertainty");
  EXPECT_EQ(got.at("space").at("horizon"), 3);
  EXPECT_EQ(got.at("space").at("hold_steps"), 4);
  EXPECT_EQ(got.at("space").at("control_half_range").at("rudder_deg"), 30.0);
  EXPECT_EQ(got.at("safety").at("half_widths").at("phi_deg"), 20.0);
  EXPECT_EQ(got.at("safety").at("half_widths").at("theta_deg"), 10.0) << "the default kept";
  EXPECT_EQ(got.at("safety").at("epsilon"), 0.05);
  // PATCH merges into the type's document and re-validates it.
  ApiResponse p = Call("PATCH", "/v1/sessions/" + s, R"({"safety": {"max_rate": 0.25}})");
  ASSERT_EQ(p.status, 200) << p.body;
  EXPECT_EQ(Body(p).at("safety").at("max_rate"), 0.25);
  EXPECT_EQ(Body(p).at("safety").at("half_widths").at("phi_deg"), 20.0);
  p = Call("PATCH", "/v1/sessions/" + s, R"({"safety": {"half_widths": {"phi_deg": -1}}})");
  EXPECT_EQ(p.status, 422);
  EXPECT_EQ(Error(p).at("field"), "safety.half_widths.phi_deg");
  p = Call("PATCH", "/v1/sessions/" + s, R"({"safety": {"threshold": 0}})");
  EXPECT_EQ(p.status, 400) << "an ADMETS member is unknown here";
  EXPECT_EQ(Error(p).at("field"), "safety.threshold");
}

// `derived`: what a client needs to draw the flight and cannot compute (the trim the sphere is
// centred on, its L1 radii, the control box), following the session's limits.
TEST_F(AircraftApiTest, TheSessionCarriesTheSphereAndControlBoxItIsJudgedBy) {
  const std::string s = Create(R"(, "safety": {"half_widths": {"phi_deg": 20}, "l1_scale": 2})");
  const json d = Body(Call("GET", "/v1/sessions/" + s)).at("derived");
  ASSERT_TRUE(d.is_object()) << d;
  const json& centre = d.at("sphere").at("centre");
  const json& radius = d.at("sphere").at("radius");
  EXPECT_EQ(centre.size(), 9u);
  EXPECT_EQ(radius.size(), 9u);
  EXPECT_EQ(radius.at("phi_deg"), 40.0) << "l1_scale x half-width";
  EXPECT_EQ(radius.at("theta_deg"), 20.0);
  EXPECT_EQ(centre.at("phi_deg"), 0.0) << "wings level";
  EXPECT_EQ(centre.at("beta_deg"), 0.0);
  EXPECT_NEAR(centre.at("altitude_ft").get<double>(), 800.0, 1e-6);
  EXPECT_NEAR(centre.at("tas_fps").get<double>(), 136.7, 1.0) << "80 KEAS at 800 ft";
  EXPECT_NEAR(radius.at("tas_fps").get<double>(), 2 * 0.2 * centre.at("tas_fps").get<double>(),
              1e-9);
  EXPECT_GT(centre.at("alpha_deg").get<double>(), 0.0);
  EXPECT_EQ(d.at("sphere").at("alpha_max_deg"), 10.0);
  EXPECT_EQ(d.at("sphere").at("norm"), "l1");
  EXPECT_EQ(d.at("hold_seconds"), 0.2);
  for (const char* k : {"elevator_deg", "aileron_deg", "rudder_deg", "throttle_pct"}) {
    const double lo = d.at("control_box").at("lower").at(k),
                 hi = d.at("control_box").at("upper").at(k);
    const double trim = d.at("trim_controls").at(k);
    EXPECT_NEAR(hi - trim, trim - lo, 1e-9) << k;
    EXPECT_NEAR(hi - lo,
                2 * Body(Call("GET", "/v1/sessions/" + s))
                        .at("space")
                        .at("control_half_range")
                        .at(k)
                        .get<double>(),
                1e-9)
        << k;
  }
  // The box is the one tells are validated against: its corner is accepted, beyond it refused.
  const json upper = d.at("control_box").at("upper");
  json tell = {{"setting", {{"steps", {upper, upper}}}},
               {"outcome", {{"states", {TrimState(), TrimState(), TrimState()}}}},
               {"status", "completed"}};
  EXPECT_EQ(Call("POST", "/v1/sessions/" + s + "/observations", tell.dump()).status, 201);
  tell["setting"]["steps"][1]["rudder_deg"] = upper.at("rudder_deg").get<double>() + 0.01;
  const ApiResponse beyond = Call("POST", "/v1/sessions/" + s + "/observations", tell.dump());
  EXPECT_EQ(beyond.status, 422) << beyond.body;
  EXPECT_EQ(Error(beyond).at("field"), "setting.steps[1].rudder_deg");
  // New limits: the radii follow.
  ASSERT_EQ(Call("PATCH", "/v1/sessions/" + s, R"({"safety": {"l1_scale": 3}})").status, 200);
  EXPECT_EQ(
      Body(Call("GET", "/v1/sessions/" + s)).at("derived").at("sphere").at("radius").at("phi_deg"),
      60.0);
}

TEST_F(AircraftApiTest, BadConfigurationsNameTheirField) {
  struct Case {
    const char* extra;
    int status;
    const char* field;
  };
  for (const Case& c : {Case{R"(, "space": {"plant": "linear_747"})", 422, "space.plant"},
                        Case{R"(, "space": {"horizon": 0})", 422, "space.horizon"},
                        Case{R"(, "space": {"amplitude": {}})", 400, "space.amplitude"},
                        Case{R"(, "safety": {"epsilon": 0})", 422, "safety.epsilon"},
                        Case{R"(, "safety": {"max_rate": 3})", 422, "safety.max_rate"},
                        Case{R"(, "policy": "bao")", 422, "policy"}}) {
    const ApiResponse r =
        Call("POST", "/v1/sessions",
             std::string(R"({"model_type": "aircraft", "subject_id": "x")") + c.extra + "}");
    EXPECT_EQ(r.status, c.status) << c.extra << " " << r.body;
    EXPECT_EQ(Error(r).at("field"), c.field) << c.extra;
  }
}

TEST_F(AircraftApiTest, AsksAndTellsNameTheFieldAtFaultAndWriteNothing) {
  const std::string s = Create();
  const std::string ask = "/v1/sessions/" + s + "/suggestions";
  const std::string tell = "/v1/sessions/" + s + "/observations";
  struct Case {
    std::string target, body;
    int status;
    std::string field;
  };
  json state = TrimState();
  json no_alpha = state;
  no_alpha.erase("alpha_deg");
  json extra = state;
  extra["gamma_deg"] = 1.0;
  json text = state;
  text["phi_deg"] = "level";
  const json step = {
      {"elevator_deg", 1.0}, {"aileron_deg", -0.59}, {"rudder_deg", 0.0}, {"throttle_pct", 32.7}};
  json unknown_control = step;
  unknown_control["flaps_deg"] = 5.0;
  json out_of_range = step;
  out_of_range["rudder_deg"] = 31.0;  // trim ~0 + half range 30
  auto tell_body = [&](const json& steps, const json& states) {
    return json{
        {"setting", {{"steps", steps}}}, {"outcome", {{"states", states}}}, {"status", "completed"}}
        .dump();
  };
  const Case cases[] = {
      {ask, "{}", 400, "state"},
      {ask, json{{"state", no_alpha}}.dump(), 400, "state.alpha_deg"},
      {ask, json{{"state", extra}}.dump(), 400, "state.gamma_deg"},
      {ask, json{{"state", text}}.dump(), 400, "state.phi_deg"},
      {ask, json{{"state", json::array({1, 2})}}.dump(), 400, "state"},
      {tell, tell_body(json::array({step}), {state, state, state}), 422, "setting.steps"},
      {tell, tell_body({step, unknown_control}, {state, state, state}), 400,
       "setting.steps[1].flaps_deg"},
      {tell, tell_body({out_of_range, step}, {state, state, state}), 422,
       "setting.steps[0].rudder_deg"},
      {tell, tell_body({step, step}, {state, state}), 422, "outcome.states"},
      {tell, tell_body({step, step}, {state, no_alpha, state}), 400, "outcome.states[1].alpha_deg"},
  };
  for (const Case& c : cases) {
    const ApiResponse r = Call("POST", c.target, c.body);
    EXPECT_EQ(r.status, c.status) << c.body << "\n" << r.body;
    EXPECT_EQ(Error(r).at("field"), c.field) << c.body;
  }
  EXPECT_EQ(Rows(), 0);
  // A well-formed tell is stored; with too few transitions the ask says so (422, nothing stored).
  ASSERT_EQ(Call("POST", tell, tell_body({step, step}, {state, state, state})).status, 201);
  const ApiResponse r = Call("POST", ask, json{{"state", state}}.dump());
  EXPECT_EQ(r.status, 422) << r.body;
  EXPECT_EQ(Error(r).at("code"), "model_failure");
  EXPECT_NE(Error(r).at("message").get<std::string>().find("too few transitions"),
            std::string::npos)
      << r.body;
  EXPECT_EQ(Rows(), 1);
}

TEST_F(AircraftApiTest, MetaIsRefusedClearlyWithoutANetwork) {
  const std::string s = Create(R"(, "policy": "meta")");
  const ApiResponse r =
      Call("POST", "/v1/sessions/" + s + "/suggestions", json{{"state", TrimState()}}.dump());
  EXPECT_EQ(r.status, 503) << r.body;
  EXPECT_EQ(Error(r).at("code"), "policy_unavailable");
  EXPECT_NE(Error(r).at("message").get<std::string>().find("acquisition network"),
            std::string::npos);
  EXPECT_EQ(Rows(), 0);
  // The posterior and replays are ADMETS's: the aircraft has none (422 naming model_type).
  const ApiResponse post = Call("GET", "/v1/sessions/" + s + "/posterior");
  EXPECT_EQ(post.status, 422) << post.body;
  EXPECT_EQ(Error(post).at("field"), "model_type");
}

// The ask's state is the model type's: ADMETS takes none and refuses one with the error it always
// gave (400 unknown_field 'state').
TEST_F(AircraftApiTest, AnAdmetsAskRefusesAStateAsBefore) {
  const ApiResponse c =
      Call("POST", "/v1/sessions", R"({"model_type": "admets", "subject_id": "rat"})");
  ASSERT_EQ(c.status, 201);
  const ApiResponse r =
      Call("POST", "/v1/sessions/" + Body(c).at("id").get<std::string>() + "/suggestions",
           R"({"state": {"x": 1}})");
  EXPECT_EQ(r.status, 400) << r.body;
  EXPECT_EQ(Error(r).at("code"), "unknown_field");
  EXPECT_EQ(Error(r).at("message"), "unknown field 'state'");
  EXPECT_EQ(Error(r).at("field"), "state");
}

}  // namespace
}  // namespace safetune::api
