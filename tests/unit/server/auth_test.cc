// Tokens, scopes, abuse limits and the read audit, driven through Api::Handle without sockets,
// with a fake clock (the limits are stepped, never slept through).
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <thread>

#include <gtest/gtest.h>

#include "server/api/api.h"
#include "server/api/rate_limits.h"
#include "server/cli/token_issuer.h"
#include "server/log.h"
#include "server/store/migrations.h"
#include "server/store/repository.h"

namespace safetune::api {
namespace {

using nlohmann::json;
using std::chrono::seconds;

constexpr const char* kObservation =
    R"({"setting": {"amplitude": 0.5}, "outcome": {"ds": 0.3}, "status": "completed"})";
constexpr const char* kReplayCsv = "subject,amplitude,ds\nr1,0.5,0.1\n";

class AuthTest : public ::testing::Test {
 protected:
  void SetUp() override { Open({}); }

  // A fresh Api over a fresh in-memory database; `options.clock` is always the fake clock.
  void Open(ApiOptions options) {
    SetQuietLogging(true);
    api_.reset();
    db_.reset();
    std::string why;
    db_ = store::Database::Open({.path = ":memory:"}, &why);
    ASSERT_TRUE(db_) << why;
    options.clock = [this] { return now_; };
    api_ = std::make_unique<Api>(*db_, registry_, metrics_, options);
    admin_ = Issue("alice", Scope::kAdmin);
    clinician_ = Issue("alice", Scope::kClinician);
    reader_ = Issue("alice", Scope::kRead);
  }
  void TearDown() override { SetQuietLogging(false); }

  std::string Issue(const std::string& principal, Scope scope,
                    std::optional<std::string> expires_at = std::nullopt) {
    std::string why;
    std::optional<std::string> t =
        cli::IssueToken(*db_, {principal, std::nullopt, scope, std::move(expires_at)}, &why);
    EXPECT_TRUE(t) << why;
    return t.value_or("");
  }

  ApiResponse Call(const std::string& method, const std::string& target, const std::string& token,
                   const std::string& body = "", const std::string& peer = "10.0.0.1",
                   const std::string& content_type = "application/json") {
    ApiRequest r;
    r.method = method;
    r.target = target;
    r.body = body;
    r.request_id = "req-" + std::to_string(++request_count_);
    r.peer_address = peer;
    if (!body.empty()) r.headers["content-type"] = content_type;
    if (!token.empty()) r.headers["authorization"] = "Bearer " + token;
    return api_->Handle(r);
  }
  std::string CreateSession(const std::string& token) {
    ApiResponse r =
        Call("POST", "/v1/sessions", token, R"({"model_type": "admets", "subject_id": "r1"})");
    EXPECT_EQ(r.status, 201) << r.body;
    return r.status == 201 ? json::parse(r.body).at("id").get<std::string>() : "";
  }
  static json Body(const ApiResponse& r) { return json::parse(r.body); }
  static std::string Code(const ApiResponse& r) { return Body(r).at("error").at("code"); }
  static std::string Message(const ApiResponse& r) { return Body(r).at("error").at("message"); }
  static std::string HeaderOf(const ApiResponse& r, const std::string& name) {
    for (const auto& [k, v] : r.headers) {
      if (k == name) return v;
    }
    return "";
  }
  std::int64_t Scalar(const std::string& sql) {
    store::Database::Lease c = db_->Acquire();
    store::Statement st = c->Prepare(sql);
    st.Step();
    return st.Int(0);
  }
  std::optional<std::string> LastUsed(const std::string& token) {
    store::Database::Lease c = db_->Acquire();
    return store::FindToken(*c, token.substr(3, 16))->last_used_at;
  }
  std::int64_t PrincipalId(const std::string& name) {
    store::Database::Lease c = db_->Acquire();
    store::Statement st = c->Prepare("SELECT id FROM principals WHERE name = ?1");
    st.Bind(1, name);
    EXPECT_TRUE(st.Step());
    return st.Int(0);
  }

  SteadyTime now_ = SteadyTime{} + std::chrono::hours(1000);
  int request_count_ = 0;
  ModelTypeRegistry registry_ = ModelTypeRegistry::BuiltIn();
  Metrics metrics_;
  std::unique_ptr<store::Database> db_;
  std::unique_ptr<Api> api_;
  std::string admin_, clinician_, reader_;
};

// ---- scopes -----------------------------------------------------------------------------------

TEST_F(AuthTest, ReadScopeMayOnlyGet) {
  const std::string s = CreateSession(clinician_);
  EXPECT_EQ(Call("GET", "/v1/sessions", reader_).status, 200);
  EXPECT_EQ(Call("GET", "/v1/sessions/" + s, reader_).status, 200);
  EXPECT_EQ(Call("GET", "/v1/model-types", reader_).status, 200);
  const std::int64_t sessions = Scalar("SELECT count(*) FROM sessions");
  ApiResponse post =
      Call("POST", "/v1/sessions", reader_, R"({"model_type": "admets", "subject_id": "r"})");
  ASSERT_EQ(post.status, 403) << post.body;
  EXPECT_EQ(Code(post), "insufficient_scope");
  EXPECT_NE(Message(post).find("'clinician'"), std::string::npos) << Message(post);
  EXPECT_EQ(Body(post).at("error").at("details").at("required_scope"), "clinician");
  EXPECT_EQ(HeaderOf(post, "WWW-Authenticate"),
            R"(Bearer error="insufficient_scope", scope="clinician")");
  EXPECT_EQ(Call("POST", "/v1/sessions/" + s + "/observations", reader_, kObservation).status, 403);
  EXPECT_EQ(Call("PATCH", "/v1/sessions/" + s, reader_, R"({"safety": {"epsilon": 0.1}})").status,
            403);
  EXPECT_EQ(Call("POST", "/v1/sessions/" + s + "/archive", reader_).status, 403);
  ApiResponse replay = Call("POST", "/v1/replays?subject=r1&policy=bao", reader_, kReplayCsv,
                            "10.0.0.1", "text/csv");
  EXPECT_EQ(replay.status, 403);
  EXPECT_NE(Message(replay).find("'admin'"), std::string::npos) << Message(replay);
  EXPECT_EQ(Scalar("SELECT count(*) FROM sessions"), sessions) << "a refused POST writes nothing";
  EXPECT_EQ(Scalar("SELECT count(*) FROM observations"), 0);
  EXPECT_EQ(Body(Call("GET", "/v1/sessions/" + s, reader_)).at("state"), "active");
}

TEST_F(AuthTest, ClinicianScopeWritesClinicalDataButMayNotReplay) {
  const std::string s = CreateSession(clinician_);
  EXPECT_EQ(Call("GET", "/v1/sessions/" + s, clinician_).status, 200);
  EXPECT_EQ(Call("POST", "/v1/sessions/" + s + "/observations", clinician_, kObservation).status,
            201);
  EXPECT_EQ(
      Call("PATCH", "/v1/sessions/" + s, clinician_, R"({"safety": {"epsilon": 0.1}})").status,
      200);
  ApiResponse replay = Call("POST", "/v1/replays?subject=r1&policy=bao", clinician_, kReplayCsv,
                            "10.0.0.1", "text/csv");
  ASSERT_EQ(replay.status, 403) << replay.body;
  EXPECT_EQ(Code(replay), "insufficient_scope");
  EXPECT_EQ(Body(replay).at("error").at("details").at("required_scope"), "admin");
  EXPECT_EQ(Body(replay).at("error").at("details").at("token_scope"), "clinician");
}

TEST_F(AuthTest, AdminScopeMayDoEverything) {
  const std::string s = CreateSession(admin_);
  EXPECT_EQ(Call("GET", "/v1/sessions/" + s, admin_).status, 200);
  EXPECT_EQ(Call("POST", "/v1/sessions/" + s + "/observations", admin_, kObservation).status, 201);
  // Past the scope check: this Api has no models, so the replay itself answers 503.
  ApiResponse replay = Call(
      "POST", "/v1/replays", admin_,
      R"({"subject": "r1", "policy": "bao", "rows": [{"subject": "r1", "amplitude": 0.5, "ds": 0.1}]})");
  EXPECT_EQ(replay.status, 503) << replay.body;
  EXPECT_EQ(Code(replay), "models_unavailable");
}

TEST_F(AuthTest, TokensOfOnePrincipalShareItsSessionsWhateverTheirScope) {
  const std::string s = CreateSession(admin_);
  EXPECT_EQ(Call("GET", "/v1/sessions/" + s + "/observations", reader_).status, 200);
  const std::string bob = Issue("bob", Scope::kAdmin);
  EXPECT_EQ(Call("GET", "/v1/sessions/" + s, bob).status, 404) << "scope never crosses principals";
}

TEST_F(AuthTest, EveryRouteNeedsTheScopeOfItsMethod) {
  int checked = 0;
  for (const Route& r : api_->router().routes()) {
    const std::optional<Scope> scope = api_->RequiredScope(r);
    // Public: the probes, and the console's static files (server/ui; its API calls carry tokens).
    if (r.pattern == "/healthz" || r.pattern == "/readyz" || r.pattern == "/metrics" ||
        r.pattern == "/" || r.pattern.starts_with("/ui")) {
      EXPECT_FALSE(scope) << r.pattern;
      continue;
    }
    ASSERT_TRUE(scope) << r.method << " " << r.pattern << " must need a token";
    if (r.method == "GET") {
      EXPECT_EQ(*scope, Scope::kRead) << r.pattern;
    } else if (r.pattern == "/v1/replays") {
      EXPECT_EQ(*scope, Scope::kAdmin) << r.pattern;
    } else {
      EXPECT_EQ(*scope, Scope::kClinician) << r.method << " " << r.pattern;
    }
    ++checked;
  }
  EXPECT_GE(checked, 14);
}

// ---- expiry, revocation, last use ---------------------------------------------------------------

TEST_F(AuthTest, ExpiredTokensAreRefused) {
  const std::string expired = Issue("carol", Scope::kAdmin, "2001-01-01T00:00:00.000Z");
  ApiResponse r = Call("GET", "/v1/sessions", expired);
  ASSERT_EQ(r.status, 401) << r.body;
  EXPECT_EQ(Code(r), "unauthenticated");
  EXPECT_NE(Message(r).find("expired"), std::string::npos) << Message(r);
  EXPECT_EQ(HeaderOf(r, "WWW-Authenticate"), "Bearer");
  EXPECT_EQ(r.principal_id, 0);
  const std::string later = Issue("carol", Scope::kAdmin, UtcAfter(3600));
  EXPECT_EQ(Call("GET", "/v1/sessions", later).status, 200);
}

TEST_F(AuthTest, ARevokedTokenIsRefusedFromTheNextRequestOn) {
  EXPECT_EQ(Call("GET", "/v1/sessions", clinician_).status, 200);
  {
    store::Database::Lease c = db_->Acquire();
    ASSERT_TRUE(store::RevokeToken(*c, clinician_.substr(3, 16), NowUtc()));
    EXPECT_TRUE(store::RevokeToken(*c, clinician_.substr(3, 16), NowUtc())) << "idempotent";
    EXPECT_FALSE(store::RevokeToken(*c, "0000000000000000", NowUtc()));
  }
  ApiResponse r = Call("GET", "/v1/sessions", clinician_);
  ASSERT_EQ(r.status, 401);
  EXPECT_NE(Message(r).find("revoked"), std::string::npos) << Message(r);
  EXPECT_EQ(Call("GET", "/v1/sessions", admin_).status, 200) << "only that token";
}

TEST_F(AuthTest, AWrongSecretLooksLikeAnUnknownToken) {
  std::string forged = reader_;
  forged.back() = forged.back() == '0' ? '1' : '0';
  const ApiResponse wrong = Call("GET", "/v1/sessions", forged);
  const ApiResponse unknown =
      Call("GET", "/v1/sessions", "st_0000000000000000_" + std::string(64, 'a'));
  EXPECT_EQ(wrong.status, 401);
  EXPECT_EQ(Message(wrong), Message(unknown));
}

TEST_F(AuthTest, LastUsedIsRecordedAtMostOncePerMinutePerToken) {
  EXPECT_FALSE(LastUsed(reader_));
  ASSERT_EQ(Call("GET", "/v1/sessions", reader_).status, 200);
  ASSERT_TRUE(api_->FlushAccessRecords());
  ASSERT_TRUE(LastUsed(reader_));
  EXPECT_FALSE(LastUsed(admin_)) << "an unused token has no last use";
  const std::string sentinel = "2001-01-01T00:00:00.000Z";
  {
    store::Database::Lease c = db_->Acquire();
    c->Exec("UPDATE tokens SET last_used_at = '" + sentinel + "'");
  }
  now_ += seconds(30);
  ASSERT_EQ(Call("GET", "/v1/sessions", reader_).status, 200);
  ASSERT_TRUE(api_->FlushAccessRecords());
  EXPECT_EQ(LastUsed(reader_), sentinel) << "no write within the minute";
  now_ += seconds(31);
  ASSERT_EQ(Call("GET", "/v1/sessions", reader_).status, 200);
  ASSERT_TRUE(api_->FlushAccessRecords());
  ASSERT_TRUE(LastUsed(reader_));
  EXPECT_GT(*LastUsed(reader_), sentinel) << "recorded again after a minute";
  EXPECT_EQ(LastUsed(admin_), sentinel);
}

TEST_F(AuthTest, TheResponseCarriesThePrincipalForTheAccessLog) {
  const std::string s = CreateSession(clinician_);
  const std::int64_t alice = PrincipalId("alice");
  EXPECT_EQ(Call("GET", "/v1/sessions/" + s, reader_).principal_id, alice);
  const std::string bob = Issue("bob", Scope::kClinician);
  const ApiResponse not_found = Call("GET", "/v1/sessions/" + s, bob);
  EXPECT_EQ(not_found.status, 404);
  EXPECT_EQ(not_found.principal_id, PrincipalId("bob")) << "errors after authentication too";
  EXPECT_EQ(Call("POST", "/v1/sessions", reader_, "{}").principal_id, alice) << "403";
  EXPECT_EQ(Call("GET", "/v1/sessions", "").principal_id, 0) << "401";
  EXPECT_EQ(Call("GET", "/healthz", "").principal_id, 0);
}

// ---- per-principal rate -----------------------------------------------------------------------

TEST_F(AuthTest, APrincipalOverItsRateGets429WithRetryAfter) {
  ApiOptions o;
  o.rate_limit = {.requests_per_second = 2.0, .burst = 3};
  Open(o);
  for (int i = 0; i < 3; ++i) ASSERT_EQ(Call("GET", "/v1/sessions", reader_).status, 200) << i;
  // The principal's bucket is shared by all its tokens.
  ApiResponse r = Call("GET", "/v1/sessions", admin_);
  ASSERT_EQ(r.status, 429) << r.body;
  EXPECT_EQ(Code(r), "rate_limited");
  EXPECT_EQ(HeaderOf(r, "Retry-After"), "1");
  EXPECT_EQ(r.principal_id, PrincipalId("alice"));
  EXPECT_EQ(
      Call("POST", "/v1/sessions", clinician_, R"({"model_type": "admets", "subject_id": "r"})")
          .status,
      429);
  EXPECT_EQ(Scalar("SELECT count(*) FROM sessions"), 0) << "a throttled POST writes nothing";
  // Another principal has its own bucket.
  const std::string bob = Issue("bob", Scope::kRead);
  EXPECT_EQ(Call("GET", "/v1/sessions", bob).status, 200);
  // Half a second refills one request at 2 per second.
  now_ += std::chrono::milliseconds(500);
  EXPECT_EQ(Call("GET", "/v1/sessions", reader_).status, 200);
  EXPECT_EQ(Call("GET", "/v1/sessions", reader_).status, 429);
  // Idle for long enough, the whole burst is back.
  now_ += seconds(10);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(Call("GET", "/v1/sessions", reader_).status, 200) << i;
  EXPECT_EQ(Call("GET", "/v1/sessions", reader_).status, 429);
  EXPECT_EQ(Call("GET", "/healthz", "").status, 200) << "operations routes are not throttled";
}

TEST(RateLimiterTest, RetryAfterIsTheTimeToTheNextToken) {
  RateLimiter limiter({.requests_per_second = 0.1, .burst = 1});
  const SteadyTime t0{};
  int retry = 0;
  EXPECT_TRUE(limiter.Admit(7, t0, &retry));
  EXPECT_FALSE(limiter.Admit(7, t0, &retry));
  EXPECT_EQ(retry, 10);
  EXPECT_FALSE(limiter.Admit(7, t0 + seconds(4), &retry));
  EXPECT_EQ(retry, 6);
  EXPECT_TRUE(limiter.Admit(7, t0 + seconds(10), &retry));
}

TEST(RateLimiterTest, OffAdmitsEverythingAndTracksNothing) {
  RateLimiter limiter({.requests_per_second = 0.0, .burst = 1});
  int retry = 0;
  for (int i = 0; i < 1000; ++i) ASSERT_TRUE(limiter.Admit(1, SteadyTime{}, &retry));
  EXPECT_EQ(limiter.tracked_keys(), 0u);
}

TEST(RateLimiterTest, IdleBucketsAreDroppedAndMemoryIsBounded) {
  RateLimiter limiter({.requests_per_second = 10.0, .burst = 10, .max_keys = 100});
  SteadyTime t{};
  int retry = 0;
  for (std::int64_t k = 0; k < 1000; ++k) limiter.Admit(k, t, &retry);
  EXPECT_LE(limiter.tracked_keys(), 100u) << "never more than max_keys";
  // One second refills a bucket of 10 at 10 per second: every idle bucket is full and dropped.
  t += seconds(2);
  limiter.Admit(5000, t, &retry);
  EXPECT_EQ(limiter.tracked_keys(), 1u);
}

TEST(RateLimiterTest, OptionsAreValidated) {
  std::string why;
  EXPECT_TRUE(RateLimiter::Options{}.IsValid(&why));
  EXPECT_FALSE((RateLimiter::Options{.requests_per_second = -1.0}).IsValid(&why));
  EXPECT_FALSE((RateLimiter::Options{.requests_per_second = 1.0, .burst = 0}).IsValid(&why));
  ApiOptions o;
  o.rate_limit.burst = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("burst"), std::string::npos);
}

// ---- failed authentication per address
// -----------------------------------------------------------

TEST_F(AuthTest, TwentyFailuresInAMinuteRefuseTheAddressBeforeAnyTokenCheck) {
  const std::string bad = "st_0000000000000000_" + std::string(64, 'a');
  for (int i = 0; i < 20; ++i) {
    ApiResponse r = Call("GET", "/v1/sessions", bad, "", "192.0.2.7");
    ASSERT_EQ(r.status, 401) << i;
    now_ += seconds(1);
  }
  // Even a valid token is refused from that address now: the token is not even looked at.
  ApiResponse r = Call("GET", "/v1/sessions", admin_, "", "192.0.2.7");
  ASSERT_EQ(r.status, 429) << r.body;
  EXPECT_EQ(Code(r), "too_many_requests");
  // The oldest failure (20 s ago) leaves the one-minute window in 40 s.
  EXPECT_EQ(HeaderOf(r, "Retry-After"), "40");
  EXPECT_EQ(r.principal_id, 0);
  EXPECT_EQ(Call("GET", "/v1/sessions", admin_, "", "192.0.2.8").status, 200) << "other addresses";
  EXPECT_EQ(Call("GET", "/healthz", "", "", "192.0.2.7").status, 200);
  now_ += seconds(41);
  EXPECT_EQ(Call("GET", "/v1/sessions", admin_, "", "192.0.2.7").status, 200) << "the window slid";
}

TEST_F(AuthTest, EveryKindOfBadCredentialCountsButNoCredentialDoesNot) {
  for (int i = 0; i < 50; ++i)
    ASSERT_EQ(Call("GET", "/v1/sessions", "", "", "192.0.2.9").status, 401);
  EXPECT_EQ(Call("GET", "/v1/sessions", reader_, "", "192.0.2.9").status, 200)
      << "a request without Authorization is not a guess";
  std::string forged = reader_;
  forged.back() = forged.back() == '0' ? '1' : '0';
  const std::string expired = Issue("carol", Scope::kRead, "2001-01-01T00:00:00.000Z");
  const std::vector<std::string> headers = {"Basic dXNlcjpwYXNz", "Bearer nope", "Bearer " + forged,
                                            "Bearer " + expired};
  for (int i = 0; i < 20; ++i) {
    ApiRequest r;
    r.method = "GET";
    r.target = "/v1/sessions";
    r.peer_address = "192.0.2.9";
    r.headers["authorization"] = headers[static_cast<std::size_t>(i) % headers.size()];
    ASSERT_EQ(api_->Handle(r).status, 401) << i;
  }
  EXPECT_EQ(Call("GET", "/v1/sessions", reader_, "", "192.0.2.9").status, 429);
}

struct CapturedLog {
  std::vector<std::pair<std::string, json>> lines;
  AuthFailureLimiter::LogSink Sink() {
    return [this](const std::string& m, const json& f) { lines.emplace_back(m, f); };
  }
};

TEST(AuthFailureLimiterTest, AFloodWritesABoundedLogAndASummary) {
  CapturedLog log;
  AuthFailureLimiter limiter({.max_failures = 20, .window = seconds(60), .max_log_lines = 5},
                             log.Sink());
  SteadyTime t{};
  // 100 addresses x 100 failures in one window.
  for (int a = 0; a < 100; ++a) {
    for (int i = 0; i < 100; ++i) {
      limiter.RecordFailure(std::string("198.51.100.").append(std::to_string(a)), "unknown_token",
                            {}, t);
    }
  }
  ASSERT_EQ(log.lines.size(), 5u) << "at most max_log_lines detail lines a window";
  EXPECT_EQ(log.lines[0].first, "authentication failed");
  EXPECT_EQ(log.lines[0].second.at("address"), "198.51.100.0");
  EXPECT_EQ(log.lines[0].second.at("reason"), "unknown_token");
  EXPECT_EQ(log.lines[1].second.at("reason"), "unknown_token");
  EXPECT_EQ(log.lines[1].first, "authentication refused for this address: too many failures")
      << "the failure that makes the first address refused";
  // The next window starts with one summary line for everything not logged.
  t += seconds(61);
  limiter.RetryAfterSeconds("203.0.113.1", t);
  ASSERT_EQ(log.lines.size(), 6u);
  EXPECT_EQ(log.lines[5].first, "authentication failures not logged individually");
  EXPECT_EQ(log.lines[5].second.at("failures"), 100 * 100 - 5);
  EXPECT_EQ(log.lines[5].second.at("addresses"), 100);
  // A quiet window writes no summary.
  t += seconds(61);
  limiter.RetryAfterSeconds("203.0.113.1", t);
  EXPECT_EQ(log.lines.size(), 6u);
}

TEST(AuthFailureLimiterTest, TheFirstFailureOfAnAddressIsLoggedWithItsContextAndNoToken) {
  CapturedLog log;
  AuthFailureLimiter limiter({}, log.Sink());
  limiter.RecordFailure("192.0.2.1", "wrong_secret",
                        {{"request_id", "r-1"}, {"token_id", "0123456789abcdef"}}, SteadyTime{});
  ASSERT_EQ(log.lines.size(), 1u);
  const json& f = log.lines[0].second;
  EXPECT_EQ(f.at("address"), "192.0.2.1");
  EXPECT_EQ(f.at("reason"), "wrong_secret");
  EXPECT_EQ(f.at("request_id"), "r-1");
  EXPECT_EQ(f.at("failures_in_window"), 1);
}

TEST(AuthFailureLimiterTest, TrackedAddressesAreBounded) {
  AuthFailureLimiter limiter({.max_addresses = 50, .max_log_lines = 0}, nullptr);
  SteadyTime t{};
  for (int a = 0; a < 1000; ++a) limiter.RecordFailure(std::to_string(a), "x", {}, t);
  EXPECT_EQ(limiter.tracked_addresses(), 50u);
  // Addresses whose failures have left the window are forgotten.
  limiter.RecordFailure("late", "x", {}, t + seconds(61));
  EXPECT_EQ(limiter.tracked_addresses(), 1u);
}

TEST(AuthFailureLimiterTest, ZeroTurnsItOff) {
  AuthFailureLimiter limiter({.max_failures = 0}, nullptr);
  for (int i = 0; i < 100; ++i) limiter.RecordFailure("a", "x", {}, SteadyTime{});
  EXPECT_EQ(limiter.RetryAfterSeconds("a", SteadyTime{}), 0);
  EXPECT_EQ(limiter.tracked_addresses(), 0u);
}

// ---- the read audit
// -------------------------------------------------------------------------------

TEST_F(AuthTest, ReadsOfASessionsDataAreAuditedWithPrincipalAndRequestId) {
  const std::string s = CreateSession(clinician_);
  ASSERT_EQ(Call("POST", "/v1/sessions/" + s + "/observations", clinician_, kObservation).status,
            201);
  const std::string bob = Issue("bob", Scope::kRead);
  ASSERT_TRUE(api_->FlushAccessRecords());
  const std::int64_t before = Scalar("SELECT count(*) FROM audit_log");
  struct Read {
    std::string target;
    std::string action;
  };
  const std::vector<Read> reads = {{"/v1/sessions/" + s, "session.read"},
                                   {"/v1/sessions/" + s + "/observations", "observations.read"},
                                   {"/v1/sessions/" + s + "/suggestions", "suggestions.read"},
                                   {"/v1/sessions?subject=r1", "sessions.list"}};
  for (const Read& r : reads) ASSERT_EQ(Call("GET", r.target, reader_).status, 200) << r.target;
  // Refused reads are not reads of data.
  EXPECT_EQ(Call("GET", "/v1/sessions/" + s, bob).status, 404);
  EXPECT_EQ(Call("GET", "/v1/sessions/" + s + "/observations?page_size=0", reader_).status, 400);
  EXPECT_EQ(Call("GET", "/v1/model-types", reader_).status, 200) << "not a session's data";
  ASSERT_TRUE(api_->FlushAccessRecords());
  store::Database::Lease c = db_->Acquire();
  store::Statement st = c->Prepare(
      "SELECT principal_id, action, resource, request_id, detail FROM audit_log WHERE id > ?1 "
      "ORDER BY id");
  st.Bind(1, before);
  const std::int64_t alice = [&] {
    store::Statement p = c->Prepare("SELECT id FROM principals WHERE name = 'alice'");
    p.Step();
    return p.Int(0);
  }();
  std::size_t i = 0;
  for (; st.Step(); ++i) {
    ASSERT_LT(i, reads.size()) << "an unexpected audit row: " << st.Text(1);
    EXPECT_EQ(st.Int(0), alice);
    EXPECT_EQ(st.Text(1), reads[i].action);
    EXPECT_EQ(st.Text(3), "req-" + std::to_string(3 + i)) << reads[i].action;
    if (reads[i].action == "sessions.list") {
      EXPECT_TRUE(st.IsNull(2));
      EXPECT_EQ(json::parse(st.Text(4)).at("query").at("subject"), "r1");
    } else {
      EXPECT_EQ(st.Text(2), s);
    }
  }
  EXPECT_EQ(i, reads.size());
}

// GET /v1/sessions/{id}/audit: the session's trail for whoever may read the session (read
// scope is enough), oldest first, paged like the other lists, itself audited, 404 for other
// principals, and no token material anywhere in it.
TEST_F(AuthTest, TheSessionsAuditTrailIsReadableWithReadScopeAndHoldsNoTokenSecrets) {
  const std::string s = CreateSession(clinician_);
  const std::string other = CreateSession(clinician_);
  ASSERT_EQ(
      Call("PATCH", "/v1/sessions/" + s, clinician_, R"({"safety": {"epsilon": 0.1}})").status,
      200);
  ASSERT_EQ(Call("POST", "/v1/sessions/" + s + "/observations", clinician_, kObservation).status,
            201);
  ASSERT_EQ(
      Call("POST", "/v1/sessions/" + other + "/observations", clinician_, kObservation).status,
      201);
  ASSERT_EQ(Call("GET", "/v1/sessions/" + s, reader_).status, 200);
  ASSERT_TRUE(api_->FlushAccessRecords());

  const std::string target = "/v1/sessions/" + s + "/audit";
  ApiResponse r = Call("GET", target, reader_);
  ASSERT_EQ(r.status, 200) << r.body;
  const json items = Body(r).at("items");
  std::vector<std::string> actions;
  for (const json& row : items) {
    actions.push_back(row.at("action"));
    EXPECT_EQ(row.at("principal").at("name"), "alice");
    EXPECT_EQ(row.at("principal").at("id"), PrincipalId("alice"));
  }
  EXPECT_EQ(actions, (std::vector<std::string>{"session.create", "session.patch",
                                               "observation.create", "session.read"}));
  EXPECT_TRUE(Body(r).at("next_page_token").is_null());
  EXPECT_EQ(items.at(0).at("resource"), s);
  EXPECT_EQ(items.at(0).at("detail").at("subject_id"), "r1");
  EXPECT_EQ(items.at(1).at("detail").at("after").at("epsilon"), 0.1);
  EXPECT_EQ(items.at(2).at("detail").at("session_id"), s);
  EXPECT_EQ(items.at(3).at("request_id"), "req-6");
  for (const std::string& t : {admin_, clinician_, reader_}) {
    // st_<token id>_<secret>: neither the secret nor the id is in the trail.
    EXPECT_EQ(r.body.find(t.substr(20)), std::string::npos) << "a token secret in the audit";
    EXPECT_EQ(r.body.find(t.substr(3, 16)), std::string::npos) << "a token id in the audit";
  }

  // The read of the trail is audited: the next page holds it.
  ASSERT_TRUE(api_->FlushAccessRecords());
  ApiResponse p1 = Call("GET", target + "?page_size=3", reader_);
  ASSERT_EQ(p1.status, 200) << p1.body;
  EXPECT_EQ(Body(p1).at("items").size(), 3u);
  const std::string token = Body(p1).at("next_page_token");
  ApiResponse p2 = Call("GET", target + "?page_size=3&page_token=" + token, reader_);
  ASSERT_EQ(p2.status, 200) << p2.body;
  ASSERT_EQ(Body(p2).at("items").size(), 2u);
  EXPECT_EQ(Body(p2).at("items").at(0).at("action"), "session.read");
  EXPECT_EQ(Body(p2).at("items").at(1).at("action"), "audit.read");
  EXPECT_EQ(Body(p2).at("items").at(1).at("resource"), s);
  EXPECT_GT(Body(p2).at("items").at(0).at("id").get<std::int64_t>(),
            Body(p1).at("items").at(2).at("id").get<std::int64_t>());

  // changes_only leaves the reads out; anything but true / false is refused.
  ApiResponse changes = Call("GET", target + "?changes_only=true", reader_);
  ASSERT_EQ(changes.status, 200) << changes.body;
  const json changes_items = Body(changes).at("items");
  std::vector<std::string> changed;
  for (const json& row : changes_items) changed.push_back(row.at("action"));
  EXPECT_EQ(changed,
            (std::vector<std::string>{"session.create", "session.patch", "observation.create"}))
      << changes.body;
  ApiResponse bad = Call("GET", target + "?changes_only=yes", reader_);
  EXPECT_EQ(bad.status, 400);
  EXPECT_EQ(Body(bad).at("error").at("field"), "changes_only");

  // Refusals: another principal, another list's token, an unknown parameter, no token.
  EXPECT_EQ(Call("GET", target, Issue("bob", Scope::kAdmin)).status, 404);
  ApiResponse foreign = Call("GET",
                             target + "?page_token=" +
                                 Body(Call("GET", "/v1/sessions?page_size=1", reader_))
                                     .at("next_page_token")
                                     .get<std::string>(),
                             reader_);
  EXPECT_EQ(foreign.status, 400);
  EXPECT_EQ(Code(foreign), "invalid_page_token");
  EXPECT_EQ(Code(Call("GET", target + "?subject=r1", reader_)), "unknown_parameter");
  EXPECT_EQ(Call("GET", target, "").status, 401);
  EXPECT_EQ(Call("POST", target, clinician_).status, 405);
}

TEST_F(AuthTest, ReadsAreRefusedWhenTheirAuditCannotBeWritten) {
  // A file database (the writer and the handler each need a connection) whose write lock this
  // test holds, so the writer cannot commit. It takes one row (a batch of 1) and blocks; two
  // more fill the queue of 2, and the fourth read finds no room.
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("safetune-auth-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  api_.reset();
  db_.reset();
  std::string why;
  db_ = store::Database::Open({.path = (dir / "a.db").string(), .connections = 3}, &why);
  ASSERT_TRUE(db_) << why;
  ApiOptions o;
  o.access_recorder.queue_limit = 2;
  o.access_recorder.max_batch = 1;
  // Long enough for the writer to take its batch on a loaded machine; the refused read waits it.
  o.access_recorder.enqueue_timeout = std::chrono::milliseconds(1000);
  o.access_recorder.last_used_granularity = std::chrono::hours(1);
  o.clock = [this] { return now_; };
  api_ = std::make_unique<Api>(*db_, registry_, metrics_, o);
  const std::string token = Issue("alice", Scope::kAdmin);
  const std::string s = CreateSession(token);
  ASSERT_TRUE(api_->FlushAccessRecords());
  {
    std::unique_lock<std::mutex> write_lock(db_->write_mutex());
    for (int i = 0; i < 3; ++i) EXPECT_EQ(Call("GET", "/v1/sessions/" + s, token).status, 200);
    ApiResponse r = Call("GET", "/v1/sessions/" + s, token);
    EXPECT_EQ(r.status, 503) << r.body;
    EXPECT_EQ(Code(r), "audit_unavailable");
    EXPECT_FALSE(HeaderOf(r, "Retry-After").empty());
  }
  ASSERT_TRUE(api_->FlushAccessRecords());
  EXPECT_EQ(Scalar("SELECT count(*) FROM audit_log WHERE action = 'session.read'"), 3)
      << "every read that was answered is audited, the refused one is not";
  EXPECT_EQ(Call("GET", "/v1/sessions/" + s, token).status, 200) << "recovers once writable";
  api_.reset();  // writes what is queued
  EXPECT_EQ(Scalar("SELECT count(*) FROM audit_log WHERE action = 'session.read'"), 4);
  db_.reset();
  std::filesystem::remove_all(dir);
}

TEST(AccessRecorderTest, ManyReadsFromManyThreadsAreAllWrittenInFewTransactions) {
  std::string why;
  std::unique_ptr<store::Database> db = store::Database::Open({.path = ":memory:"}, &why);
  ASSERT_TRUE(db) << why;
  AccessRecorder recorder(*db, {.queue_limit = 64, .max_batch = 256});
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&recorder, t] {
      for (int i = 0; i < 500; ++i) {
        ASSERT_TRUE(recorder.RecordAudit({std::nullopt, "session.read", "ses_" + std::to_string(t),
                                          std::to_string(i), std::nullopt},
                                         NowUtc()));
      }
    });
  }
  for (std::thread& t : threads) t.join();
  ASSERT_TRUE(recorder.Flush());
  const AccessRecorder::Stats stats = recorder.stats();
  EXPECT_EQ(stats.committed, 2000u);
  EXPECT_LT(stats.batches, 2000u / 4) << "batched";
  store::Database::Lease c = db->Acquire();
  store::Statement st = c->Prepare("SELECT count(*) FROM audit_log");
  st.Step();
  EXPECT_EQ(st.Int(0), 2000);
  // Per thread, the rows are in the order they were recorded.
  store::Statement order = c->Prepare(
      "SELECT count(*) FROM audit_log a JOIN audit_log b ON a.resource = b.resource "
      "AND a.id < b.id AND CAST(a.request_id AS INTEGER) > CAST(b.request_id AS INTEGER)");
  order.Step();
  EXPECT_EQ(order.Int(0), 0);
}

// ---- the token CLI's helpers
// ------------------------------------------------------------------------

TEST(TokenIssuerTest, LifetimesAreDaysHoursOrNever) {
  std::string why;
  EXPECT_EQ(cli::ParseLifetime("90d", &why).value(), std::chrono::hours(90 * 24));
  EXPECT_EQ(cli::ParseLifetime("12h", &why).value(), std::chrono::hours(12));
  EXPECT_EQ(cli::ParseLifetime("never", &why).value(), std::nullopt);
  for (const char* bad :
       {"", "90", "d", "0d", "0h", "-1d", "1.5d", "3651d", "1m", "90D", "never!"}) {
    EXPECT_FALSE(cli::ParseLifetime(bad, &why)) << bad;
    EXPECT_FALSE(why.empty()) << bad;
  }
}

TEST(TokenIssuerTest, TheFirstTokenIsIssuedOnceAndOnlyWhenDelivered) {
  std::string why;
  std::unique_ptr<store::Database> db = store::Database::Open({.path = ":memory:"}, &why);
  ASSERT_TRUE(db) << why;
  const auto count = [&] {
    store::Database::Lease c = db->Acquire();
    store::Statement st = c->Prepare("SELECT count(*) FROM tokens");
    st.Step();
    return st.Int(0);
  };
  cli::FirstTokenSummary failed =
      cli::IssueFirstTokenIfNone(*db, "admin", [](const std::string&, std::string* w) {
        *w = "disk full";
        return false;
      });
  EXPECT_EQ(failed.status, cli::FirstTokenStatus::kFailed);
  EXPECT_EQ(failed.message, "disk full");
  EXPECT_EQ(count(), 0) << "a token nobody received is not stored";
  std::string delivered;
  cli::FirstTokenSummary ok =
      cli::IssueFirstTokenIfNone(*db, "admin", [&](const std::string& t, std::string*) {
        delivered = t;
        return true;
      });
  EXPECT_EQ(ok.status, cli::FirstTokenStatus::kIssued);
  EXPECT_EQ(delivered.rfind("st_", 0), 0u);
  EXPECT_EQ(count(), 1);
  {
    store::Database::Lease c = db->Acquire();
    const std::optional<store::TokenRow> row = store::FindToken(*c, delivered.substr(3, 16));
    ASSERT_TRUE(row);
    EXPECT_EQ(row->scope, "admin");
    EXPECT_FALSE(row->expires_at);
  }
  EXPECT_EQ(cli::IssueFirstTokenIfNone(*db, "admin",
                                       [](const std::string&, std::string*) {
                                         ADD_FAILURE() << "delivered twice";
                                         return true;
                                       })
                .status,
            cli::FirstTokenStatus::kNotNeeded);
}

TEST(TokenIssuerTest, SecretFilesAre0600WhateverTheUmaskAndReplaceWhatWasThere) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("safetune-secret-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::filesystem::path file = dir / "db.admin-token";
  {
    std::ofstream stale(file);
    stale << "old";
  }
  std::filesystem::permissions(file, std::filesystem::perms::all);  // 0777
  const mode_t old_umask = ::umask(0);
  std::string why;
  const bool ok = cli::WriteSecretFile(file, "st_secret\n", &why);
  ::umask(old_umask);
  ASSERT_TRUE(ok) << why;
  struct stat st {};
  ASSERT_EQ(::stat(file.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  std::ifstream in(file);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(text, "st_secret\n");
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir), {}), 1) << "no temp file left";
  EXPECT_FALSE(cli::WriteSecretFile(dir / "missing-dir" / "f", "x", &why));
  EXPECT_FALSE(why.empty());
  std::filesystem::remove_all(dir);
}

// ---- the migration
// ---------------------------------------------------------------------------------

TEST(TokenMigrationTest, TokensIssuedBeforeScopesKeepFullAccessAndNeverExpire) {
  store::Connection db = store::Connection::Open(":memory:");
  const std::vector<store::Migration>& all = store::EmbeddedMigrations();
  // Everything before 0004_token_lifecycle, then a token of that time, then the rest.
  std::vector<store::Migration> before;
  for (const store::Migration& m : all) {
    if (std::string(m.name) == "0004_token_lifecycle") break;
    before.push_back(m);
  }
  ASSERT_LT(before.size(), all.size()) << "no 0004_token_lifecycle migration";
  ASSERT_TRUE(store::ApplyMigrations(db, before).IsUsable());
  db.Exec("INSERT INTO principals(name, created_at) VALUES ('old', '2026-01-01T00:00:00.000Z')");
  db.Exec(
      "INSERT INTO tokens(token_id, principal_id, secret_sha256, created_at) "
      "VALUES ('00000000000000aa', 1, zeroblob(32), '2026-01-01T00:00:00.000Z')");
  const store::MigrationSummary s = store::ApplyMigrations(db);
  ASSERT_TRUE(s.IsUsable()) << s.BriefReport();
  const std::optional<store::TokenRow> row = store::FindToken(db, "00000000000000aa");
  ASSERT_TRUE(row);
  EXPECT_EQ(row->scope, "admin");
  EXPECT_FALSE(row->expires_at);
  EXPECT_FALSE(row->last_used_at);
  EXPECT_FALSE(row->name);
  EXPECT_THROW(db.Exec("UPDATE tokens SET scope = 'root'"), store::StoreError);
}

}  // namespace
}  // namespace safetune::api
