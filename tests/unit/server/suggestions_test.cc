// Suggestions, posterior, LP export and batch replay, driven through Api::Handle without sockets.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>

#include "models/admets/admets_surrogate.h"

#include "engine/safety/normal.h"
#include "models/admets/admets_advisor.h"
#include "models/admets/admets_policies.h"
#include "models/admets/synthetic_rat.h"
#include "server/api/api.h"
#include "server/store/migrations.h"
#include "tests/shared_data.h"
#include "tests/unit/server/test_postgres.h"

namespace safetune::api {
namespace {

using nlohmann::json;

// Φ⁻¹(1 − ε): the chance constraint's multiplier.
double engine_z(double epsilon) { return NormalQuantile(1.0 - epsilon); }

const std::string kModelsDir = std::string(SAFETUNE_SOURCE_DIR) + "/models/admets";

// The artifacts are read once for the whole test program (as the server does at startup).
const admets::AdmetsAdvisor& SharedAdvisor() {
  static const admets::AdmetsAdvisor* advisor = [] {
    std::string why;
    std::optional<admets::AdmetsArtifacts> art = admets::LoadAdmetsArtifacts(kModelsDir, &why);
    return new admets::AdmetsAdvisor(std::move(art), why);
  }();
  return *advisor;
}

class SuggestionsTest : public ::testing::Test {
 protected:
  void SetUp() override { Open(":memory:"); }

  void Open(const std::string& path, ApiOptions options = {.auth = AuthMode::kNone}) {
    api_.reset();
    db_.reset();
    std::string why;
    db_ = store::Database::Open({.path = path}, &why);
    ASSERT_TRUE(db_) << why;
    api_ = std::make_unique<Api>(*db_, registry_, metrics_, options,
                                 service::AdvisorRegistry::Unowned({&SharedAdvisor()}));
  }

  ApiResponse Call(const std::string& method, const std::string& target,
                   const std::string& body = "", std::map<std::string, std::string> headers = {}) {
    ApiRequest r;
    r.method = method;
    r.target = target;
    r.body = body;
    r.request_id = "req-test";
    r.headers = std::move(headers);
    if (!body.empty() && !r.headers.count("content-type")) {
      r.headers["content-type"] = "application/json";
    }
    return api_->Handle(r);
  }
  static json Body(const ApiResponse& r) { return json::parse(r.body); }
  static std::string Code(const ApiResponse& r) { return Body(r).at("error").at("code"); }

  std::string CreateSession(const std::string& extra = R"(, "policy": "bao")") {
    ApiResponse r =
        Call("POST", "/v1/sessions",
             R"({"model_type": "admets", "subject_id": "rat1", "seed": 11)" + extra + "}");
    EXPECT_EQ(r.status, 201) << r.body;
    return Body(r).at("id");
  }
  void Observe(const std::string& s, double a, double ds, const std::string& extra = "",
               const std::string& status = "completed") {
    std::ostringstream b;
    b.precision(17);
    b << R"({"setting": {"amplitude": )" << a << R"(}, "outcome": {"ds": )" << ds
      << R"(}, "status": ")" << status << "\"" << extra << "}";
    ApiResponse r = Call("POST", "/v1/sessions/" + s + "/observations", b.str());
    ASSERT_EQ(r.status, 201) << r.body;
  }
  void Seeds(const std::string& s) {
    Observe(s, 0.0, 0.35);
    Observe(s, 0.5, 0.5);
    Observe(s, 1.0, 0.55);
  }
  ApiResponse Ask(const std::string& s, const std::string& body = "",
                  std::map<std::string, std::string> headers = {}) {
    return Call("POST", "/v1/sessions/" + s + "/suggestions", body, std::move(headers));
  }
  std::int64_t Count(const std::string& table) {
    store::Database::Lease c = db_->Acquire();
    store::Statement st = c->Prepare("SELECT count(*) FROM " + table);
    st.Step();
    return st.Int(0);
  }
  void Sql(const std::string& sql) {
    store::Database::Lease c = db_->Acquire();
    c->Exec(sql);
  }

  ModelTypeRegistry registry_ = ModelTypeRegistry::BuiltIn();
  Metrics metrics_;
  std::unique_ptr<store::Database> db_;
  std::unique_ptr<Api> api_;
};

TEST_F(SuggestionsTest, NothingObservedNorDeclaredIsNoSafeSettingAndNothingIsStored) {
  const std::string s = CreateSession(R"(, "policy": "bao", "safety": {"safe_settings": []})");
  ApiResponse r = Ask(s);
  ASSERT_EQ(r.status, 409) << r.body;
  EXPECT_EQ(Code(r), "no_safe_setting");
  EXPECT_EQ(Body(r).at("error").at("details").at("reason"), "no_safe_anchor");
  EXPECT_FALSE(Body(r).at("error").at("message").get<std::string>().empty());
  EXPECT_EQ(Count("suggestions"), 0);
}

TEST_F(SuggestionsTest, AllObservedUnsafeIsNoSafeSettingWithoutDeclaredSettings) {
  const std::string s = CreateSession(R"(, "policy": "bao", "safety": {"safe_settings": []})");
  Observe(s, 0.0, -0.6);
  Observe(s, 0.5, -0.7);
  ApiResponse r = Ask(s);
  ASSERT_EQ(r.status, 409) << r.body;
  EXPECT_EQ(Code(r), "no_safe_setting");
  EXPECT_NE(
      Body(r).at("error").at("message").get<std::string>().find("no setting is declared safe"),
      std::string::npos)
      << r.body;
  EXPECT_EQ(Count("suggestions"), 0);
}

// Issue 11: the default declares the seeds safe, so a session is never stuck while one of them
// is within the limits: a fresh session, one whose observations were all unsafe (the declared
// settings within max_step of the last applied one), and the issue's typical rat (seeds read DS
// 0.20, 0.25, 0.20: main answered 409 "highest probability of safety 0.886") get a suggestion
// from every policy, labelled declared_safe or certified.
TEST_F(SuggestionsTest, DeclaredSafeSeedsLeaveNoDeadEndForAnyPolicy) {
  for (std::string_view policy : admets::AdmetsPolicyNames()) {
    SCOPED_TRACE(std::string(policy));
    const std::string extra = R"(, "policy": ")" + std::string(policy) + "\"";
    std::string s = CreateSession(extra);
    ApiResponse r = Ask(s);
    ASSERT_EQ(r.status, 201) << r.body;
    EXPECT_EQ(Body(r).at("provenance").at("safety_basis"), "declared_safe");
    EXPECT_LE(Body(r).at("setting").at("amplitude").get<double>(), 1.0 + 1e-12);

    s = CreateSession(extra);
    Observe(s, 0.0, -0.6);
    Observe(s, 0.5, -0.7);
    r = Ask(s);
    ASSERT_EQ(r.status, 201) << r.body;
    EXPECT_EQ(Body(r).at("provenance").at("safety_basis"), "declared_safe");
    EXPECT_EQ(Body(r).at("provenance").at("last_safe_setting"), json(nullptr));

    s = CreateSession(extra);
    Observe(s, 0.0, 0.20);
    Observe(s, 0.5, 0.25);
    Observe(s, 1.0, 0.20);
    r = Ask(s);
    ASSERT_EQ(r.status, 201) << r.body;
    const json body = Body(r);
    const json& p = body.at("provenance");
    const double a = body.at("setting").at("amplitude");
    if (p.at("safety_basis") == "declared_safe") {
      EXPECT_TRUE(a == 0.0 || a == 0.5 || a == 1.0) << r.body;
    } else {
      EXPECT_EQ(p.at("safety_basis"), "certified") << r.body;
      EXPECT_TRUE(p.at("certified").get<bool>());
      EXPECT_GE(p.at("predicted").at("probability_safe").get<double>(), 0.95 - 1e-9);
    }
    EXPECT_LE(std::abs(a - 1.0), 1.0 + 1e-9) << "within max_step of the last safe setting";
  }
}

// The per-session risk budget: certified suggestions spend ε_t = min(ε, left / (M − t)),
// declared-safe ones nothing; each reports what it spent and what is left, and once δ is spent
// only declared-safe settings remain (409 risk_budget_spent when none is declared).
TEST_F(SuggestionsTest, TheRiskBudgetIsSpentByCertifiedSuggestionsOnly) {
  for (const bool declared : {true, false}) {
    SCOPED_TRACE(declared ? "declared seeds" : "nothing declared");
    const std::string s = CreateSession(
        std::string(
            R"(, "policy": "bao", "safety": {"session_risk": 0.1, "planned_steps": 2, "max_step": 4)") +
        (declared ? "" : R"(, "safe_settings": [])") + "}");
    for (int i = 0; i < 2; ++i) Seeds(s);  // DS 0.35-0.55, twice: the GP certifies above 1 V
    double spent = 0.0;
    for (int round = 0; round < 2; ++round) {
      ApiResponse r = Ask(s);
      ASSERT_EQ(r.status, 201) << r.body;
      const json b = Body(r);
      const json& risk = b.at("provenance").at("risk");
      EXPECT_EQ(risk.at("suggestions_before"), round);
      EXPECT_NEAR(risk.at("spent_before").get<double>(), spent, 1e-12);
      const bool certified = b.at("provenance").at("safety_basis") == "certified";
      EXPECT_NEAR(risk.at("epsilon_t").get<double>(), 0.05, 1e-12);  // min(0.05, 0.1 / 2)
      EXPECT_NEAR(risk.at("spends").get<double>(), certified ? 0.05 : 0.0, 1e-12);
      spent += risk.at("spends").get<double>();
      EXPECT_NEAR(risk.at("spent_after").get<double>(), spent, 1e-12);
      EXPECT_NEAR(risk.at("left_after").get<double>(), 0.1 - spent, 1e-12);
      if (certified) {
        EXPECT_GE(b.at("provenance").at("predicted").at("probability_safe").get<double>(),
                  0.95 - 1e-9);
      }
      const double a = b.at("setting").at("amplitude");
      Observe(s, a, 0.4, R"(, "suggestion_id": ")" + b.at("id").get<std::string>() + "\"");
    }
    ASSERT_NEAR(spent, 0.1, 1e-12) << "bao certified both (the boundary is above the seeds)";
    ApiResponse r = Ask(s);
    if (declared) {
      ASSERT_EQ(r.status, 201) << r.body;
      EXPECT_EQ(Body(r).at("provenance").at("safety_basis"), "declared_safe");
      EXPECT_TRUE(Body(r).at("provenance").at("risk").at("exhausted").get<bool>());
      EXPECT_EQ(Body(r).at("provenance").at("risk").at("spends"), 0.0);
    } else {
      ASSERT_EQ(r.status, 409) << r.body;
      EXPECT_EQ(Body(r).at("error").at("details").at("reason"), "risk_budget_spent");
    }
  }
  // Without a budget the provenance says so.
  const std::string plain = CreateSession();
  Seeds(plain);
  EXPECT_EQ(Body(Ask(plain)).at("provenance").at("risk"), json(nullptr));
}

// The ask reads what the consumed suggestions spent from the stored risk_spends column (one
// aggregate SELECT), not by parsing every past provenance: over many consumed suggestions,
// certified at an ε_t that differs in its last bits from one to the next, with some expired ones
// between them (they spend nothing), the sum it hands the advisor is exactly the old
// per-provenance sum in seq order.
TEST_F(SuggestionsTest, TheRiskSumOverManyConsumedSuggestionsEqualsThePerProvenanceSum) {
  const std::string s = CreateSession(
      R"(, "policy": "bao", "safety": {"session_risk": 0.3, "planned_steps": 60, "max_step": 4})");
  for (int i = 0; i < 2; ++i) Seeds(s);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> ds(0.2, 0.6);
  int consumed = 0;
  for (int round = 0; round < 45; ++round) {
    ApiResponse r = Ask(s);
    ASSERT_EQ(r.status, 201) << r.body;
    const json b = Body(r);
    const double a = b.at("setting").at("amplitude");
    if (round % 7 == 3) {
      Observe(s, a, ds(rng));  // names no suggestion: the pending one expires, unspent
    } else {
      Observe(s, a, ds(rng), R"(, "suggestion_id": ")" + b.at("id").get<std::string>() + "\"");
      ++consumed;
    }
  }
  // The old sum: every consumed suggestion's provenance, parsed, in seq order.
  double old_sum = 0.0;
  int old_count = 0;
  int certified = 0;
  std::set<double> spends;
  {
    store::Database::Lease c = db_->Acquire();
    store::Statement st = c->Prepare(
        "SELECT provenance, risk_spends FROM suggestions WHERE session_id = ?1 AND "
        "state = 'consumed' ORDER BY seq");
    st.Bind(1, s);
    while (st.Step()) {
      const json p = json::parse(st.Text(0));
      const double spent = admets::AdmetsAdvisor::RiskSpentBy(p);
      EXPECT_EQ(st.Double(1), spent) << "the stored column is what the provenance says";
      old_sum += spent;
      ++old_count;
      if (p.at("safety_basis") == "certified") ++certified;
      spends.insert(spent);
    }
  }
  ASSERT_EQ(old_count, consumed);
  EXPECT_GT(certified, 0);
  EXPECT_GE(spends.size(), 3u) << "ε_t varied, so the order of the sum matters";
  const json next = Body(Ask(s));
  const json& risk = next.at("provenance").at("risk");
  EXPECT_EQ(risk.at("suggestions_before").get<int>(), old_count);
  EXPECT_EQ(risk.at("spent_before").get<double>(), old_sum) << "bit for bit";
}

// Migration 0005 backfills risk_spends of the suggestions stored before it, by the rule the
// advisor reads a provenance with (AdmetsAdvisor::RiskSpentBy).
TEST(RiskSpendsMigrationTest, BackfillsWhatEachStoredProvenanceSpent) {
  store::Connection db = store::Connection::Open(":memory:");
  const std::vector<store::Migration>& all = store::EmbeddedMigrations();
  std::vector<store::Migration> before;
  for (const store::Migration& m : all) {
    if (std::string(m.name) == "0005_suggestion_risk_spends") break;
    before.push_back(m);
  }
  ASSERT_LT(before.size(), all.size()) << "no 0005_suggestion_risk_spends migration";
  ASSERT_TRUE(store::ApplyMigrations(db, before).IsUsable());
  db.Exec("INSERT INTO principals(name, created_at) VALUES ('old', '2026-01-01T00:00:00.000Z')");
  db.Exec(
      "INSERT INTO sessions(id, principal_id, model_type, subject_id, space, safety, lambda, "
      "seed, state, create_sha256, created_at, updated_at) VALUES ('ses_1', 1, 'admets', "
      "'rat', '{}', '{}', 1.0, 1, 'active', zeroblob(32), '', '')");
  const std::vector<std::string> provenances = {
      R"({"risk": {"spends": 0.0125}, "safety_basis": "certified", "epsilon": 0.05})",
      R"({"risk": {"spends": 0}, "safety_basis": "declared_safe", "epsilon": 0.05})",
      R"({"risk": null, "safety_basis": "certified", "epsilon": 0.05})",
      R"({"risk": null, "safety_basis": "declared_safe", "epsilon": 0.05})",
      R"({"epsilon": 0.1})",  // before declared-safe settings: certified
      R"({"policy": "bao"})",
      R"([1, 2])",
  };
  for (std::size_t i = 0; i < provenances.size(); ++i) {
    db.Prepare(
          "INSERT INTO suggestions(id, session_id, seq, state, setting, provenance, "
          "lease_expires_at, created_at) VALUES (?1, 'ses_1', ?2, 'consumed', '{}', ?3, '', "
          "'')")
        .Bind(1, "sug_" + std::to_string(i))
        .Bind(2, static_cast<int>(i) + 1)
        .Bind(3, provenances[i])
        .Run();
  }
  const store::MigrationSummary m = store::ApplyMigrations(db);
  ASSERT_TRUE(m.IsUsable()) << m.BriefReport();
  store::Statement st = db.Prepare("SELECT provenance, risk_spends FROM suggestions ORDER BY seq");
  double sum = 0.0;
  while (st.Step()) {
    const double expected = admets::AdmetsAdvisor::RiskSpentBy(json::parse(st.Text(0)));
    EXPECT_EQ(st.Double(1), expected) << st.Text(0);
    sum += expected;
  }
  EXPECT_EQ(sum, 0.0125 + 0.05 + 0.1);
  const store::ConsumedRisk risk = store::SumConsumedRisk(db, "ses_1");
  EXPECT_EQ(risk.suggestions, static_cast<std::int64_t>(provenances.size()));
  EXPECT_EQ(risk.spent, sum);
}

// The only dead end left: limits that exclude every declared-safe setting, with that reason.
TEST_F(SuggestionsTest, LimitsExcludingEveryDeclaredSettingAreNoSafeSettingWithThatReason) {
  const std::string s = CreateSession(
      R"(, "policy": "meta", "safety": {"hard_max": 0.4, "safe_settings": [0.5, 1]})");
  Observe(s, 0.0, 0.20);
  ApiResponse r = Ask(s);
  ASSERT_EQ(r.status, 409) << r.body;
  EXPECT_EQ(Code(r), "no_safe_setting");
  EXPECT_NE(Body(r).at("error").at("message").get<std::string>().find(
                "the hard limits exclude every declared-safe setting (0.5, 1)"),
            std::string::npos)
      << r.body;
  ApiResponse p = Call("PATCH", "/v1/sessions/" + s, R"({"safety": {"safe_settings": [0, 0.5]}})");
  ASSERT_EQ(p.status, 200) << p.body;
  r = Ask(s);
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(Body(r).at("setting").at("amplitude"), 0.0);
  EXPECT_EQ(Body(r).at("provenance").at("safety").at("safe_settings"), json::parse("[0.0, 0.5]"));
}

TEST_F(SuggestionsTest, AskStoresOnePendingSuggestionWithItsProvenance) {
  const std::string s = CreateSession();
  Seeds(s);
  ApiResponse r = Ask(s);
  ASSERT_EQ(r.status, 201) << r.body;
  const json g = Body(r);
  EXPECT_EQ(g.at("state"), "pending");
  EXPECT_EQ(g.at("seq"), 1);
  EXPECT_EQ(g.at("session_id"), s);
  const double a = g.at("setting").at("amplitude");
  EXPECT_GE(a, 0.0);
  EXPECT_LE(a, 2.0 + 1e-9) << "max step 1 V from the last safe setting 1 V";
  const json& p = g.at("provenance");
  EXPECT_EQ(p.at("policy"), "bao");
  EXPECT_EQ(p.at("observation_count"), 3);
  EXPECT_EQ(p.at("last_safe_setting"), 1.0);
  admets::AdviceInput seed_input;
  seed_input.session_id = s;
  seed_input.session_seed = 11;
  seed_input.observation_count = 3;
  EXPECT_EQ(p.at("seed"), admets::AdmetsAdvisor::SeedFor(seed_input));
  EXPECT_GE(p.at("predicted").at("probability_safe").get<double>(), 0.95 - 1e-12);
  EXPECT_GT(p.at("predicted").at("ds_std").get<double>(), 0.0);
  EXPECT_TRUE(p.at("gp").at("hyperparameters").at("length_scale").is_number());
  EXPECT_EQ(p.at("gp").at("data_points"), 3);
  EXPECT_TRUE(p.at("milp").is_null()) << "bao solves no MILP";
  EXPECT_TRUE(g.at("milp_url").is_null());
  EXPECT_GT(g.at("lease_expires_at").get<std::string>(), g.at("created_at").get<std::string>());
  EXPECT_EQ(Count("suggestions"), 1);

  // A repeated ask returns the same pending suggestion, whatever the key.
  ApiResponse again = Ask(s, "", {{"idempotency-key", "other"}});
  ASSERT_EQ(again.status, 200) << again.body;
  EXPECT_EQ(Body(again), g);
  ApiResponse get =
      Call("GET", "/v1/sessions/" + s + "/suggestions/" + g.at("id").get<std::string>());
  ASSERT_EQ(get.status, 200);
  EXPECT_EQ(Body(get), g);
  ApiResponse list = Call("GET", "/v1/sessions/" + s + "/suggestions");
  ASSERT_EQ(list.status, 200);
  EXPECT_EQ(Body(list).at("items").size(), 1u);
  EXPECT_EQ(Body(list).at("items")[0], g);
  ApiResponse lp =
      Call("GET", "/v1/sessions/" + s + "/suggestions/" + g.at("id").get<std::string>() + "/milp");
  EXPECT_EQ(lp.status, 404);
  EXPECT_EQ(Code(lp), "no_milp");
  EXPECT_EQ(Count("suggestions"), 1);
}

TEST_F(SuggestionsTest, ObservationConsumesThePendingSuggestionAndTheNextAskIsNew) {
  const std::string s = CreateSession();
  Seeds(s);
  const json first = Body(Ask(s));
  const std::string id = first.at("id");
  // The clinician applied a different setting than suggested: still the answer to it.
  Observe(s, 0.75, 0.4, R"(, "suggestion_id": ")" + id + "\"");
  EXPECT_EQ(Body(Call("GET", "/v1/sessions/" + s + "/suggestions/" + id)).at("state"), "consumed");
  ApiResponse next = Ask(s);
  ASSERT_EQ(next.status, 201) << next.body;
  EXPECT_EQ(Body(next).at("seq"), 2);
  EXPECT_NE(Body(next).at("id"), id);
  EXPECT_EQ(Body(next).at("provenance").at("observation_count"), 4);
  EXPECT_EQ(Body(next).at("provenance").at("last_safe_setting"), 0.75);

  // `failed` (retryable, no data) leaves it pending.
  const std::string id2 = Body(next).at("id");
  ASSERT_EQ(Call("POST", "/v1/sessions/" + s + "/observations",
                 R"({"setting": {"amplitude": 1.0}, "status": "failed"})")
                .status,
            201);
  EXPECT_EQ(Body(Call("GET", "/v1/sessions/" + s + "/suggestions/" + id2)).at("state"), "pending");
}

TEST_F(SuggestionsTest, FailedKeepsPendingOtherObservationsExpireIt) {
  const std::string s = CreateSession();
  Seeds(s);
  const std::string id = Body(Ask(s)).at("id");
  ApiResponse failed = Call("POST", "/v1/sessions/" + s + "/observations",
                            R"({"setting": {"amplitude": 1.2}, "status": "failed"})");
  ASSERT_EQ(failed.status, 201);
  EXPECT_EQ(Body(Call("GET", "/v1/sessions/" + s + "/suggestions/" + id)).at("state"), "pending");
  Observe(s, 1.1, 0.5);
  EXPECT_EQ(Body(Call("GET", "/v1/sessions/" + s + "/suggestions/" + id)).at("state"), "expired");
}

TEST_F(SuggestionsTest, NewLimitsExpireThePendingSuggestionAndBindTheNextOne) {
  const std::string s = CreateSession();
  Seeds(s);
  const std::string id = Body(Ask(s)).at("id");
  ApiResponse patch =
      Call("PATCH", "/v1/sessions/" + s, R"({"safety": {"hard_max": 1.1, "max_step": 0.1}})");
  ASSERT_EQ(patch.status, 200) << patch.body;
  EXPECT_EQ(Body(Call("GET", "/v1/sessions/" + s + "/suggestions/" + id)).at("state"), "expired");
  ApiResponse next = Ask(s);
  ASSERT_EQ(next.status, 201) << next.body;
  const double a = Body(next).at("setting").at("amplitude");
  EXPECT_LE(a, 1.1 + 1e-9);
  EXPECT_GE(a, 0.9 - 1e-9);
}

TEST_F(SuggestionsTest, IdempotencyKeyReturnsTheSameSuggestionEvenAfterItWasConsumed) {
  const std::string s = CreateSession();
  Seeds(s);
  ApiResponse r = Ask(s, "", {{"idempotency-key", "ask-1"}});
  ASSERT_EQ(r.status, 201);
  const std::string id = Body(r).at("id");
  EXPECT_EQ(Body(r).at("idempotency_key"), "ask-1");
  Observe(s, 1.2, 0.5, R"(, "suggestion_id": ")" + id + "\"");
  ApiResponse again = Ask(s, "", {{"idempotency-key", "ask-1"}});
  ASSERT_EQ(again.status, 200);
  EXPECT_EQ(Body(again).at("id"), id);
  EXPECT_EQ(Body(again).at("state"), "consumed");
  ApiResponse bad = Ask(s, "", {{"idempotency-key", "has space"}});
  EXPECT_EQ(bad.status, 400);
}

TEST_F(SuggestionsTest, AnExpiredLeaseGivesANewSuggestionForTheSameHistory) {
  const std::string s = CreateSession();
  Seeds(s);
  ApiResponse r = Ask(s, R"({"lease_seconds": 60})");
  ASSERT_EQ(r.status, 201) << r.body;
  const json first = Body(r);
  Sql("UPDATE suggestions SET lease_expires_at = '2000-01-01T00:00:00.000Z'");
  EXPECT_EQ(
      Body(Call("GET", "/v1/sessions/" + s + "/suggestions/" + first.at("id").get<std::string>()))
          .at("state"),
      "expired");
  ApiResponse next = Ask(s);
  ASSERT_EQ(next.status, 201) << next.body;
  EXPECT_NE(Body(next).at("id"), first.at("id"));
  EXPECT_EQ(Body(next).at("seq"), 2);
  EXPECT_EQ(Body(next).at("setting"), first.at("setting")) << "same history, same seed";
  EXPECT_EQ(Count("suggestions"), 2);

  for (const char* body :
       {R"({"lease_seconds": 0})", R"({"lease_seconds": 1.5})", R"({"lease": 5})", "[]"}) {
    ApiResponse bad = Ask(s, body);
    EXPECT_TRUE(bad.status == 400 || bad.status == 422) << body << " " << bad.body;
  }
}

// The shipped artifact: the MILP's provenance, the artifact hash and the LP export.
TEST_F(SuggestionsTest, MetaSuggestionCarriesItsMilpAndTheLpIsExported) {
  ASSERT_EQ(SharedAdvisor().artifact_sha256().size(), 64u)
      << "models/admets/acquisition.json must be shipped: " << SharedAdvisor().load_error();
  const std::string s = CreateSession(R"(, "policy": "meta", "lambda": 0.5)");
  Seeds(s);
  ApiResponse r = Ask(s);
  ASSERT_EQ(r.status, 201) << r.body;
  const json g = Body(r);
  const json& p = g.at("provenance");
  EXPECT_EQ(p.at("policy"), "meta");
  EXPECT_EQ(p.at("lambda1"), 0.5);
  EXPECT_EQ(p.at("artifact").at("sha256"), SharedAdvisor().artifact_sha256());
  const json& m = p.at("milp");
  ASSERT_TRUE(m.is_object()) << r.body;
  EXPECT_EQ(m.at("lambda1"), 0.5);
  EXPECT_FALSE(m.at("solver_status").get<std::string>().empty());
  EXPECT_GE(m.at("nodes").get<long>(), 0);
  EXPECT_GT(m.at("variables").get<int>(), 0);
  EXPECT_GE(m.at("binaries").get<int>(), 0);
  EXPECT_TRUE(m.at("q").is_number());
  EXPECT_TRUE(m.at("q_bar").is_number());
  EXPECT_LE(g.at("setting").at("amplitude").get<double>(), 2.0 + 1e-9);
  const std::string id = g.at("id");
  EXPECT_EQ(g.at("milp_url"), "/v1/sessions/" + s + "/suggestions/" + id + "/milp");
  ApiResponse lp = Call("GET", g.at("milp_url").get<std::string>());
  ASSERT_EQ(lp.status, 200) << lp.body;
  EXPECT_EQ(lp.content_type.rfind("text/plain", 0), 0u);
  EXPECT_NE(lp.body.find("Subject To"), std::string::npos);
  EXPECT_NE(lp.body.find("End"), std::string::npos);
  // The list leaves the LP text out but still points at it.
  ApiResponse list = Call("GET", "/v1/sessions/" + s + "/suggestions");
  EXPECT_EQ(Body(list).at("items")[0].at("milp_url"), g.at("milp_url"));
}

TEST_F(SuggestionsTest, MetricsCountStagesAndPendingLeases) {
  const std::string s = CreateSession(R"(, "policy": "meta")");
  Seeds(s);
  ASSERT_EQ(Ask(s).status, 201);
  store::HealthProbe probe(*db_, {});  // the gauges come from the probe
  api_->AttachHealthProbe(&probe);
  probe.RunOnce();
  const std::string text = Call("GET", "/metrics").body;
  EXPECT_NE(text.find("safetune_suggestion_stage_seconds_count{stage=\"gp_fit\"} 1\n"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("safetune_suggestion_stage_seconds_count{stage=\"milp_solve\"} 1\n"),
            std::string::npos);
  EXPECT_NE(text.find("safetune_pending_leases 1\n"), std::string::npos);
  Sql("UPDATE suggestions SET lease_expires_at = '2000-01-01T00:00:00.000Z'");
  probe.RunOnce();
  EXPECT_NE(Call("GET", "/metrics").body.find("safetune_pending_leases 0\n"), std::string::npos);
}

TEST_F(SuggestionsTest, UnknownPolicyIsRefusedAtCreation) {
  ApiResponse r = Call("POST", "/v1/sessions",
                       R"({"model_type": "admets", "subject_id": "r", "policy": "magic"})");
  ASSERT_EQ(r.status, 422);
  EXPECT_EQ(Body(r).at("error").at("field"), "policy");
  ApiResponse d = Call("POST", "/v1/sessions", R"({"model_type": "admets", "subject_id": "r"})");
  ASSERT_EQ(d.status, 201);
  EXPECT_EQ(Body(d).at("policy"), "meta");
  EXPECT_EQ(Count("sessions"), 1);
}

TEST_F(SuggestionsTest, ArchivedSessionsAndUnknownSessionsAreRefused) {
  const std::string s = CreateSession();
  Seeds(s);
  ASSERT_EQ(Ask(s).status, 201);
  ASSERT_EQ(Call("POST", "/v1/sessions/" + s + "/archive").status, 200);
  ApiResponse r = Ask(s);
  EXPECT_EQ(r.status, 409);
  EXPECT_EQ(Code(r), "session_archived");
  EXPECT_EQ(Ask("ses_nope").status, 404);
  EXPECT_EQ(Call("GET", "/v1/sessions/" + s + "/suggestions/sug_nope").status, 404);
}

TEST_F(SuggestionsTest, WithoutModelsTheRoutesAnswer503) {
  Api bare(*db_, registry_, metrics_, {.auth = AuthMode::kNone});
  const std::string s = CreateSession();
  ApiRequest r;
  r.method = "POST";
  r.target = "/v1/sessions/" + s + "/suggestions";
  ApiResponse resp = bare.Handle(r);
  EXPECT_EQ(resp.status, 503);
  EXPECT_EQ(Code(resp), "models_unavailable");
}

TEST_F(SuggestionsTest, PosteriorOnTheGrid) {
  const std::string s = CreateSession(R"(, "policy": "bao", "safety": {"epsilon": 0.1})");
  Seeds(s);
  Observe(s, 1.5, 0.5);
  ApiResponse r = Call("GET", "/v1/sessions/" + s + "/posterior");
  ASSERT_EQ(r.status, 200) << r.body;
  const json p = Body(r);
  ASSERT_EQ(p.at("grid").size(), 81u);
  // The ADMETS confidence rule's z for 4 observations (docs/decisions/safety.md).
  EXPECT_NEAR(p.at("z").get<double>(), admets::AdmetsConfidence().Multiplier(0.1, 4), 1e-12);
  const double z = p.at("z");
  std::size_t safe_count = 0;
  for (std::size_t g = 0; g < 81; ++g) {
    const double m = p.at("mean")[g], sd = p.at("std")[g];
    EXPECT_NEAR(p.at("lower")[g].get<double>(), m - z * sd, 1e-12);
    EXPECT_NEAR(p.at("upper")[g].get<double>(), m + z * sd, 1e-12);
    const double prob = p.at("probability_safe")[g];
    EXPECT_GE(prob, 0.0);
    EXPECT_LE(prob, 1.0);
    if (p.at("safe")[g].get<bool>()) {
      ++safe_count;
      EXPECT_GE(m - z * sd, 0.0 - 1e-12);
    }
  }
  EXPECT_EQ(p.at("safe_set").size(), safe_count);
  EXPECT_GT(safe_count, 0u);
  ASSERT_TRUE(p.at("optimum").is_object());
  const double best = p.at("optimum").at("amplitude");
  bool in_safe_set = false;
  for (const json& a : p.at("safe_set")) in_safe_set = in_safe_set || a.get<double>() == best;
  EXPECT_TRUE(in_safe_set);
  EXPECT_EQ(p.at("last_safe_setting"), 1.5);
  for (const json& a : p.at("allowed")) EXPECT_LE(std::abs(a.get<double>() - 1.5), 1.0 + 1e-9);
}

TEST_F(SuggestionsTest, AdverseObservationsAreDataButNeverAnchors) {
  const std::string s = CreateSession();
  Seeds(s);
  Observe(s, 1.5, 0.4, "", "adverse");
  ApiResponse r = Ask(s);
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(Body(r).at("provenance").at("last_safe_setting"), 1.0);
  EXPECT_EQ(Body(r).at("provenance").at("gp").at("data_points"), 4);
}

// Restart: a new process over the same file rebuilds the same next suggestion from the history.
TEST_F(SuggestionsTest, RestartReproducesTheNextSuggestion) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("safetune-restart-" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
       "-" + std::to_string(reinterpret_cast<std::uintptr_t>(this)));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "s.db").string();
  for (const std::string policy : {"meta", "bao", "safeopt"}) {
    Open(path);
    const std::string s = CreateSession(R"(, "policy": ")" + policy + "\"");
    Seeds(s);
    Observe(s, 1.4, 0.45);
    Observe(s, 1.9, 0.3);
    ApiResponse before = Ask(s);
    ASSERT_EQ(before.status, 201) << before.body;
    Open(path);  // "restart": new database handle and new Api over the same file
    Sql("UPDATE suggestions SET lease_expires_at = '2000-01-01T00:00:00.000Z'");
    ApiResponse after = Ask(s);
    ASSERT_EQ(after.status, 201) << after.body;
    json a = Body(before).at("provenance");
    json b = Body(after).at("provenance");
    for (json* x : {&a, &b}) {  // wall-clock times are not reproducible; everything else is
      x->erase("timing_ms");
      if ((*x)["milp"].is_object()) (*x)["milp"].erase("solver_seconds");
    }
    EXPECT_EQ(a, b) << policy;
    EXPECT_EQ(Body(before).at("setting"), Body(after).at("setting")) << policy;
    EXPECT_NE(Body(before).at("id"), Body(after).at("id"));
  }
  api_.reset();
  db_.reset();
  std::filesystem::remove_all(dir);
}

// ---- property: 1000 random sessions and histories -------------------------------------------

TEST_F(SuggestionsTest, NoSuggestionOutsideTheLimitsOver1000RandomSessions) {
  // About 6000 requests as fast as the machine allows: no per-principal rate limit here.
  Open(":memory:", {.auth = AuthMode::kNone, .rate_limit = {.requests_per_second = 0.0}});
  std::mt19937_64 rng(20261213);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const std::vector<std::string> policies = {"meta",        "bao",       "safeopt",
                                             "uncertainty", "diversity", "random"};
  int suggested = 0;
  int refused = 0;
  int declared_suggestions = 0;
  for (int k = 0; k < 1000; ++k) {
    const std::string policy = policies[static_cast<std::size_t>(k) % policies.size()];
    const double epsilon = 0.01 + 0.4 * u(rng);
    const double hard_max = 0.5 + 3.5 * u(rng);
    const double max_step = 0.05 + 1.5 * u(rng);
    const double threshold = -0.2 + 0.4 * u(rng);
    // Half the sessions keep the default declared-safe settings (the seeds), half declare none.
    const bool declared = k % 2 == 0;
    std::ostringstream create;
    create.precision(17);
    create << R"({"model_type": "admets", "subject_id": "p", "seed": )" << k << R"(, "policy": ")"
           << policy << R"(", "safety": {"epsilon": )" << epsilon << R"(, "hard_max": )" << hard_max
           << R"(, "max_step": )" << max_step << R"(, "threshold": )" << threshold
           << (declared ? "" : R"(, "safe_settings": [])") << "}}";
    ApiResponse cr = Call("POST", "/v1/sessions", create.str());
    ASSERT_EQ(cr.status, 201) << cr.body;
    const std::string s = Body(cr).at("id");
    // A random synthetic rat observed at random amplitudes (sometimes none, sometimes adverse).
    const admets::SyntheticRat rat = admets::SampleSyntheticRat(admets::SyntheticRatOptions{}, rng);
    const int n = static_cast<int>(u(rng) * 9.0);
    std::optional<double> last_safe, last_applied;
    for (int i = 0; i < n; ++i) {
      const double a = std::round(u(rng) * 80.0) * 0.05;
      const double ds = rat.Observe(a, rng);
      const bool adverse = u(rng) < 0.1;
      Observe(s, a, ds, "", adverse ? "adverse" : "completed");
      if (!adverse && ds >= threshold) last_safe = a;
      last_applied = a;
    }
    // The step reference: the anchor, else the last applied setting, else the space's minimum.
    const double reference = last_safe ? *last_safe : last_applied.value_or(0.0);
    // A declared point may also step from the last applied setting (where the subject is now).
    const double applied = last_applied.value_or(reference);
    auto reachable = [&](double d) {
      return d <= hard_max && (std::abs(d - reference) <= max_step + 1e-9 ||
                               std::abs(d - applied) <= max_step + 1e-9);
    };
    bool declared_reachable = false;
    for (double d : {0.0, 0.5, 1.0})
      declared_reachable = declared_reachable || (declared && reachable(d));
    ApiResponse r = Ask(s);
    if (r.status == 409) {
      ASSERT_EQ(Code(r), "no_safe_setting") << r.body;
      ASSERT_FALSE(declared_reachable) << "a dead end with a declared-safe setting in reach";
      ++refused;
      continue;
    }
    ASSERT_EQ(r.status, 201) << r.body;
    ++suggested;
    const json g = Body(r);
    const double a = g.at("setting").at("amplitude");
    const json& p = g.at("provenance");
    EXPECT_GE(a, 0.0) << r.body;
    EXPECT_LE(a, hard_max + 1e-9) << r.body;
    if (p.at("safety_basis") == "declared_safe") {
      ++declared_suggestions;
      EXPECT_TRUE(declared && (a == 0.0 || a == 0.5 || a == 1.0)) << r.body;
      EXPECT_TRUE(reachable(a)) << r.body;
      continue;
    }
    EXPECT_LE(std::abs(a - reference), max_step + 1e-9) << r.body;
    ASSERT_EQ(p.at("safety_basis"), "certified") << r.body;
    ASSERT_TRUE(last_safe.has_value())
        << "a certified suggestion without a safe anchor: " << r.body;
    EXPECT_EQ(p.at("last_safe_setting").get<double>(), *last_safe);
    // The chance constraint at the suggestion, from its provenance: mu - z sigma >= threshold.
    const double mu = p.at("predicted").at("ds_mean");
    const double sd = p.at("predicted").at("ds_std");
    EXPECT_GE(mu - engine_z(epsilon) * sd, threshold - 1e-9) << r.body;
    EXPECT_GE(p.at("predicted").at("probability_safe").get<double>(), 1.0 - epsilon - 1e-9)
        << r.body;
  }
  std::cout << "[          ] " << suggested << " suggestions (" << declared_suggestions
            << " declared safe), " << refused << " refused (no_safe_setting)\n";
  EXPECT_GT(suggested, 300);
  EXPECT_GT(declared_suggestions, 100);
  EXPECT_GT(refused, 50);
  EXPECT_EQ(Count("suggestions"), suggested);
}

// ---- batch replay -----------------------------------------------------------------------------

TEST_F(SuggestionsTest, ReplayOverCsvAndJsonRowsGivesTheCliObject) {
  const std::optional<std::string> rats = shared_data::SixRatsCsv();
  if (!rats) GTEST_SKIP() << shared_data::Absent(shared_data::SixRatsCsvPath());
  const std::string& csv = *rats;
  ApiResponse r = Call("POST", "/v1/replays?subject=ARN052&policy=bao&steps=5&trials=3&seed=0", csv,
                       {{"content-type", "text/csv"}});
  ASSERT_EQ(r.status, 200) << r.body.substr(0, 500);
  const json j = Body(r);
  for (const char* k : {"subject", "policy", "trials", "steps", "info_gain", "final_error",
                        "unsafe_rate", "decision_ms_median", "trajectories"}) {
    EXPECT_TRUE(j.contains(k)) << k;
  }
  EXPECT_EQ(j.at("subject"), "ARN052");
  EXPECT_EQ(j.at("trials"), 3);
  ASSERT_EQ(j.at("trajectories").size(), 3u);
  std::size_t proposals = 0;
  for (const json& t : j.at("trajectories")) {
    const json& why = t.at("stop_reason");
    if (why.is_null() || why == "") {
      EXPECT_EQ(t.at("steps").size(), 5u);
    }
    proposals += t.at("steps").size();
  }
  EXPECT_GT(proposals, 0u);

  // The same rat as JSON rows: the same trajectories (timings aside).
  json rows = json::array();
  std::istringstream lines(csv);
  std::string line;
  std::getline(lines, line);  // header rat_id,amplitude_v,ds
  while (std::getline(lines, line)) {
    if (line.rfind("ARN052,", 0) != 0) continue;
    std::istringstream f(line);
    std::string id, a, ds;
    std::getline(f, id, ',');
    std::getline(f, a, ',');
    std::getline(f, ds, ',');
    rows.push_back({{"subject", id}, {"amplitude", std::stod(a)}, {"ds", std::stod(ds)}});
  }
  json body = {{"subject", "ARN052"}, {"policy", "bao"}, {"steps", 5},
               {"trials", 3},         {"seed", 0},       {"rows", rows}};
  ApiResponse rj = Call("POST", "/v1/replays", body.dump());
  ASSERT_EQ(rj.status, 200) << rj.body.substr(0, 500);
  const json jj = Body(rj);
  EXPECT_EQ(jj.at("final_error"), j.at("final_error"));
  EXPECT_EQ(jj.at("info_gain"), j.at("info_gain"));
}

TEST_F(SuggestionsTest, ReplayErrorsSayWhatIsWrong) {
  Open(":memory:", {.auth = AuthMode::kNone, .max_replay_rows = 10});
  std::string csv = "rat_id,amplitude_v,ds\n";  // 11 rows, one over the limit
  for (int i = 0; i <= 10; ++i) csv += "ARN052," + std::to_string(0.1 * i) + ",0.2\n";
  auto post_csv = [&](const std::string& q, const std::string& text) {
    return Call("POST", "/v1/replays" + q, text, {{"content-type", "text/csv"}});
  };
  ApiResponse big = post_csv("?subject=ARN052&policy=bao", csv);
  EXPECT_EQ(big.status, 413);
  EXPECT_EQ(Code(big), "too_many_rows");
  const std::string small = "rat_id,amplitude_v,ds\nr1,0,0.3\nr1,1,0.5\nr1,2,0.2\nr1,3,-0.2\n";
  ApiResponse work = post_csv("?subject=r1&policy=bao&steps=100&trials=100", small);
  EXPECT_EQ(work.status, 422);
  EXPECT_EQ(Code(work), "replay_too_large");
  ApiResponse who = post_csv("?subject=r9&policy=bao&steps=2&trials=1", small);
  EXPECT_EQ(who.status, 422);
  EXPECT_EQ(Code(who), "invalid_subject");
  ApiResponse pol = post_csv("?subject=r1&policy=magic&steps=2&trials=1", small);
  EXPECT_EQ(pol.status, 422);
  EXPECT_EQ(Body(pol).at("error").at("field"), "policy");
  ApiResponse bad_csv = post_csv("?subject=r1&policy=bao", "rat_id,amplitude_v,ds\nr1,x,0.1\n");
  EXPECT_EQ(bad_csv.status, 422);
  EXPECT_EQ(Code(bad_csv), "invalid_dataset");
  EXPECT_NE(Body(bad_csv).at("error").at("message").get<std::string>().find("line 2"),
            std::string::npos);
  ApiResponse unknown = post_csv("?subject=r1&policy=bao&colour=red", small);
  EXPECT_EQ(unknown.status, 400);
  ApiResponse steps = post_csv("?subject=r1&policy=bao&steps=two", small);
  EXPECT_EQ(steps.status, 400);
  ApiResponse missing = post_csv("?policy=bao", small);
  EXPECT_EQ(missing.status, 400);
  ApiResponse text = Call("POST", "/v1/replays", small, {{"content-type", "text/plain"}});
  EXPECT_EQ(text.status, 415);
  ApiResponse rows = Call("POST", "/v1/replays",
                          R"({"subject": "r1", "policy": "bao", "rows": [{"subject": "r1",
                              "amplitude": 1, "ds": 3}]})");
  EXPECT_EQ(rows.status, 422);
  EXPECT_EQ(Body(rows).at("error").at("field"), "rows[0].ds");
}

// Two replicas (two Database handles and two Api, as two `safetune serve` processes have) on one
// PostgreSQL database, asked for the same session's suggestion at the same moment: each ask
// computes its advice outside every lock, then stores it under the session's row lock
// (store::RowLock), so the second finds the first's pending suggestion and returns it. Without
// the lock both would try to store one, and the partial unique index would turn the second into
// a 500.
TEST_F(SuggestionsTest, TwoReplicasAskingAtOnceShareOnePendingSuggestion) {
  std::string why;
  bool missing = false;
  const std::string url = testing::NewTestPostgresDatabase(&why, &missing);
  if (url.empty() && missing) GTEST_SKIP() << why;
  ASSERT_FALSE(url.empty()) << why;
  Open(url);
  auto db2 = store::Database::Open({.path = url}, &why);
  ASSERT_TRUE(db2) << why;
  Api replica2(*db2, registry_, metrics_, {.auth = AuthMode::kNone},
               service::AdvisorRegistry::Unowned({&SharedAdvisor()}));
  constexpr int kSessions = 4;
  constexpr int kAsksPerReplica = 3;
  for (int round = 0; round < kSessions; ++round) {
    const std::string s = CreateSession();
    Seeds(s);
    std::vector<ApiResponse> answers(2 * kAsksPerReplica);
    std::vector<std::thread> threads;
    for (int i = 0; i < 2 * kAsksPerReplica; ++i) {
      threads.emplace_back([&, i] {
        ApiRequest r;
        r.method = "POST";
        r.target = "/v1/sessions/" + s + "/suggestions";
        r.request_id = "req-replica-" + std::to_string(i);
        answers[i] = (i % 2 == 0 ? *api_ : replica2).Handle(r);
      });
    }
    for (std::thread& t : threads) t.join();
    std::set<std::string> ids;
    for (const ApiResponse& a : answers) {
      ASSERT_TRUE(a.status == 200 || a.status == 201) << a.status << " " << a.body;
      ids.insert(Body(a).at("id").get<std::string>());
    }
    EXPECT_EQ(ids.size(), 1u) << "round " << round << ": every ask got the one suggestion";
  }
  store::Database::Lease c = db_->Acquire();
  store::Statement pending = c->Prepare(
      "SELECT count(*), count(DISTINCT session_id) FROM suggestions WHERE state = 'pending'");
  ASSERT_TRUE(pending.Step());
  EXPECT_EQ(pending.Int(0), kSessions);
  EXPECT_EQ(pending.Int(1), kSessions);
  EXPECT_EQ(Count("suggestions"), kSessions);
}

}  // namespace
}  // namespace safetune::api
