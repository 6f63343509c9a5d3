// The v1 handlers, driven through Api::Handle without sockets.
#include "server/api/api.h"

#include <sqlite3.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <future>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "server/cli/token_issuer.h"
#include "server/log.h"
#include "server/store/repository.h"
#include "tests/unit/server/faulty_vfs.h"
#include "tests/unit/server/test_postgres.h"

namespace safetune::api {
namespace {

using nlohmann::json;

// Every ApiTest runs on both backends: SQLite in memory and a fresh database on the test
// PostgreSQL (test_postgres.h), there with one pooled connection too, as ":memory:" has.
class ApiTest : public testing::BackendTest {
 protected:
  void SetUp() override {
    testing::BackendTest::SetUp();
    if (IsSkipped() || HasFatalFailure()) return;
    std::string why;
    db_ = store::Database::Open({.path = target(), .connections = 1}, &why);
    ASSERT_TRUE(db_) << why;
    api_ = std::make_unique<Api>(*db_, registry_, metrics_, ApiOptions{});
    alice_ = cli::IssueToken(*db_, "alice", &why).value();
    bob_ = cli::IssueToken(*db_, "bob", &why).value();
  }

  ApiResponse Call(const std::string& method, const std::string& target,
                   const std::string& body = "", const std::string& token = "",
                   std::map<std::string, std::string> headers = {}) {
    ApiRequest r;
    r.method = method;
    r.target = target;
    r.body = body;
    r.request_id = "req-test";
    r.headers = std::move(headers);
    if (!body.empty() && !r.headers.count("content-type"))
      r.headers["content-type"] = "application/json";
    r.headers["authorization"] = "Bearer " + (token.empty() ? alice_ : token);
    return api_->Handle(r);
  }
  static json Body(const ApiResponse& r) { return json::parse(r.body); }
  static std::string Code(const ApiResponse& r) { return Body(r).at("error").at("code"); }
  static std::string Field(const ApiResponse& r) { return Body(r).at("error").value("field", ""); }
  static std::string HeaderOf(const ApiResponse& r, const std::string& name) {
    for (const auto& [k, v] : r.headers) {
      if (k == name) return v;
    }
    return "";
  }

  std::string CreateSession(const std::string& extra = "") {
    ApiResponse r = Call("POST", "/v1/sessions",
                         R"({"model_type": "admets", "subject_id": "rat1")" + extra + "}");
    EXPECT_EQ(r.status, 201) << r.body;
    return Body(r).at("id");
  }
  std::int64_t Count(const std::string& table) {
    EXPECT_TRUE(api_->FlushAccessRecords());  // the read audits are written in the background
    store::Database::Lease c = db_->Acquire();
    store::Statement st = c->Prepare("SELECT count(*) FROM " + table);
    st.Step();
    return st.Int(0);
  }

  ModelTypeRegistry registry_ = ModelTypeRegistry::BuiltIn();
  Metrics metrics_;
  std::unique_ptr<store::Database> db_;
  std::unique_ptr<Api> api_;
  std::string alice_;
  std::string bob_;
};

INSTANTIATE_TEST_SUITE_P(Backends, ApiTest, testing::BothBackends(), testing::BackendName);

TEST_P(ApiTest, ModelTypesListAdmetsWithSchemaAndDefaults) {
  ApiResponse r = Call("GET", "/v1/model-types");
  ASSERT_EQ(r.status, 200);
  const json items = Body(r).at("items");
  ASSERT_EQ(items.size(), 2u);
  EXPECT_EQ(items[0].at("name"), "admets");
  EXPECT_EQ(items[0].at("space").at("amplitude").at("max").at("default"), 4.0);
  // The second model type (issue 13): its defaults and its policies.
  EXPECT_EQ(items[1].at("name"), "aircraft");
  EXPECT_EQ(items[1].at("space").at("plant").at("default"), "gtm_t2");
  EXPECT_EQ(items[1].at("safety").at("epsilon").at("default"), 0.05);
  EXPECT_EQ(items[1].at("default_policy"), "uncertainty");
}

// The console's create form offers the policies the API lists, for every model type alike.
TEST_P(ApiTest, EveryModelTypeListsItsPoliciesAndDefault) {
  const json items = Body(Call("GET", "/v1/model-types")).at("items");
  ASSERT_FALSE(items.empty());
  for (const json& t : items) {
    const ModelType* type = registry_.Find(t.at("name").get<std::string>());
    ASSERT_NE(type, nullptr);
    EXPECT_EQ(t.at("policies").get<std::vector<std::string>>(), type->PolicyNames())
        << t.at("name");
    EXPECT_EQ(t.at("default_policy"), type->DefaultPolicy()) << t.at("name");
  }
  const json admets = *std::find_if(items.begin(), items.end(),
                                    [](const json& t) { return t.at("name") == "admets"; });
  EXPECT_EQ(admets.at("default_policy"), "meta");
  EXPECT_NE(std::find(admets.at("policies").begin(), admets.at("policies").end(), "bao"),
            admets.at("policies").end());
  // An ADMETS session derives nothing beyond its configuration.
  EXPECT_TRUE(Body(Call("GET", "/v1/sessions/" + CreateSession())).at("derived").is_null());
}

TEST_P(ApiTest, CreateFillsDefaultsAndGetReturnsTheSameResource) {
  ApiResponse r = Call("POST", "/v1/sessions",
                       R"({"model_type": "admets", "subject_id": "rat1", "seed": 7,
                           "safety": {"epsilon": 0.1, "hard_max": 3.0}})");
  ASSERT_EQ(r.status, 201) << r.body;
  const json s = Body(r);
  EXPECT_EQ(s.at("safety").at("epsilon"), 0.1);
  EXPECT_EQ(s.at("safety").at("hard_max"), 3.0);
  EXPECT_EQ(s.at("safety").at("max_step"), 1.0);
  EXPECT_EQ(s.at("safety").at("threshold"), 0.0);
  EXPECT_EQ(s.at("seed"), 7);
  EXPECT_EQ(s.at("state"), "active");
  ApiResponse g = Call("GET", "/v1/sessions/" + s.at("id").get<std::string>());
  ASSERT_EQ(g.status, 200);
  EXPECT_EQ(Body(g), s);
  EXPECT_EQ(Count("audit_log"), 4)
      << "two token.create entries, one session.create and the GET's session.read";
}

TEST_P(ApiTest, GetOrCreateByName) {
  const std::string body = R"({"model_type": "admets", "subject_id": "rat1", "name": "r1-a"})";
  ApiResponse first = Call("POST", "/v1/sessions", body);
  ASSERT_EQ(first.status, 201);
  ApiResponse again = Call("POST", "/v1/sessions", body);
  EXPECT_EQ(again.status, 200);
  EXPECT_EQ(Body(again).at("id"), Body(first).at("id"));
  ApiResponse different = Call("POST", "/v1/sessions",
                               R"({"model_type": "admets", "subject_id": "rat2", "name": "r1-a"})");
  EXPECT_EQ(different.status, 409);
  EXPECT_EQ(Code(different), "name_conflict");
  ApiResponse other_principal = Call("POST", "/v1/sessions", body, bob_);
  EXPECT_EQ(other_principal.status, 201) << "names are per principal";
  EXPECT_EQ(Count("sessions"), 2);
}

TEST_P(ApiTest, CreateValidatesEveryFieldAndWritesNothingOnFailure) {
  struct Case {
    std::string body;
    int status;
    std::string field;
  };
  const std::vector<Case> cases = {
      {R"({"subject_id": "r"})", 400, "model_type"},
      {R"({"model_type": "admets"})", 400, "subject_id"},
      {R"({"model_type": 5, "subject_id": "r"})", 400, "model_type"},
      {R"({"model_type": "admets", "subject_id": "r", "colour": 1})", 400, "colour"},
      {R"({"model_type": "nope", "subject_id": "r"})", 422, "model_type"},
      {R"({"model_type": "admets", "subject_id": "r", "seed": 1.5})", 400, "seed"},
      {R"({"model_type": "admets", "subject_id": "r", "seed": -1})", 422, "seed"},
      {R"({"model_type": "admets", "subject_id": "r", "safety": {"epsilon": 0.7}})", 422,
       "safety.epsilon"},
      {R"({"model_type": "admets", "subject_id": "r", "safety": {"epsilon": 0}})", 422,
       "safety.epsilon"},
      {R"({"model_type": "admets", "subject_id": "r", "safety": {"epsilon": "0.1"}})", 400,
       "safety.epsilon"},
      {R"({"model_type": "admets", "subject_id": "r", "safety": {"hard_max": 9}})", 422,
       "safety.hard_max"},
      {R"({"model_type": "admets", "subject_id": "r", "safety": {"max_step": 0}})", 422,
       "safety.max_step"},
      {R"({"model_type": "admets", "subject_id": "r", "safety": {"eps": 0.1}})", 400, "safety.eps"},
      {R"({"model_type": "admets", "subject_id": "r", "space": {"amplitude": {"min": 3, "max": 2}}})",
       422, "space.amplitude.max"},
      {R"({"model_type": "admets", "subject_id": "r", "space": {"amplitude": {"step": 0.00001}}})",
       422, "space.amplitude.step"},
      {R"({"model_type": "admets", "subject_id": "r", "lambda": -1})", 422, "lambda"},
      {R"({"model_type": "admets", "subject_id": "r", "lambda": 1e999})", 400, ""},
      {R"({"model_type": "admets", "subject_id": "r", "lambda": -1e999})", 400, ""},
      {R"({"model_type": "admets", "subject_id": ""})", 422, "subject_id"},
  };
  for (const Case& c : cases) {
    ApiResponse r = Call("POST", "/v1/sessions", c.body);
    EXPECT_EQ(r.status, c.status) << c.body << " -> " << r.body;
    if (!c.field.empty()) {
      EXPECT_EQ(Field(r), c.field) << c.body;
    }
    EXPECT_TRUE(Body(r).at("error").contains("message"));
  }
  EXPECT_EQ(Count("sessions"), 0);
  EXPECT_EQ(Count("audit_log"), 2) << "only the two token.create entries";
}

TEST_P(ApiTest, ListFiltersBySubjectAndPaginates) {
  for (int i = 0; i < 5; ++i) CreateSession();
  CreateSession();
  Call("POST", "/v1/sessions", R"({"model_type": "admets", "subject_id": "rat9"})");
  std::vector<std::string> ids;
  std::string token;
  for (int page = 0; page < 10; ++page) {
    std::string target = "/v1/sessions?subject=rat1&page_size=4";
    if (!token.empty()) target += "&page_token=" + token;
    ApiResponse r = Call("GET", target);
    ASSERT_EQ(r.status, 200) << r.body;
    const json b = Body(r);
    for (const json& s : b.at("items")) {
      EXPECT_EQ(s.at("subject_id"), "rat1");
      ids.push_back(s.at("id"));
    }
    if (b.at("next_page_token").is_null()) break;
    token = b.at("next_page_token");
  }
  EXPECT_EQ(ids.size(), 6u);
  EXPECT_EQ(Call("GET", "/v1/sessions?page_size=0").status, 400);
  EXPECT_EQ(Call("GET", "/v1/sessions?page_size=500").status, 400);
  EXPECT_EQ(Call("GET", "/v1/sessions?page_token=zz").status, 400);
  EXPECT_EQ(Call("GET", "/v1/sessions?colour=red").status, 400);
  EXPECT_EQ(Body(Call("GET", "/v1/sessions", "", bob_)).at("items").size(), 0u);
}

// Found by fuzz_page_token: "s:9223372036854775809" overflowed the position (signed overflow,
// UB; in practice a negative position that listed from the start) and "s:01" was accepted though
// the server never writes a leading zero. Both are now 400 invalid_page_token.
TEST_P(ApiTest, PageTokensThisServerNeverIssuedAreRefused) {
  CreateSession();
  for (const char* hex : {"733a39323233333732303336383534373735383039",  // s:9223372036854775809
                          "733a3031"}) {                                 // s:01
    ApiResponse r = Call("GET", std::string("/v1/sessions?page_token=") + hex);
    EXPECT_EQ(r.status, 400) << hex << " " << r.body;
    if (r.status == 400) {
      EXPECT_EQ(Code(r), "invalid_page_token");
    }
  }
}

TEST_P(ApiTest, AuthenticationAndOwnership) {
  const std::string id = CreateSession();
  ApiRequest r;
  r.method = "GET";
  r.target = "/v1/sessions/" + id;
  EXPECT_EQ(api_->Handle(r).status, 401);
  r.headers["authorization"] = "Bearer st_0000000000000000_" + std::string(64, '0');
  ApiResponse wrong = api_->Handle(r);
  EXPECT_EQ(wrong.status, 401);
  EXPECT_EQ(Code(wrong), "unauthenticated");
  r.headers["authorization"] = "Basic dXNlcjpwYXNz";
  EXPECT_EQ(api_->Handle(r).status, 401);
  // Right id, wrong secret.
  std::string forged = alice_;
  forged.back() = forged.back() == '0' ? '1' : '0';
  EXPECT_EQ(Call("GET", "/v1/sessions/" + id, "", forged).status, 401);
  EXPECT_EQ(Call("GET", "/v1/sessions/" + id, "", bob_).status, 404);
  EXPECT_EQ(
      Call("POST", "/v1/sessions/" + id + "/observations",
           R"({"setting": {"amplitude": 1}, "outcome": {"ds": 0.1}, "status": "completed"})", bob_)
          .status,
      404);
  EXPECT_EQ(Count("observations"), 0);
  r.target = "/healthz";
  r.headers.clear();
  EXPECT_EQ(api_->Handle(r).status, 200) << "health needs no token";
}

TEST_P(ApiTest, ObservationsAreIdempotentByKey) {
  const std::string id = CreateSession();
  const std::string obs =
      R"({"setting": {"amplitude": 0.5}, "outcome": {"ds": 0.3}, "status": "completed"})";
  const std::string target = "/v1/sessions/" + id + "/observations";
  ApiResponse first = Call("POST", target, obs, "", {{"idempotency-key", "k-1"}});
  ASSERT_EQ(first.status, 201) << first.body;
  ApiResponse repeat = Call("POST", target, obs, "", {{"idempotency-key", "k-1"}});
  EXPECT_EQ(repeat.status, 200);
  EXPECT_EQ(Body(repeat), Body(first));
  ApiResponse conflict =
      Call("POST", target,
           R"({"setting": {"amplitude": 0.6}, "outcome": {"ds": 0.3}, "status": "completed"})", "",
           {{"idempotency-key", "k-1"}});
  EXPECT_EQ(conflict.status, 409);
  EXPECT_EQ(Code(conflict), "idempotency_conflict");
  EXPECT_EQ(Call("POST", target, obs, "", {{"idempotency-key", std::string(200, 'k')}}).status,
            400);
  ApiResponse second = Call("POST", target, obs);
  EXPECT_EQ(second.status, 201);
  EXPECT_EQ(Body(second).at("seq"), 2);
  EXPECT_EQ(Count("observations"), 2);
  EXPECT_EQ(Body(Call("GET", "/v1/sessions/" + id)).at("observation_count"), 2);
}

TEST_P(ApiTest, ObservationValidation) {
  const std::string id = CreateSession(R"(, "space": {"amplitude": {"max": 3}})");
  const std::string target = "/v1/sessions/" + id + "/observations";
  struct Case {
    std::string body;
    int status;
    std::string field;
  };
  const std::vector<Case> cases = {
      {R"({"setting": {"amplitude": 0.5}, "outcome": {"ds": 0.3}})", 400, "status"},
      {R"({"setting": {"amplitude": 0.5}, "outcome": {"ds": 0.3}, "status": "done"})", 422,
       "status"},
      {R"({"outcome": {"ds": 0.3}, "status": "completed"})", 400, "setting"},
      {R"({"setting": {"amplitude": 0.5}, "status": "completed"})", 400, "outcome"},
      {R"({"setting": {"amplitude": 0.5}, "status": "adverse"})", 400, "outcome"},
      {R"({"setting": {"amplitude": 0.5}, "outcome": {"ds": 0.3}, "status": "failed"})", 422,
       "outcome"},
      {R"({"setting": {"amplitude": 3.5}, "outcome": {"ds": 0.3}, "status": "completed"})", 422,
       "setting.amplitude"},
      {R"({"setting": {"amplitude": "1"}, "outcome": {"ds": 0.3}, "status": "completed"})", 400,
       "setting.amplitude"},
      {R"({"setting": {"volts": 1}, "outcome": {"ds": 0.3}, "status": "completed"})", 400,
       "setting.volts"},
      {R"({"setting": {"amplitude": 1}, "outcome": {"ds": 1.5}, "status": "completed"})", 422,
       "outcome.ds"},
      {R"({"setting": {"amplitude": 1}, "outcome": {"ds": 0.1}, "status": "completed", "suggestion_id": "sug_x"})",
       422, "suggestion_id"},
      {R"({"setting": {"amplitude": 1}, "outcome": {"ds": 0.1}, "status": "completed", "note": 1})",
       400, "note"},
  };
  for (const Case& c : cases) {
    ApiResponse r = Call("POST", target, c.body);
    EXPECT_EQ(r.status, c.status) << c.body << " -> " << r.body;
    EXPECT_EQ(Field(r), c.field) << c.body;
  }
  EXPECT_EQ(Count("observations"), 0);
  EXPECT_EQ(Call("POST", target, R"({"setting": {"amplitude": 1}, "status": "aborted"})").status,
            201);
  EXPECT_EQ(
      Call("POST", target, R"({"setting": {"amplitude": 1}, "outcome": null, "status": "failed"})")
          .status,
      201);
  EXPECT_EQ(Call("POST", target,
                 R"({"setting": {"amplitude": 2.9}, "outcome": {"ds": -0.4}, "status": "adverse"})")
                .status,
            201);
}

TEST_P(ApiTest, ObservationListPaginatesInOrder) {
  const std::string id = CreateSession();
  const std::string target = "/v1/sessions/" + id + "/observations";
  for (int i = 0; i < 7; ++i) {
    ASSERT_EQ(Call("POST", target,
                   R"({"setting": {"amplitude": )" + std::to_string(0.1 * i) +
                       R"(}, "outcome": {"ds": 0.1}, "status": "completed"})")
                  .status,
              201);
  }
  std::vector<int> seqs;
  std::string token;
  do {
    ApiResponse r =
        Call("GET", target + "?page_size=3" + (token.empty() ? "" : "&page_token=" + token));
    ASSERT_EQ(r.status, 200);
    const json page = Body(r);
    for (const json& o : page.at("items")) seqs.push_back(o.at("seq"));
    const json next = page.at("next_page_token");
    token = next.is_null() ? "" : next.get<std::string>();
  } while (!token.empty());
  EXPECT_EQ(seqs, (std::vector<int>{1, 2, 3, 4, 5, 6, 7}));
  // A session page token is not an observation page token.
  for (int i = 0; i < 3; ++i) CreateSession();
  const json sessions = Body(Call("GET", "/v1/sessions?page_size=1"));
  EXPECT_EQ(Call("GET", target + "?page_token=" + sessions.at("next_page_token").get<std::string>())
                .status,
            400);
}

TEST_P(ApiTest, PatchChangesLimitsWithAnAuditEntryAndArchiveFreezesTheSession) {
  const std::string id = CreateSession();
  ApiResponse p =
      Call("PATCH", "/v1/sessions/" + id, R"({"safety": {"epsilon": 0.2, "max_step": 0.5}})");
  ASSERT_EQ(p.status, 200) << p.body;
  EXPECT_EQ(Body(p).at("safety").at("epsilon"), 0.2);
  EXPECT_EQ(Body(p).at("safety").at("max_step"), 0.5);
  EXPECT_EQ(Body(Call("GET", "/v1/sessions/" + id)).at("safety").at("epsilon"), 0.2);
  const std::int64_t audits = Count("audit_log WHERE action NOT LIKE '%.read'");
  ApiResponse bad = Call("PATCH", "/v1/sessions/" + id, R"({"safety": {"epsilon": 0.9}})");
  EXPECT_EQ(bad.status, 422);
  EXPECT_EQ(Field(bad), "safety.epsilon");
  EXPECT_EQ(Call("PATCH", "/v1/sessions/" + id, R"({"lambda": 2})").status, 400);
  EXPECT_EQ(Call("PATCH", "/v1/sessions/" + id, R"({})").status, 400);
  EXPECT_EQ(Body(Call("GET", "/v1/sessions/" + id)).at("safety").at("epsilon"), 0.2);
  EXPECT_EQ(Count("audit_log WHERE action NOT LIKE '%.read'"), audits) << "refused PATCHes";

  ApiResponse a = Call("POST", "/v1/sessions/" + id + "/archive");
  ASSERT_EQ(a.status, 200) << a.body;
  EXPECT_EQ(Body(a).at("state"), "archived");
  EXPECT_EQ(Call("POST", "/v1/sessions/" + id + "/archive").status, 200)
      << "archiving is idempotent";
  EXPECT_EQ(Code(Call("PATCH", "/v1/sessions/" + id, R"({"safety": {"epsilon": 0.1}})")),
            "session_archived");
  ApiResponse obs =
      Call("POST", "/v1/sessions/" + id + "/observations",
           R"({"setting": {"amplitude": 1}, "outcome": {"ds": 0.1}, "status": "completed"})");
  EXPECT_EQ(obs.status, 409);
  EXPECT_EQ(Code(obs), "session_archived");
}

// Declared-safe settings (issue 11): set at creation, replaced by PATCH with the whole spec
// before and after in the audit log, validated with field paths; nothing is written on failure.
TEST_P(ApiTest, DeclaredSafeSettingsAreSetAtCreationAndPatchedWithAnAuditEntry) {
  ApiResponse r = Call("POST", "/v1/sessions", R"({"model_type": "admets", "subject_id": "rat1"})");
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(Body(r).at("safety").at("safe_settings"), json::parse("[0.0, 0.5, 1.0]"));
  EXPECT_EQ(Body(r).at("safety").at("safe_below"), json(nullptr));
  const std::string id =
      CreateSession(R"(, "safety": {"safe_settings": [1, 0.5], "safe_below": 0.25})");
  const json created = Body(Call("GET", "/v1/sessions/" + id));
  EXPECT_EQ(created.at("safety").at("safe_settings"), json::parse("[0.5, 1.0]"));
  EXPECT_EQ(created.at("safety").at("safe_below"), 0.25);

  ApiResponse p = Call("PATCH", "/v1/sessions/" + id,
                       R"({"safety": {"safe_settings": [0, 0.75], "safe_below": null}})");
  ASSERT_EQ(p.status, 200) << p.body;
  EXPECT_EQ(Body(p).at("safety").at("safe_settings"), json::parse("[0.0, 0.75]"));
  EXPECT_EQ(Body(p).at("safety").at("safe_below"), json(nullptr));
  EXPECT_EQ(Body(p).at("safety").at("epsilon"), 0.05) << "other members are kept";
  {
    store::Database::Lease c = db_->Acquire();
    store::Statement st =
        c->Prepare("SELECT detail FROM audit_log WHERE action = 'session.patch' AND resource = ?1");
    st.Bind(1, id);
    ASSERT_TRUE(st.Step());
    const json detail = json::parse(st.Text(0));
    EXPECT_EQ(detail.at("before").at("safe_settings"), json::parse("[0.5, 1.0]"));
    EXPECT_EQ(detail.at("before").at("safe_below"), 0.25);
    EXPECT_EQ(detail.at("after").at("safe_settings"), json::parse("[0.0, 0.75]"));
    EXPECT_EQ(detail.at("after").at("safe_below"), json(nullptr));
  }

  const std::int64_t audits = Count("audit_log");
  ApiResponse bad =
      Call("PATCH", "/v1/sessions/" + id, R"({"safety": {"safe_settings": [0.5, 0.61]}})");
  EXPECT_EQ(bad.status, 422) << bad.body;
  EXPECT_EQ(Field(bad), "safety.safe_settings[1]");
  EXPECT_NE(Body(bad).at("error").at("message").get<std::string>().find("must be a grid point"),
            std::string::npos);
  bad = Call("PATCH", "/v1/sessions/" + id, R"({"safety": {"safe_settings": "0.5"}})");
  EXPECT_EQ(bad.status, 400);
  EXPECT_EQ(Field(bad), "safety.safe_settings");
  bad = Call("PATCH", "/v1/sessions/" + id, R"({"safety": {"safe_below": 9}})");
  EXPECT_EQ(bad.status, 422);
  EXPECT_EQ(Field(bad), "safety.safe_below");
  EXPECT_EQ(Count("audit_log"), audits);
  EXPECT_EQ(Body(Call("GET", "/v1/sessions/" + id)).at("safety").at("safe_settings"),
            json::parse("[0.0, 0.75]"));

  // Create validates the same way and writes nothing on failure.
  const std::int64_t sessions = Count("sessions");
  bad = Call("POST", "/v1/sessions",
             R"({"model_type": "admets", "subject_id": "rat1", "safety": {"safe_settings": [5]}})");
  EXPECT_EQ(bad.status, 422);
  EXPECT_EQ(Field(bad), "safety.safe_settings[0]");
  EXPECT_EQ(Count("sessions"), sessions);
}

// A session stored before declared-safe settings existed keeps declaring nothing, and is shown
// with the members present.
TEST_P(ApiTest, ASessionStoredWithoutDeclaredSafeSettingsDeclaresNone) {
  const std::string id = CreateSession();
  {
    store::Database::Lease c = db_->Acquire();
    store::Statement st = c->Prepare("UPDATE sessions SET safety = ?1 WHERE id = ?2");
    st.Bind(1, R"({"threshold": 0, "epsilon": 0.05, "hard_max": 4, "max_step": 1})");
    st.Bind(2, id);
    st.Run();
  }
  const json s = Body(Call("GET", "/v1/sessions/" + id));
  EXPECT_EQ(s.at("safety").at("safe_settings"), json::array());
  EXPECT_EQ(s.at("safety").at("safe_below"), json(nullptr));
  ApiResponse p = Call("PATCH", "/v1/sessions/" + id, R"({"safety": {"safe_settings": [0.5]}})");
  ASSERT_EQ(p.status, 200) << p.body;
  EXPECT_EQ(Body(p).at("safety").at("safe_settings"), json::parse("[0.5]"));
}

TEST_P(ApiTest, TransportLevelErrors) {
  EXPECT_EQ(Call("GET", "/v1/nothing").status, 404);
  ApiResponse m = Call("DELETE", "/v1/sessions");
  EXPECT_EQ(m.status, 405);
  bool has_allow = false;
  for (const auto& [k, v] : m.headers) has_allow |= k == "Allow" && v == "GET, POST";
  EXPECT_TRUE(has_allow);
  ApiResponse media = Call("POST", "/v1/sessions", R"({"model_type": "admets", "subject_id": "r"})",
                           "", {{"content-type", "text/plain"}});
  EXPECT_EQ(media.status, 415);
  EXPECT_EQ(Call("POST", "/v1/sessions", R"({"model_type": "admets", "subject_id": "r"})", "",
                 {{"content-type", "Application/JSON; charset=utf-8"}})
                .status,
            201);
  ApiResponse malformed = Call("POST", "/v1/sessions", "{not json");
  EXPECT_EQ(malformed.status, 400);
  EXPECT_EQ(Code(malformed), "invalid_json");
  EXPECT_EQ(Body(malformed).at("error").at("request_id"), "req-test");
  bool echoed = false;
  for (const auto& [k, v] : malformed.headers) echoed |= k == "X-Request-Id" && v == "req-test";
  EXPECT_TRUE(echoed);
}

// Regression (issue 14, critical): one unauthenticated request with a non-UTF-8 byte killed the
// server: the 404 message echoed the target and the strict dump() threw inside Handle's catch.
// Every such request is now a 400 invalid_encoding whose body is valid JSON, and nothing is
// written.
TEST_P(ApiTest, NonUtf8BytesAnywhereAreA400NeverACrash) {
  auto anonymous = [&](const std::string& method, const std::string& target,
                       const std::string& body = "") {
    ApiRequest r;
    r.method = method;
    r.target = target;
    r.body = body;
    r.request_id = "rid";
    if (!body.empty()) r.headers["content-type"] = "application/json";
    return api_->Handle(r);
  };
  for (const std::string& target :
       {std::string("/\xff"), std::string("/v1/sessions/\xff"), std::string("/v1/sessions?\xff=1"),
        std::string("/healthz\xc3")}) {
    const ApiResponse r = anonymous("GET", target);
    EXPECT_EQ(r.status, 400) << r.body;
    EXPECT_EQ(Code(r), "invalid_encoding");
  }
  for (const std::string& target :
       {std::string("/v1/sessions?%FF=1"), std::string("/v1/sessions?subject=%C3"),
        std::string("/v1/nothing?x=%ED%A0%80")}) {
    const ApiResponse r = Call("GET", target);
    EXPECT_EQ(r.status, 400) << target;
    EXPECT_EQ(Code(r), "invalid_encoding") << target;
  }
  // Bodies and keys with 0xFF: a 400 that serializes, for anonymous and authenticated callers.
  const std::int64_t sessions = Count("sessions");
  for (const std::string& body :
       {std::string("{\"model_type\": \"admets\", \"subject_id\": \"\xff\"}"),
        std::string("{\"\xff\": 1}")}) {
    const ApiResponse r = Call("POST", "/v1/sessions", body);
    EXPECT_EQ(r.status, 400);
    EXPECT_EQ(Code(r), "invalid_json");
    EXPECT_EQ(anonymous("POST", "/v1/sessions", body).status, 401);
  }
  // A replay's subject in a CSV body.
  const ApiResponse csv =
      Call("POST", "/v1/replays?subject=r&policy=bao", "subject,amplitude,ds\n\xff,1,0.1\n", "",
           {{"content-type", "text/csv"}});
  EXPECT_EQ(csv.status, 400);
  EXPECT_EQ(Code(csv), "invalid_encoding");
  EXPECT_EQ(Count("sessions"), sessions);
}

TEST_P(ApiTest, DeepAndDuplicateJsonIsRefusedOnEveryJsonRoute) {
  const std::string id = CreateSession();
  const std::string deep = "{\"a\":" + std::string(50'000, '[') + std::string(50'000, ']') + "}";
  for (const std::string& target :
       {std::string("/v1/sessions"), "/v1/sessions/" + id + "/observations",
        "/v1/sessions/" + id + "/suggestions", std::string("/v1/replays")}) {
    const ApiResponse r = Call("POST", target, deep);
    EXPECT_EQ(r.status, 400) << target;
    EXPECT_EQ(Code(r), "json_too_deep") << target;
  }
  EXPECT_EQ(Code(Call("PATCH", "/v1/sessions/" + id, deep)), "json_too_deep");
  const ApiResponse dup = Call("POST", "/v1/sessions",
                               R"({"model_type": "admets", "subject_id": "r", "subject_id": "s"})");
  EXPECT_EQ(dup.status, 400);
  EXPECT_EQ(Code(dup), "duplicate_key");
  EXPECT_EQ(Field(dup), "subject_id");
}

TEST_P(ApiTest, SubjectIdsFollowTheContractsUnicodeRules) {
  auto create = [&](const std::string& subject) {
    return Call("POST", "/v1/sessions",
                json{{"model_type", "admets"}, {"subject_id", subject}}.dump());
  };
  EXPECT_EQ(create("Ratte M\xc3\xbcller").status, 201);
  for (const std::string& bad : {std::string("rat\xc2\x85"),
                                 std::string("rat\xe2\x80\xae"
                                             "70"),
                                 std::string("\xe2\x80\x8b"), std::string(" ")}) {
    const ApiResponse r = create(bad);
    EXPECT_EQ(r.status, 422) << r.body;
    EXPECT_EQ(Field(r), "subject_id");
  }
  std::string long_chars;
  for (int i = 0; i < 128; ++i) long_chars += "\xc3\xbc";  // 128 characters, 256 bytes
  EXPECT_EQ(create(long_chars).status, 201);
  EXPECT_EQ(create(long_chars + "u").status, 422);
}

TEST_P(ApiTest, NestedFieldErrorsCarryTheSameCodesAsTopLevelOnes) {
  const std::string base = R"({"model_type": "admets", "subject_id": "r", )";
  EXPECT_EQ(Code(Call("POST", "/v1/sessions", base + R"("safety": {"eps": 0.1}})")),
            "unknown_field");
  EXPECT_EQ(Code(Call("POST", "/v1/sessions", base + R"("safety": {"epsilon": "x"}})")),
            "invalid_type");
  EXPECT_EQ(Code(Call("POST", "/v1/sessions", base + R"("space": 3})")), "invalid_type");
  EXPECT_EQ(Code(Call("POST", "/v1/sessions", base + R"("safety": {"epsilon": 0.9}})")),
            "invalid_value");
  const std::string id = CreateSession();
  EXPECT_EQ(Code(Call("POST", "/v1/sessions/" + id + "/observations",
                      R"({"setting": {}, "outcome": {"ds": 0.1}, "status": "completed"})")),
            "missing_field");
}

TEST_P(ApiTest, AnonymousCallersGet401BeforeAnyBodyCheck) {
  ApiRequest r;
  r.method = "POST";
  r.target = "/v1/sessions";
  r.body = "not json at all";
  r.headers["content-type"] = "text/plain";
  EXPECT_EQ(api_->Handle(r).status, 401);
}

TEST_P(ApiTest, MetricLabelsStayBounded) {
  Call("FOO1", "/v1/sessions");
  Call("BAR2", "/nowhere");
  ApiRequest r;
  r.method = "GET";
  r.target = "/metrics";
  const std::string text = api_->Handle(r).body;
  EXPECT_EQ(text.find("FOO1"), std::string::npos);
  EXPECT_EQ(text.find("BAR2"), std::string::npos);
  EXPECT_NE(text.find("method=\"other\""), std::string::npos);
  EXPECT_NE(text.find("le=\"0.0005\""), std::string::npos) << "bucket bounds print as written";
}

TEST_P(ApiTest, MetricsCountRequestsByRouteAndReportOpenSessions) {
  store::HealthProbe probe(*db_, {});
  api_->AttachHealthProbe(&probe);
  CreateSession();
  CreateSession();
  probe.RunOnce();  // the gauges come from the probe, not from the scrape
  Call("GET", "/v1/nothing");
  ApiRequest r;
  r.method = "GET";
  r.target = "/metrics";
  ApiResponse m = api_->Handle(r);
  ASSERT_EQ(m.status, 200);
  EXPECT_NE(m.content_type.find("text/plain"), std::string::npos);
  EXPECT_NE(
      m.body.find(
          "safetune_http_requests_total{method=\"POST\",route=\"/v1/sessions\",status=\"201\"} 2"),
      std::string::npos)
      << m.body;
  EXPECT_NE(m.body.find("safetune_open_sessions 2"), std::string::npos);
  EXPECT_NE(m.body.find("safetune_ready 1\n"), std::string::npos) << m.body;
  EXPECT_NE(m.body.find("safetune_storage_probe_age_seconds "), std::string::npos);
  EXPECT_NE(m.body.find("safetune_http_request_duration_seconds_bucket"), std::string::npos);
  // The Prometheus format wants HELP for every metric (promtool check metrics): each TYPE line
  // follows the HELP line of the same metric, gauges included.
  std::istringstream lines(m.body);
  std::string line, previous;
  int types = 0;
  while (std::getline(lines, line)) {
    if (line.rfind("# TYPE ", 0) == 0) {
      ++types;
      const std::string name = line.substr(7, line.find(' ', 7) - 7);
      EXPECT_EQ(previous.rfind("# HELP " + name + " ", 0), 0u) << name << " has no HELP";
    }
    previous = line;
  }
  EXPECT_GE(types, 9);  // 4 request/stage metrics + 5 probe gauges
}

TEST_P(ApiTest, OperationsRoutesRunInlineAndNeverWaitForTheDatabase) {
  // A flood of /readyz or /metrics used to take every worker and the write lock; now they run
  // on the network thread and read the probe's cached result.
  for (const char* target : {"/readyz", "/metrics", "/healthz"}) {
    ApiRequest r;
    r.method = "GET";
    r.target = target;
    EXPECT_FALSE(api_->NeedsWorker(r)) << target;
  }
  store::HealthProbe probe(*db_, {});
  api_->AttachHealthProbe(&probe);
  probe.RunOnce();
  // Every connection of the pool is busy (":memory:" has one) and a writer holds the lock.
  std::optional<store::Database::Lease> busy(db_->Acquire());
  std::unique_lock<std::mutex> writers(db_->write_mutex());
  auto answer = std::async(std::launch::async, [&] {
    ApiRequest r;
    r.method = "GET";
    r.target = "/readyz";
    const int ready = api_->Handle(r).status;
    r.target = "/metrics";
    return std::make_pair(ready, api_->Handle(r).status);
  });
  // A deadlock detector, not a speed test: the old handlers waited here until released.
  const std::future_status done = answer.wait_for(std::chrono::seconds(10));
  writers.unlock();
  busy.reset();
  ASSERT_EQ(done, std::future_status::ready) << "/readyz or /metrics waited for the database";
  EXPECT_EQ(answer.get(), std::make_pair(200, 200));
}

TEST_P(ApiTest, ReadyzAnswersFromTheProbe) {
  ApiRequest r;
  r.method = "GET";
  r.target = "/readyz";
  ApiResponse none = api_->Handle(r);
  EXPECT_EQ(none.status, 503) << "nobody probes: not ready";
  EXPECT_EQ(Code(none), "unavailable");
  store::HealthProbe probe(*db_, {});
  api_->AttachHealthProbe(&probe);
  EXPECT_EQ(api_->Handle(r).status, 503) << "not probed yet";
  probe.RunOnce();
  ApiResponse ready = api_->Handle(r);
  EXPECT_EQ(ready.status, 200);
  EXPECT_EQ(Body(ready), json({{"status", "ready"}}));
  // Another writer holds the lock past the probe's patience: 503 unavailable (contention, not
  // the disk's fault).
  store::HealthProbe::Options impatient;
  impatient.busy_timeout_ms = 0;
  store::HealthProbe probe2(*db_, impatient);
  api_->AttachHealthProbe(&probe2);
  {
    std::unique_lock<std::mutex> writers(db_->write_mutex());
    probe2.RunOnce();
  }
  ApiResponse busy = api_->Handle(r);
  EXPECT_EQ(busy.status, 503);
  EXPECT_EQ(Code(busy), "unavailable");
  EXPECT_FALSE(HeaderOf(busy, "Retry-After").empty());
}

TEST_P(ApiTest, AReadOnlyDatabaseAnswers503StorageUnavailable) {
  const std::string id = CreateSession();
  {
    store::Database::Lease c = db_->Acquire();
    // Every write now fails with SQLITE_READONLY (PostgreSQL: 25006, as on a standby).
    c->Exec(dialect() == store::Dialect::kSqlite ? "PRAGMA query_only = ON"
                                                 : "SET default_transaction_read_only = on");
  }
  ApiResponse r =
      Call("POST", "/v1/sessions/" + id + "/observations",
           R"({"setting": {"amplitude": 0.5}, "outcome": {"ds": 0.3}, "status": "completed"})");
  EXPECT_EQ(r.status, 503) << r.body;
  EXPECT_EQ(Code(r), "storage_unavailable");
  EXPECT_NE(Body(r).at("error").at("message").get<std::string>().find("read-only"),
            std::string::npos);
  EXPECT_EQ(HeaderOf(r, "Retry-After"), "5");
  EXPECT_EQ(Call("GET", "/v1/sessions/" + id).status, 200) << "reads still work";
  {
    store::Database::Lease c = db_->Acquire();
    c->Exec(dialect() == store::Dialect::kSqlite ? "PRAGMA query_only = OFF"
                                                 : "SET default_transaction_read_only = off");
  }
  EXPECT_EQ(Count("observations"), 0);
}

// Storage faults on a real file, injected by a wrapping VFS: full disk, I/O error, damage.
class ApiStorageFaultTest : public ::testing::Test {
 protected:
  void SetUp() override {
    SetQuietLogging(true);
    dir_ = std::filesystem::path(::testing::TempDir()) /
           ("api_storage_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    path_ = (dir_ / "t.db").string();
    Open();
    std::string why;
    token_ = cli::IssueToken(*db_, "alice", &why).value();
  }
  void TearDown() override {
    Close();
    std::filesystem::remove_all(dir_);
    SetQuietLogging(false);
  }
  void Open() {
    std::string why;
    db_ = store::Database::Open({.path = path_, .connections = 2}, &why);
    ASSERT_TRUE(db_) << why;
    api_ = std::make_unique<Api>(*db_, registry_, metrics_, ApiOptions{});
    store::HealthProbe::Options o;
    o.min_free_bytes = 0;
    probe_ = std::make_unique<store::HealthProbe>(*db_, o);
    api_->AttachHealthProbe(probe_.get());
  }
  void Close() {
    probe_.reset();
    api_.reset();
    db_.reset();
  }
  ApiResponse Call(const std::string& method, const std::string& target,
                   const std::string& body = "") {
    ApiRequest r;
    r.method = method;
    r.target = target;
    r.body = body;
    r.request_id = "req-test";
    if (!body.empty()) r.headers["content-type"] = "application/json";
    r.headers["authorization"] = "Bearer " + token_;
    return api_->Handle(r);
  }
  ApiResponse Observe(const std::string& session) {
    return Call(
        "POST", "/v1/sessions/" + session + "/observations",
        R"({"setting": {"amplitude": 0.5}, "outcome": {"ds": 0.3}, "status": "completed"})");
  }
  std::string CreateSession() {
    ApiResponse r =
        Call("POST", "/v1/sessions", R"({"model_type": "admets", "subject_id": "rat1"})");
    EXPECT_EQ(r.status, 201) << r.body;
    return json::parse(r.body).at("id");
  }
  std::int64_t Count(const std::string& table) {
    store::Database::Lease c = db_->Acquire();
    store::Statement st = c->Prepare("SELECT count(*) FROM " + table);
    st.Step();
    return st.Int(0);
  }
  static std::string Code(const ApiResponse& r) {
    return json::parse(r.body).at("error").at("code");
  }
  static std::string Message(const ApiResponse& r) {
    return json::parse(r.body).at("error").at("message");
  }
  static bool HasRetryAfter(const ApiResponse& r) {
    for (const auto& [k, v] : r.headers) {
      if (k == "Retry-After") return true;
    }
    return false;
  }

  testing::FaultyVfs vfs_;  // first: outlives every connection
  std::filesystem::path dir_;
  std::string path_;
  ModelTypeRegistry registry_ = ModelTypeRegistry::BuiltIn();
  Metrics metrics_;
  std::unique_ptr<store::Database> db_;
  std::unique_ptr<Api> api_;
  std::unique_ptr<store::HealthProbe> probe_;
  std::string token_;
};

TEST_F(ApiStorageFaultTest, AFullDiskAnswers503StorageUnavailableWithRetryAfterNot500) {
  const std::string s = CreateSession();
  vfs_.FailWritesAfter(0, SQLITE_FULL);
  ApiResponse r = Observe(s);
  EXPECT_EQ(r.status, 503) << r.body;
  EXPECT_EQ(Code(r), "storage_unavailable");
  EXPECT_NE(Message(r).find("full"), std::string::npos) << Message(r);
  EXPECT_EQ(Message(r).find(dir_.string()), std::string::npos) << "no paths for clients";
  EXPECT_TRUE(HasRetryAfter(r));
  probe_->RunOnce();
  ApiResponse ready = Call("GET", "/readyz");
  EXPECT_EQ(ready.status, 503);
  EXPECT_EQ(Code(ready), "storage_unavailable");
  EXPECT_TRUE(HasRetryAfter(ready));

  vfs_.Heal();
  EXPECT_EQ(Count("observations"), 0) << "the failed request stored nothing";
  probe_->RunOnce();
  EXPECT_EQ(Call("GET", "/readyz").status, 200);
  ApiResponse again = Observe(s);
  EXPECT_EQ(again.status, 201) << again.body;
  EXPECT_EQ(json::parse(again.body).at("seq"), 1);
}

TEST_F(ApiStorageFaultTest, AnIoErrorAnswers503StorageUnavailable) {
  const std::string s = CreateSession();
  vfs_.FailWritesAfter(0, SQLITE_IOERR_WRITE);
  ApiResponse r = Observe(s);
  EXPECT_EQ(r.status, 503) << r.body;
  EXPECT_EQ(Code(r), "storage_unavailable");
  EXPECT_NE(Message(r).find("I/O error"), std::string::npos) << Message(r);
  vfs_.Heal();
  EXPECT_EQ(Observe(s).status, 201);
}

TEST_F(ApiStorageFaultTest, ADamagedFileAnswers503WithoutRetryAfterAndStaysNotReady) {
  CreateSession();
  CreateSession();
  Close();  // checkpoints the WAL into the file
  int root = 0;
  {
    store::Connection c = store::Connection::Open(path_, {.read_only = true});
    store::Statement st = c.Prepare("SELECT rootpage FROM sqlite_master WHERE name = 'sessions'");
    ASSERT_TRUE(st.Step());
    root = static_cast<int>(st.Int(0));
  }
  for (const char* suffix : {"-wal", "-shm"}) std::filesystem::remove(path_ + suffix);
  {
    std::fstream f(path_, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(root - 1) * 4096);
    const std::string garbage(16, '\xff');
    f.write(garbage.data(), static_cast<std::streamsize>(garbage.size()));
  }
  Open();
  ApiResponse r = Call("GET", "/v1/sessions");
  EXPECT_EQ(r.status, 503) << r.body;
  EXPECT_EQ(Code(r), "storage_unavailable");
  EXPECT_NE(Message(r).find("backup"), std::string::npos) << Message(r);
  EXPECT_FALSE(HasRetryAfter(r)) << "a retry cannot succeed before a restore";
  probe_->RunOnce();
  ApiResponse ready = Call("GET", "/readyz");
  EXPECT_EQ(ready.status, 503) << "damage is remembered even though the probe's write succeeds";
  EXPECT_EQ(Code(ready), "storage_unavailable");
}

TEST(ApiNoAuth, DevModeActsAsOnePrincipal) {
  std::string why;
  auto db = store::Database::Open({.path = ":memory:"}, &why);
  ASSERT_TRUE(db);
  ModelTypeRegistry registry = ModelTypeRegistry::BuiltIn();
  Metrics metrics;
  Api api(*db, registry, metrics, {.auth = AuthMode::kNone});
  ApiRequest r;
  r.method = "POST";
  r.target = "/v1/sessions";
  r.headers["content-type"] = "application/json";
  r.body = R"({"model_type": "admets", "subject_id": "r"})";
  EXPECT_EQ(api.Handle(r).status, 201);
}

}  // namespace
}  // namespace safetune::api
