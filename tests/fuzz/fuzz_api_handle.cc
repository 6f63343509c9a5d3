// fuzz_api_handle: Api::Handle (every route, the router, authentication, body decoding and
// validation, the handlers' transactions) over an in-memory database, as the HTTP layer calls it
// once a request has been read.
//
// The input is an HTTP-like text, so that seeds are readable and mutations stay structured:
//
//   METHOD\n
//   TARGET\n
//   name: value\n        (any number of header lines; names are lower-cased, as the HTTP layer
//   \n                    does; a line without ':' is a header with an empty value)
//   BODY                  (the rest of the input, any bytes)
//
// Placeholders make the deep paths reachable: "$TOKEN" (in a header value) is alice's valid
// admin bearer token, "$READER" alice's read-scope token (403 on writes), "$BOB" bob's; "$SESSION"
// (target, headers, body) is alice's seeded session,
// "$OTHER" bob's (alice must get 404), "$SUGGESTION" the seeded pending suggestion of $SESSION
// (with an LP, so /milp answers 200). A missing field is empty (an empty method or target).
//
// Invariants, checked on every response (a violation aborts, libFuzzer saves the input):
//   - the status is one of the documented set (api/openapi.yaml, README): 500 is a defect here,
//     since an in-memory database cannot fail for reasons outside the code; 429 cannot happen
//     either: the per-principal and failed-auth limits are off, as their options allow for
//     harnesses (on, every input past the first few hundred per second would be a 429);
//   - a JSON response body parses and is an object; for status >= 400 it has the one error shape
//     {"error": {"code": non-empty string, "message": string, ["field": string],
//                "request_id": the request's id}};
//   - 405 carries Allow, 401 WWW-Authenticate, and every response X-Request-Id.
//
// No ADMETS advisor is loaded: a suggestion costs a GP fit and a CBC solve (tens of ms, far more
// under ASan), which would cut the executions per second by orders of magnitude and turn replays
// into -timeout hits, while everything the request controls (lease, Idempotency-Key, replay rows
// and CSV) is validated before AdvisorRegistry::Require. The suggestion,
// posterior and replay routes therefore end in 503 models_unavailable once their input is valid.
//
// The database is recreated every kRunsPerWorld inputs, so it stays small; within one world,
// inputs see each other's writes (a crash that needs state is reproduced by its run's prefix:
// libFuzzer's -runs on a single file starts from a fresh world).
//
// FUZZ_API_TRACE=1 prints each response's status and the start of its body (to check that the
// seeds reach what they are meant to: build/fuzz/fuzz_api_handle
// tests/fuzz/corpus/fuzz_api_handle/*).
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <set>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "models/model_type.h"
#include "server/api/api.h"
#include "server/api/metrics.h"
#include "server/cli/token_issuer.h"
#include "server/store/database.h"
#include "server/store/health_probe.h"
#include "server/store/repository.h"

namespace {

using nlohmann::json;
using safetune::api::Api;
using safetune::api::ApiRequest;
using safetune::api::ApiResponse;

constexpr int kRunsPerWorld = 500;
constexpr const char* kRequestId = "fuzz-req-1";

[[noreturn]] void Fail(const char* what, const ApiRequest& req, const ApiResponse& r) {
  std::fprintf(stderr,
               "fuzz_api_handle invariant violated: %s\n  request: %s %s\n  status: %d\n"
               "  content-type: %s\n  body: %.2000s\n",
               what, req.method.c_str(), req.target.c_str(), r.status, r.content_type.c_str(),
               r.body.c_str());
  std::abort();
}

std::string Replace(std::string s, std::string_view from, const std::string& to) {
  for (std::size_t pos = s.find(from); pos != std::string::npos;
       pos = s.find(from, pos + to.size())) {
    s.replace(pos, from.size(), to);
  }
  return s;
}

// Everything one database lives with: the Api, two principals, seeded resources.
struct World {
  safetune::ModelTypeRegistry registry = safetune::ModelTypeRegistry::BuiltIn();
  safetune::api::Metrics metrics;
  std::unique_ptr<safetune::store::Database> db;
  std::unique_ptr<safetune::store::HealthProbe> probe;  // run by hand, no thread
  std::unique_ptr<Api> api;
  std::string alice_token;
  std::string reader_token;
  std::string bob_token;
  std::string session;
  std::string other_session;
  std::string suggestion;
  int runs = 0;

  static std::unique_ptr<World> Make() {
    auto w = std::make_unique<World>();
    std::string why;
    w->db = safetune::store::Database::Open({.path = ":memory:"}, &why);
    if (!w->db) {
      std::fprintf(stderr, "fuzz_api_handle: cannot open the database: %s\n", why.c_str());
      std::abort();
    }
    safetune::api::ApiOptions options;
    options.rate_limit.requests_per_second = 0.0;  // off: see the invariants above
    options.auth_failures.max_failures = 0;
    w->api = std::make_unique<Api>(*w->db, w->registry, w->metrics, options);
    // /readyz and /metrics answer from the probe's last result: one probe per world (a world
    // lasts far less than the probe's 5 s staleness bound, so /readyz is 200 throughout).
    w->probe = std::make_unique<safetune::store::HealthProbe>(
        *w->db, safetune::store::HealthProbe::Options{});
    w->api->AttachHealthProbe(w->probe.get());
    w->alice_token = safetune::cli::IssueToken(*w->db, "alice", &why).value();
    w->bob_token = safetune::cli::IssueToken(*w->db, "bob", &why).value();
    w->reader_token =
        safetune::cli::IssueToken(
            *w->db, {.principal = "alice", .label = "reader", .scope = safetune::api::Scope::kRead},
            &why)
            .value();
    w->session = w->Seed("POST", "/v1/sessions", w->alice_token,
                         R"({"model_type":"admets","subject_id":"rat1","name":"seeded","seed":7})");
    w->other_session = w->Seed("POST", "/v1/sessions", w->bob_token,
                               R"({"model_type":"admets","subject_id":"rat9"})");
    w->Seed("POST", "/v1/sessions/" + w->session + "/observations", w->alice_token,
            R"({"setting":{"amplitude":0.5},"outcome":{"ds":0.2},"status":"completed"})");
    w->suggestion = w->SeedSuggestion();
    w->probe->RunOnce();
    return w;
  }

  // A pending suggestion of $SESSION with an LP, as the advisor would have stored it.
  std::string SeedSuggestion() {
    safetune::store::Database::Lease conn = db->Acquire();
    safetune::store::WriteTransaction tx(conn);
    safetune::store::SuggestionRow row;
    row.id = "sug_000000000000000000000001";
    row.session_id = session;
    row.state = "pending";
    row.setting_json = R"({"amplitude":1.0})";
    row.provenance_json = R"({"policy":"meta","milp":{"solver_seconds":0.01,"status":"optimal"}})";
    row.milp_lp = "\\ fuzz seed\nMaximize\n obj: x\nSubject To\n c1: x <= 1\nEnd\n";
    row.lease_expires_at = "2999-01-01T00:00:00.000Z";
    row.created_at = "2026-12-16T00:00:00.000Z";
    std::string id = safetune::store::InsertSuggestion(*conn, std::move(row)).id;
    tx.Commit();
    return id;
  }

  // A request every world starts with; returns the created resource's id.
  std::string Seed(const std::string& method, const std::string& target, const std::string& token,
                   const std::string& body) {
    ApiRequest r;
    r.method = method;
    r.target = target;
    r.body = body;
    r.headers = {{"authorization", "Bearer " + token}, {"content-type", "application/json"}};
    const ApiResponse resp = api->Handle(r);
    if (resp.status != 201) {
      std::fprintf(stderr, "fuzz_api_handle: seeding %s %s failed: %d %s\n", method.c_str(),
                   target.c_str(), resp.status, resp.body.c_str());
      std::abort();
    }
    return json::parse(resp.body).at("id").get<std::string>();
  }

  // An input that archives $SESSION would close its write paths (409 session_archived) for the
  // rest of the world; the harness opens it again before every input (the archive path itself
  // is still reached by every input that archives it).
  void KeepSessionActive() {
    safetune::store::Database::Lease conn = db->Acquire();
    safetune::store::Statement st =
        conn->Prepare("UPDATE sessions SET state = 'active' WHERE id = ?1 AND state <> 'active'");
    st.Bind(1, session);
    st.Run();
  }

  std::string Expand(std::string s) const {
    s = Replace(std::move(s), "$TOKEN", alice_token);
    s = Replace(std::move(s), "$BOB", bob_token);
    s = Replace(std::move(s), "$READER", reader_token);
    s = Replace(std::move(s), "$SESSION", session);
    s = Replace(std::move(s), "$OTHER", other_session);
    return Replace(std::move(s), "$SUGGESTION", suggestion);
  }
};

// Cuts the next line ('\n'-terminated, without it) off the front of `in`.
std::string_view NextLine(std::string_view* in) {
  const std::size_t nl = in->find('\n');
  std::string_view line = in->substr(0, nl);
  in->remove_prefix(nl == std::string_view::npos ? in->size() : nl + 1);
  return line;
}

ApiRequest Decode(std::string_view in, const World& w) {
  ApiRequest r;
  r.method = std::string(NextLine(&in));
  r.target = w.Expand(std::string(NextLine(&in)));
  while (!in.empty()) {
    std::string_view line = NextLine(&in);
    if (line.empty()) break;
    const std::size_t colon = line.find(':');
    std::string name(line.substr(0, colon));
    for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    std::string_view value = colon == std::string_view::npos ? "" : line.substr(colon + 1);
    while (!value.empty() && value.front() == ' ') value.remove_prefix(1);
    r.headers[name] = w.Expand(std::string(value));  // a repeated name: the last one wins
  }
  r.body = w.Expand(std::string(in));
  r.request_id = kRequestId;
  r.peer_address = "127.0.0.1";
  return r;
}

bool HasHeader(const ApiResponse& r, const std::string& name) {
  for (const auto& [k, v] : r.headers) {
    if (k == name) return true;
  }
  return false;
}

void Check(const ApiRequest& req, const ApiResponse& r) {
  static const std::set<int> kDocumented = {200, 201, 302, 400, 401, 403, 404,
                                            405, 409, 413, 415, 422, 503};
  if (!kDocumented.count(r.status)) Fail("status outside the documented set", req, r);
  // 302 is the console's redirect of / and /ui to /ui/ (server/ui), and nothing else.
  if (r.status == 302 && !HasHeader(r, "Location")) Fail("302 without Location", req, r);
  if (!HasHeader(r, "X-Request-Id")) Fail("no X-Request-Id", req, r);
  if (r.status == 405 && !HasHeader(r, "Allow")) Fail("405 without Allow", req, r);
  if (r.status == 401 && !HasHeader(r, "WWW-Authenticate"))
    Fail("401 without WWW-Authenticate", req, r);
  if (r.content_type.rfind("application/json", 0) != 0) {
    if (r.status >= 400) Fail("an error that is not JSON", req, r);
    return;
  }
  const json body = json::parse(r.body, nullptr, /*allow_exceptions=*/false);
  if (body.is_discarded()) Fail("the JSON body does not parse", req, r);
  if (!body.is_object()) Fail("the JSON body is not an object", req, r);
  if (r.status < 400) return;
  if (body.size() != 1 || !body.contains("error") || !body.at("error").is_object()) {
    Fail("an error body that is not {\"error\": {...}}", req, r);
  }
  const json& e = body.at("error");
  if (!e.contains("code") || !e.at("code").is_string() || e.at("code").get<std::string>().empty()) {
    Fail("error.code missing or empty", req, r);
  }
  if (!e.contains("message") || !e.at("message").is_string()) Fail("error.message missing", req, r);
  if (e.contains("field") && !e.at("field").is_string()) Fail("error.field not a string", req, r);
  if (e.value("request_id", std::string()) != kRequestId) Fail("error.request_id wrong", req, r);
  for (auto it = e.begin(); it != e.end(); ++it) {
    static const std::set<std::string> kMembers = {"code", "message", "field", "request_id",
                                                   "details"};
    if (!kMembers.count(it.key())) Fail("an error member outside the error shape", req, r);
  }
}

std::unique_ptr<World> world;

}  // namespace

// The first world is made before any input: OpenSSL allocates its random generator's state on
// first use and keeps it in thread-local storage, which LeakSanitizer would otherwise report
// against whichever input ran first.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  world = World::Make();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (!world || world->runs >= kRunsPerWorld) {
    world.reset();  // the old database closes before the new one opens
    world = World::Make();
  }
  ++world->runs;
  world->KeepSessionActive();
  const ApiRequest req =
      Decode(std::string_view(reinterpret_cast<const char*>(data), size), *world);
  (void)world->api->NeedsWorker(req);
  const ApiResponse r = world->api->Handle(req);
  static const bool trace = std::getenv("FUZZ_API_TRACE") != nullptr;
  if (trace) {
    std::fprintf(stderr, "fuzz_api_handle: %d %s %s %.200s\n", r.status, req.method.c_str(),
                 req.target.c_str(), r.body.c_str());
  }
  Check(req, r);
  return 0;
}
