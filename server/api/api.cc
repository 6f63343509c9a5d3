#include "server/api/api.h"

#include <cassert>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <limits>

#include "models/admets/admets_replay.h"
#include "models/admets/dataset.h"
#include "models/admets/rat_twin.h"
#include "server/api/json_input.h"
#include "server/api/page_token.h"
#include "server/api/text.h"
#include "server/log.h"
#include "server/service/crypto.h"
#include "server/store/repository.h"

namespace safetune::api {

namespace {

using nlohmann::json;

constexpr std::size_t kMaxIdLength = 64;
constexpr std::size_t kMaxSubjectLength = 128;
constexpr std::size_t kMaxNameLength = 128;
constexpr std::size_t kMaxIdempotencyKeyLength = 128;
constexpr const char* kObservationStatuses[] = {"completed", "failed", "aborted", "adverse"};
constexpr const char* kDefaultPolicy = "meta";

ApiError FromFieldError(const FieldError& fe) {
  if (fe.kind == FieldError::Kind::kMalformed) {
    return ApiError::BadRequest(fe.code.empty() ? "invalid_argument" : fe.code,
                                fe.field + " " + fe.message, fe.field);
  }
  ApiError e = ApiError::Unprocessable(fe.field + " " + fe.message, fe.field);
  if (!fe.code.empty()) e.code = fe.code;
  return e;
}

// Storage faults (store::StorageFault) are the disk's, not the request's: 503
// storage_unavailable. Retry-After when the fault can clear without a restore (space freed,
// permissions restored, a transient I/O error); a damaged file cannot, so no Retry-After invites
// a retry loop.
constexpr int kStorageRetryAfterSeconds = 5;
ApiError StorageUnavailable(store::StorageFault fault, std::string message) {
  ApiError e{503, "storage_unavailable", std::move(message), "", {}};
  if (fault != store::StorageFault::kCorrupt) {
    e.headers.push_back({"Retry-After", std::to_string(kStorageRetryAfterSeconds)});
  }
  return e;
}

// Metric labels must have bounded cardinality: unknown methods are counted as "other".
std::string MethodLabel(const std::string& method) {
  for (const char* m : {"GET", "POST", "PATCH", "PUT", "DELETE", "HEAD", "OPTIONS"}) {
    if (method == m) return method;
  }
  return "other";
}

void ThrowIf(const std::optional<ApiError>& e) {
  if (e) throw *e;
}

// The media type of a Content-Type value, lower case, without parameters.
std::string MediaType(const std::string& content_type) {
  std::string ct;
  for (char c : content_type) ct.push_back(static_cast<char>(std::tolower(c)));
  const std::string base = ct.substr(0, ct.find(';'));
  std::size_t b = base.find_first_not_of(' ');
  std::size_t e = base.find_last_not_of(' ');
  return b == std::string::npos ? std::string() : base.substr(b, e - b + 1);
}

bool IsJsonContentType(const std::string& content_type) {
  return MediaType(content_type) == "application/json";
}

bool IsCsvContentType(const std::string& content_type) {
  return MediaType(content_type) == "text/csv";
}

int PageSize(const RouteParams& params, const ApiOptions& options) {
  auto it = params.query.find("page_size");
  if (it == params.query.end()) return options.default_page_size;
  const std::string& s = it->second;
  int n = 0;
  bool ok = !s.empty() && s.size() <= 4;
  for (char c : s) {
    ok = ok && c >= '0' && c <= '9';
    if (ok) n = n * 10 + (c - '0');
  }
  if (!ok || n < 1 || n > options.max_page_size) {
    throw ApiError::BadRequest(
        "invalid_argument",
        "page_size must be an integer in [1, " + std::to_string(options.max_page_size) + "]",
        "page_size");
  }
  return n;
}

void RejectUnknownQuery(const RouteParams& params, const std::vector<std::string>& allowed) {
  for (const auto& [key, value] : params.query) {
    if (std::find(allowed.begin(), allowed.end(), key) == allowed.end()) {
      throw ApiError::BadRequest("unknown_parameter", "unknown query parameter '" + key + "'",
                                 key);
    }
  }
}

json DecodeBody(const ApiRequest& request) {
  Decoded<json> d = ParseBody(request.body);
  if (!d.ok()) throw d.error;
  return *std::move(d.value);
}

json SessionToJson(const store::SessionRow& r) {
  return {{"id", r.id},
          {"model_type", r.model_type},
          {"subject_id", r.subject_id},
          {"name", r.name ? json(*r.name) : json(nullptr)},
          {"space", json::parse(r.space_json)},
          // Normalized: a spec stored before declared-safe settings existed shows them empty.
          {"safety", SafetySpec::FromStored(json::parse(r.safety_json)).ToJson()},
          {"lambda", r.lambda},
          {"policy", r.policy},
          {"seed", r.seed},
          {"state", r.state},
          {"observation_count", r.observation_count},
          {"created_at", r.created_at},
          {"updated_at", r.updated_at}};
}

json ObservationToJson(const store::ObservationRow& r) {
  return {{"id", r.id},
          {"session_id", r.session_id},
          {"seq", r.seq},
          {"setting", json::parse(r.setting_json)},
          {"outcome", r.outcome_json ? json::parse(*r.outcome_json) : json(nullptr)},
          {"status", r.status},
          {"suggestion_id", r.suggestion_id ? json(*r.suggestion_id) : json(nullptr)},
          {"idempotency_key", r.idempotency_key ? json(*r.idempotency_key) : json(nullptr)},
          {"created_at", r.created_at}};
}

SessionConfig ConfigOf(const store::SessionRow& r) {
  SessionConfig c;
  c.space = json::parse(r.space_json);
  c.safety = SafetySpec::FromStored(json::parse(r.safety_json));
  c.lambda = r.lambda;
  return c;
}

store::SessionRow LoadSession(store::Connection& db, const Principal& p, const RouteParams& params) {
  const std::string& id = params.path.at("id");
  std::optional<store::SessionRow> row = store::FindSession(db, p.id, id);
  if (!row) throw ApiError::NotFound("no session '" + id + "'");
  return *std::move(row);
}

std::string ValidIdempotencyKey(const ApiRequest& request) {
  const std::string key = request.Header("idempotency-key");
  if (key.empty()) return key;
  bool ok = key.size() <= kMaxIdempotencyKeyLength;
  for (unsigned char c : key) ok = ok && c > 0x20 && c < 0x7f;
  if (!ok) {
    throw ApiError::BadRequest(
        "invalid_idempotency_key",
        "Idempotency-Key must be 1 to 128 visible ASCII characters", "Idempotency-Key");
  }
  return key;
}

std::uint64_t RandomSeed() {
  const std::string hex = service::RandomHex(6);  // 48 bits: exact in every JSON parser
  return std::stoull(hex, nullptr, 16);
}


json SuggestionToJson(const store::SuggestionRow& r, const std::string& now) {
  // A pending suggestion whose lease has run out is expired, whether or not a later ask has
  // recorded that yet (ISO-8601 UTC strings of one format compare as times).
  const std::string state =
      r.state == "pending" && r.lease_expires_at <= now ? std::string("expired") : r.state;
  json provenance = json::parse(r.provenance_json);
  const bool has_milp = provenance.contains("milp") && !provenance.at("milp").is_null();
  return {{"id", r.id},
          {"session_id", r.session_id},
          {"seq", r.seq},
          {"state", state},
          {"setting", json::parse(r.setting_json)},
          {"provenance", std::move(provenance)},
          {"milp_url", has_milp ? json("/v1/sessions/" + r.session_id + "/suggestions/" + r.id +
                                       "/milp")
                                : json(nullptr)},
          {"idempotency_key", r.idempotency_key ? json(*r.idempotency_key) : json(nullptr)},
          {"lease_expires_at", r.lease_expires_at},
          {"created_at", r.created_at}};
}

void RequireAdmets(const store::SessionRow& s) {
  if (s.model_type != admets::kModelTypeName) {
    throw ApiError::Unprocessable("model type '" + s.model_type +
                                      "' has no suggestions or posterior on this server",
                                  "model_type");
  }
}

// The advisor's view of a session: its configuration and every stored observation.
service::AdviceInput AdviceInputOf(store::Connection& db, const store::SessionRow& s,
                                   int max_points) {
  service::AdviceInput in;
  in.session_id = s.id;
  in.session_seed = s.seed;
  in.policy = s.policy;
  in.lambda1 = s.lambda;
  const SessionConfig config = ConfigOf(s);
  in.space = admets::AdmetsModelType::SpaceOf(config);
  in.safety = config.safety;
  in.observation_count = s.observation_count;
  const std::vector<store::ObservationRow> rows =
      store::ListObservations(db, s.id, 0, std::numeric_limits<int>::max());
  int points = 0;
  for (const store::ObservationRow& r : rows) {
    service::AdviceObservation o;
    o.amplitude = json::parse(r.setting_json).at("amplitude").get<double>();
    o.status = r.status;
    if (r.outcome_json) {
      o.ds = json::parse(*r.outcome_json).at("ds").get<double>();
      ++points;
    }
    in.observations.push_back(o);
  }
  // The risk budget's state: what the consumed suggestions (those an observation named) spent.
  for (const store::SuggestionRow& r :
       store::ListSuggestions(db, s.id, 0, std::numeric_limits<int>::max())) {
    if (r.state != "consumed") continue;
    ++in.consumed_suggestions;
    in.risk_spent += service::AdmetsAdvisor::RiskSpentBy(json::parse(r.provenance_json));
  }
  if (points > max_points) {
    throw ApiError::Unprocessable("the session has " + std::to_string(points) +
                                      " observations with data; this server models at most " +
                                      std::to_string(max_points),
                                  "observations");
  }
  return in;
}

ApiError AdviceError(const service::Advice& a) {
  using S = service::Advice::Status;
  switch (a.status) {
    case S::kNoSafeSetting: {
      ApiError e = ApiError::Conflict("no_safe_setting", a.message);
      e.details = {{"reason", a.provenance.value("reason", "")},
                   {"safe_set_size", 0},
                   {"last_safe_setting", a.provenance.value("last_safe_setting", json(nullptr))}};
      return e;
    }
    case S::kPolicyUnavailable:
      return ApiError{503, "policy_unavailable", a.message, "policy", {}};
    case S::kModelFailure: {
      ApiError e = ApiError::Unprocessable(a.message, "observations");
      e.code = "model_failure";
      return e;
    }
    case S::kSolverFailure:
      return ApiError{503, "solver_failure", a.message, "", {}};
    case S::kOk:
    case S::kInvalidInput:
      break;
  }
  LogError("policy rejected its inputs", {{"error", a.message}});
  return ApiError{500, "internal", "internal error (see the server log)", "", {}};
}

// A non-negative integer parameter given as a query string value or a JSON member.
long long IntegerParam(const json& value, const std::string& name, long long lo, long long hi) {
  long long v = 0;
  bool ok = false;
  if (value.is_number_integer()) {
    v = value.get<long long>();
    ok = true;
  } else if (value.is_string()) {
    const std::string s = value.get<std::string>();
    ok = !s.empty() && s.size() <= 16;
    for (char c : s) ok = ok && c >= '0' && c <= '9';
    if (ok) v = std::stoll(s);
  }
  if (!ok) throw ApiError::BadRequest("invalid_argument", name + " must be an integer", name);
  if (v < lo || v > hi) {
    throw ApiError::Unprocessable(
        name + " must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]", name);
  }
  return v;
}

double NumberParam(const json& value, const std::string& name) {
  double v = 0.0;
  bool ok = false;
  if (value.is_number()) {
    v = value.get<double>();
    ok = true;
  } else if (value.is_string()) {
    const std::string s = value.get<std::string>();
    char* end = nullptr;
    v = std::strtod(s.c_str(), &end);
    ok = !s.empty() && end != nullptr && *end == '\0';
  }
  if (!ok || !std::isfinite(v)) {
    throw ApiError::BadRequest("invalid_argument", name + " must be a finite number", name);
  }
  return v;
}

}  // namespace

namespace {
std::string FormatUtc(std::chrono::system_clock::time_point now) {
  const std::time_t t = std::chrono::system_clock::to_time_t(now);
  const auto ms =
      std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000;
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900,
                tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec,
                static_cast<int>(ms));
  return buf;
}
}  // namespace

std::string NowUtc() { return FormatUtc(std::chrono::system_clock::now()); }

std::string UtcAfter(int seconds) {
  return FormatUtc(std::chrono::system_clock::now() + std::chrono::seconds(seconds));
}

bool ApiOptions::IsValid(std::string* why) const {
  if (dev_principal.empty()) {
    *why = "dev_principal is empty";
    return false;
  }
  if (default_page_size < 1 || default_page_size > max_page_size) {
    *why = "default_page_size must be in [1, max_page_size]";
    return false;
  }
  return rate_limit.IsValid(why) && auth_failures.IsValid(why) && access_recorder.IsValid(why);
}

Api::Api(store::Database& db, const ModelTypeRegistry& types, Metrics& metrics,
         ApiOptions options, const service::AdmetsAdvisor* advisor)
    : db_(db),
      types_(types),
      metrics_(metrics),
      options_(std::move(options)),
      advisor_(advisor),
      committer_(std::make_unique<store::GroupCommitter>(db, store::GroupCommitter::Options{})),
      rate_limiter_(options_.rate_limit),
      auth_failures_(options_.auth_failures,
                     [](const std::string& message, const json& fields) {
                       LogWarn(message, fields);
                     }),
      recorder_(db, options_.access_recorder) {
  // The scope each route needs: read for every GET (a read token can never change anything),
  // clinician for the clinical writes, admin for replays (they run a whole dataset).
  AddRoute("GET", "/healthz", Execution::kInline, kPublic, &Api::Healthz);
  // Inline: they read the health probe's cached state, never the database (store/health_probe.h).
  AddRoute("GET", "/readyz", Execution::kInline, kPublic, &Api::Readyz);
  AddRoute("GET", "/metrics", Execution::kInline, kPublic, &Api::MetricsText);
  AddRoute("GET", "/v1/model-types", Execution::kWorker, Scope::kRead, &Api::ListModelTypes);
  AddRoute("POST", "/v1/sessions", Execution::kWorker, Scope::kClinician, &Api::CreateSession);
  AddRoute("GET", "/v1/sessions", Execution::kWorker, Scope::kRead, &Api::ListSessions,
           {.read_audit = "sessions.list"});
  AddRoute("GET", "/v1/sessions/{id}", Execution::kWorker, Scope::kRead, &Api::GetSession,
           {.read_audit = "session.read"});
  AddRoute("PATCH", "/v1/sessions/{id}", Execution::kWorker, Scope::kClinician,
           &Api::PatchSession);
  AddRoute("POST", "/v1/sessions/{id}/archive", Execution::kWorker, Scope::kClinician,
           &Api::ArchiveSession);
  AddRoute("POST", "/v1/sessions/{id}/observations", Execution::kWorker, Scope::kClinician,
           &Api::CreateObservation);
  AddRoute("GET", "/v1/sessions/{id}/observations", Execution::kWorker, Scope::kRead,
           &Api::ListObservations, {.read_audit = "observations.read"});
  AddRoute("POST", "/v1/sessions/{id}/suggestions", Execution::kWorker, Scope::kClinician,
           &Api::CreateSuggestion);
  AddRoute("GET", "/v1/sessions/{id}/suggestions", Execution::kWorker, Scope::kRead,
           &Api::ListSuggestions, {.read_audit = "suggestions.read"});
  AddRoute("GET", "/v1/sessions/{id}/suggestions/{sid}", Execution::kWorker, Scope::kRead,
           &Api::GetSuggestion, {.read_audit = "suggestion.read"});
  AddRoute("GET", "/v1/sessions/{id}/suggestions/{sid}/milp", Execution::kWorker, Scope::kRead,
           &Api::GetSuggestionMilp, {.read_audit = "suggestion_milp.read"});
  AddRoute("GET", "/v1/sessions/{id}/posterior", Execution::kWorker, Scope::kRead,
           &Api::GetPosterior, {.read_audit = "posterior.read"});
  AddRoute("POST", "/v1/replays", Execution::kWorker, Scope::kAdmin, &Api::CreateReplay,
           {.accepts_csv = true});

  if (options_.auth == AuthMode::kNone) {
    store::Database::Lease conn = db_.Acquire();
    store::WriteTransaction tx(conn);
    dev_principal_id_ = store::UpsertPrincipal(*conn, options_.dev_principal, NowUtc()).id;
    tx.Commit();
  }
}

Api::~Api() { Shutdown(); }

void Api::AddRoute(const std::string& method, const std::string& pattern, Execution exec,
                   std::optional<Scope> scope, Method handler, RouteExtras extras) {
  // A read token must never be able to change anything: only GET routes may need just `read`.
  assert(method == "GET" || !scope || *scope != Scope::kRead);
  Route r;
  r.method = method;
  r.pattern = pattern;
  r.execution = exec;
  r.requires_auth = scope.has_value();
  // The router holds the pattern-level data; Handle() dispatches through specs_ (so it learns
  // the principal for the access log), and so does the route's own handler.
  const std::size_t index = specs_.size();
  specs_.push_back({scope, handler, extras});
  r.handler = [this, index](const ApiRequest& req, const RouteParams& params) {
    Principal principal;
    return Dispatch(specs_[index], req, params, &principal);
  };
  router_.Add(std::move(r));
}

const Api::RouteSpec& Api::SpecOf(const Route& route) const {
  const std::size_t index = static_cast<std::size_t>(&route - router_.routes().data());
  assert(index < specs_.size());
  return specs_[index];
}

std::optional<Scope> Api::RequiredScope(const Route& route) const { return SpecOf(route).scope; }

SteadyTime Api::Now() const {
  return options_.clock ? options_.clock() : std::chrono::steady_clock::now();
}

ApiResponse Api::Dispatch(const RouteSpec& spec, const ApiRequest& req, const RouteParams& params,
                          Principal* principal) {
  if (spec.scope) ThrowIf(Admit(req, *spec.scope, principal));
  // After authentication, so an anonymous caller learns nothing but 401.
  const bool accepts_csv = spec.extras.accepts_csv;
  const std::string ct = req.Header("content-type");
  if (!req.body.empty() && !IsJsonContentType(ct) && !(accepts_csv && IsCsvContentType(ct))) {
    throw ApiError{415, "unsupported_media_type",
                   accepts_csv ? "request bodies must be sent as Content-Type: application/json "
                                 "or text/csv"
                               : "request bodies must be sent as Content-Type: application/json",
                   "", {}};
  }
  const Call call{req, params, *principal};
  ApiResponse response = (this->*spec.handler)(call);
  if (spec.extras.read_audit != nullptr && response.status >= 200 && response.status < 300) {
    AuditRead(spec, call);
  }
  return response;
}

void Api::AuditRead(const RouteSpec& spec, const Call& call) {
  // The resource is the most specific id in the path; the query (already validated by the
  // handler) says which page or subject was read.
  const auto& path = call.params.path;
  std::optional<std::string> resource;
  json detail = json::object();
  if (auto sid = path.find("sid"); sid != path.end()) {
    resource = sid->second;
    detail["session_id"] = path.at("id");
  } else if (auto id = path.find("id"); id != path.end()) {
    resource = id->second;
  }
  if (!call.params.query.empty()) detail["query"] = call.params.query;
  const std::optional<std::string> detail_json =
      detail.empty() ? std::nullopt
                     : std::optional<std::string>(
                           detail.dump(-1, ' ', false, json::error_handler_t::replace));
  if (!recorder_.RecordAudit({call.principal.id, spec.extras.read_audit, resource,
                              call.request.request_id, detail_json},
                             NowUtc())) {
    // Data that cannot be audited is not handed out.
    ApiError e = ApiError::Unavailable("the audit log cannot be written; retry shortly", 5);
    e.code = "audit_unavailable";
    throw e;
  }
}

bool Api::NeedsWorker(const ApiRequest& request) const {
  RouteMatch m = router_.Match(request.method, request.target);
  return m.route != nullptr && m.route->execution == Execution::kWorker;
}

ApiResponse Api::Handle(const ApiRequest& request) {
  const auto start = std::chrono::steady_clock::now();
  RouteMatch m = router_.Match(request.method, request.target);
  const std::string route_label = m.route ? m.route->pattern : "unmatched";
  ApiResponse response;
  Principal principal;
  try {
    if (m.status == 400) {
      throw ApiError::BadRequest(m.bad_encoding ? "invalid_encoding" : "invalid_query",
                                 m.bad_query_reason);
    }
    if (m.status == 404) {
      throw ApiError::NotFound("no route for " + request.target.substr(0, request.target.find('?')));
    }
    if (m.status == 405) {
      ApiError e{405, "method_not_allowed", request.method + " is not allowed here", "", {}};
      e.headers.push_back({"Allow", m.allow});
      throw e;
    }
    response = Dispatch(SpecOf(*m.route), request, m.params, &principal);
  } catch (const ApiError& e) {
    response = e.ToResponse(request.request_id);
  } catch (const store::StoreError& e) {
    if (e.IsBusy()) {
      response = ApiError::Unavailable("the database is busy; retry", 1).ToResponse(request.request_id);
    } else if (const store::StorageFault fault = e.Fault(); fault != store::StorageFault::kNone) {
      // The disk, not the request: 503 storage_unavailable, and the probe looks again at once.
      LogError("storage fault", {{"request_id", request.request_id},
                                 {"fault", store::ToString(fault)},
                                 {"error", e.what()}});
      if (health_probe_ != nullptr) health_probe_->ReportFault(fault);
      response = StorageUnavailable(fault, store::StorageFaultMessage(fault) +
                                               std::string("; the request was not carried out"))
                     .ToResponse(request.request_id);
    } else {
      LogError("database error", {{"request_id", request.request_id}, {"error", e.what()}});
      response = ApiError{500, "internal", "internal error (see the server log)", "", {}}
                     .ToResponse(request.request_id);
    }
  } catch (const std::exception& e) {
    LogError("unhandled exception", {{"request_id", request.request_id}, {"error", e.what()}});
    response = ApiError{500, "internal", "internal error (see the server log)", "", {}}
                   .ToResponse(request.request_id);
  } catch (...) {
    // A bug, not a request error: a 500 and a log line, never a dead process.
    LogError("unhandled non-standard exception", {{"request_id", request.request_id}});
    response = ApiError{500, "internal", "internal error (see the server log)", "", {}}
                   .ToResponse(request.request_id);
  }
  response.principal_id = principal.id;
  if (!request.request_id.empty()) response.headers.push_back({"X-Request-Id", request.request_id});
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  metrics_.RecordRequest(MethodLabel(request.method), route_label, response.status, seconds);
  return response;
}

std::optional<ApiError> Api::Admit(const ApiRequest& request, Scope needed,
                                   Principal* principal) {
  if (std::optional<ApiError> e = Authenticate(request, principal)) return e;
  int retry_after = 0;
  if (!rate_limiter_.Admit(principal->id, Now(), &retry_after)) {
    metrics_.RecordRejected("rate_limited");
    char rate[32];
    std::snprintf(rate, sizeof(rate), "%g", options_.rate_limit.requests_per_second);
    return ApiError{429, "rate_limited",
                    "principal '" + principal->name + "' is over its request rate (" + rate +
                        " per second, bursts of " + std::to_string(options_.rate_limit.burst) +
                        "); retry after " + std::to_string(retry_after) + " s",
                    "", {{"Retry-After", std::to_string(retry_after)}}};
  }
  if (!Satisfies(principal->scope, needed)) {
    const std::string need = ToString(needed);
    ApiError e{403, "insufficient_scope",
               std::string("this request needs a token with scope '") + need +
                   "'; this token's scope is '" + ToString(principal->scope) + "'",
               "", {{"WWW-Authenticate",
                     "Bearer error=\"insufficient_scope\", scope=\"" + need + "\""}}};
    e.details = {{"required_scope", need}, {"token_scope", ToString(principal->scope)}};
    return e;
  }
  return std::nullopt;
}

std::optional<ApiError> Api::Authenticate(const ApiRequest& request, Principal* principal) {
  if (options_.auth == AuthMode::kNone) {
    *principal = {dev_principal_id_, options_.dev_principal, Scope::kAdmin, ""};
    return std::nullopt;
  }
  const SteadyTime now = Now();
  // An address with too many recent failures is refused before its token is even looked at.
  if (const int retry_after = auth_failures_.RetryAfterSeconds(request.peer_address, now)) {
    metrics_.RecordRejected("auth_failures");
    return ApiError{429, "too_many_requests",
                    "too many failed authentications from this address; retry after " +
                        std::to_string(retry_after) + " s",
                    "", {{"Retry-After", std::to_string(retry_after)}}};
  }
  const std::string header = request.Header("authorization");
  // No credentials at all is not a guess: 401, but neither counted nor logged.
  if (header.empty()) return ApiError::Unauthorized("missing 'Authorization: Bearer <token>'");
  // Every presented credential that fails is counted against the address and logged (bounded
  // by AuthFailureLimiter). Never the token: at most its public id, for a known token.
  const auto fail = [&](const std::string& reason, ApiError error,
                        const std::string& token_id = "") {
    json context = {{"request_id", request.request_id}};
    if (!token_id.empty()) context["token_id"] = token_id;
    auth_failures_.RecordFailure(request.peer_address, reason, context, now);
    return std::optional<ApiError>(std::move(error));
  };
  std::string scheme = header.substr(0, 7);
  for (char& c : scheme) c = static_cast<char>(std::tolower(c));
  if (scheme != "bearer ") {
    return fail("scheme", ApiError::Unauthorized("the Authorization scheme must be Bearer"));
  }
  std::optional<service::ParsedToken> parsed = service::ParseToken(header.substr(7));
  if (!parsed) return fail("malformed", ApiError::Unauthorized("invalid bearer token"));
  std::optional<store::TokenRow> row;
  {
    store::Database::Lease conn = db_.Acquire();
    row = store::FindToken(*conn, parsed->token_id);
  }
  // Unknown id and wrong secret look the same to the client.
  if (!row) return fail("unknown_token", ApiError::Unauthorized("invalid bearer token"));
  if (!service::ConstantTimeEquals(row->secret_sha256, parsed->secret_sha256)) {
    return fail("wrong_secret", ApiError::Unauthorized("invalid bearer token"), row->token_id);
  }
  // The caller holds the real token from here on: say what is wrong with it.
  const std::string wall_now = NowUtc();
  if (row->revoked) {
    return fail("revoked", ApiError::Unauthorized("this bearer token was revoked"), row->token_id);
  }
  if (row->expires_at && *row->expires_at <= wall_now) {
    return fail("expired",
                ApiError::Unauthorized("this bearer token expired at " + *row->expires_at),
                row->token_id);
  }
  const std::optional<Scope> scope = ParseScope(row->scope);
  if (!scope) {  // the schema's CHECK makes this unreachable
    LogError("token with an unknown scope", {{"token_id", row->token_id}, {"scope", row->scope}});
    return ApiError{500, "internal", "internal error (see the server log)", "", {}};
  }
  *principal = {row->principal_id, row->principal_name, *scope, row->token_id};
  recorder_.TouchToken(row->token_id, wall_now, now);
  return std::nullopt;
}

ApiResponse Api::Healthz(const Call&) { return ApiResponse::Json(200, {{"status", "ok"}}); }

ApiResponse Api::Readyz(const Call& call) {
  if (health_probe_ == nullptr) {
    return ApiError::Unavailable("readiness is not being probed", kStorageRetryAfterSeconds)
        .ToResponse(call.request.request_id);
  }
  const store::HealthProbe::Readiness r = health_probe_->Check(std::chrono::steady_clock::now());
  if (r.ready) return ApiResponse::Json(200, {{"status", "ready"}});
  if (r.fault != store::StorageFault::kNone || r.stale) {
    return StorageUnavailable(r.fault, r.message).ToResponse(call.request.request_id);
  }
  return ApiError::Unavailable(r.message, kStorageRetryAfterSeconds)
      .ToResponse(call.request.request_id);
}

ApiResponse Api::MetricsText(const Call&) {
  std::vector<Gauge> gauges;
  if (health_probe_ != nullptr) {
    const auto now = std::chrono::steady_clock::now();
    const store::ProbeSummary last = health_probe_->Latest();
    if (last.gauges_known) {
      gauges.push_back({"safetune_open_sessions",
                        "Active (not archived) sessions, as counted by the last storage probe.",
                        static_cast<double>(last.open_sessions)});
      gauges.push_back({"safetune_pending_leases",
                        "Pending suggestions whose lease has not expired, as counted by the "
                        "last storage probe.",
                        static_cast<double>(last.pending_leases)});
    }
    gauges.push_back({"safetune_ready", "1 when /readyz answers 200, else 0.",
                      health_probe_->Check(now).ready ? 1.0 : 0.0});
    if (last.status != store::ProbeStatus::kNotRun) {
      gauges.push_back({"safetune_storage_probe_age_seconds",
                        "Time since the last storage probe finished.",
                        std::chrono::duration<double>(now - last.finished_at).count()});
      gauges.push_back({"safetune_storage_probe_duration_seconds",
                        "How long the last storage probe took.", last.seconds});
    }
    if (last.free_bytes >= 0) {
      gauges.push_back({"safetune_storage_free_bytes",
                        "Free bytes on the file system that holds the database.",
                        static_cast<double>(last.free_bytes)});
    }
  }
  ApiResponse r;
  r.status = 200;
  r.content_type = "text/plain; version=0.0.4";
  r.body = metrics_.Render(gauges);
  return r;
}

ApiResponse Api::ListModelTypes(const Call& call) {
  RejectUnknownQuery(call.params, {});
  json items = json::array();
  for (const ModelType* t : types_.All()) items.push_back(t->Describe());
  return ApiResponse::Json(200, {{"items", items}, {"next_page_token", nullptr}});
}

ApiResponse Api::CreateSession(const Call& call) {
  const json body = DecodeBody(call.request);
  ThrowIf(RejectUnknown(body, {"model_type", "subject_id", "name", "space", "safety", "lambda",
                               "seed", "policy"}));
  std::string model_type;
  std::string subject_id;
  std::optional<std::string> name;
  std::optional<long long> seed;
  std::optional<std::string> policy;
  ThrowIf(OptionalString(body, "policy", kMaxIdLength, &policy));
  ThrowIf(RequireString(body, "model_type", kMaxIdLength, &model_type));
  ThrowIf(RequireString(body, "subject_id", kMaxSubjectLength, &subject_id));
  ThrowIf(OptionalString(body, "name", kMaxNameLength, &name));
  ThrowIf(OptionalInteger(body, "seed", 0, (1LL << 53), &seed));
  const ModelType* type = types_.Find(model_type);
  if (type == nullptr) {
    throw ApiError::Unprocessable("unknown model type '" + model_type + "' (see GET /v1/model-types)",
                                  "model_type");
  }
  FieldError fe;
  std::optional<SessionConfig> config = type->ValidateSessionConfig(
      MemberOrNull(body, "space"), MemberOrNull(body, "safety"), MemberOrNull(body, "lambda"), &fe);
  if (!config) throw FromFieldError(fe);
  if (policy && (model_type != admets::kModelTypeName ||
                 !service::AdmetsAdvisor::IsKnownPolicy(*policy))) {
    std::string names;
    for (std::string_view n : admets::AdmetsPolicyNames()) names += " " + std::string(n);
    throw ApiError::Unprocessable(
        model_type != admets::kModelTypeName
            ? "model type '" + model_type + "' has no selectable policy"
            : "unknown policy '" + *policy + "' (one of:" + names + ")",
        "policy");
  }

  store::SessionRow row;
  row.id = "ses_" + service::RandomHex(12);
  row.principal_id = call.principal.id;
  row.model_type = model_type;
  row.subject_id = subject_id;
  row.name = name;
  row.space_json = config->space.dump();
  row.safety_json = config->safety.ToJson().dump();
  row.lambda = config->lambda;
  row.seed = seed ? *seed : static_cast<std::int64_t>(RandomSeed());
  row.policy = policy ? *policy : std::string(kDefaultPolicy);
  row.state = "active";
  row.create_sha256 = service::Sha256(body.dump());
  row.created_at = row.updated_at = NowUtc();

  store::Database::Lease conn = db_.Acquire();
  store::WriteTransaction tx(conn);
  if (name) {
    if (std::optional<store::SessionRow> existing =
            store::FindSessionByName(*conn, call.principal.id, *name)) {
      if (!service::ConstantTimeEquals(existing->create_sha256, row.create_sha256)) {
        throw ApiError::Conflict("name_conflict",
                                 "a session named '" + *name + "' exists with a different body",
                                 "name");
      }
      return ApiResponse::Json(200, SessionToJson(*existing));
    }
  }
  store::InsertSession(*conn, row);
  store::AppendAudit(*conn,
                     {call.principal.id, "session.create", row.id, call.request.request_id,
                      json{{"model_type", model_type}, {"subject_id", subject_id}}.dump()},
                     row.created_at);
  tx.Commit();
  row.observation_count = 0;
  ApiResponse r = ApiResponse::Json(201, SessionToJson(row));
  r.headers.push_back({"Location", "/v1/sessions/" + row.id});
  return r;
}

ApiResponse Api::ListSessions(const Call& call) {
  RejectUnknownQuery(call.params, {"subject", "page_size", "page_token"});
  const int page_size = PageSize(call.params, options_);
  const std::int64_t after = DecodePageToken(call.params, 's');
  std::optional<std::string> subject;
  if (auto it = call.params.query.find("subject"); it != call.params.query.end()) {
    subject = it->second;
  }
  std::vector<store::SessionRow> rows;
  {
    store::Database::Lease conn = db_.Acquire();
    rows = store::ListSessions(*conn, call.principal.id, subject, after, page_size + 1);
  }
  const bool more = static_cast<int>(rows.size()) > page_size;
  if (more) rows.pop_back();
  json items = json::array();
  for (const auto& r : rows) items.push_back(SessionToJson(r));
  return ApiResponse::Json(
      200, {{"items", items},
            {"next_page_token", more ? json(EncodePageToken('s', rows.back().rowid)) : json(nullptr)}});
}

ApiResponse Api::GetSession(const Call& call) {
  RejectUnknownQuery(call.params, {});
  store::Database::Lease conn = db_.Acquire();
  return ApiResponse::Json(200, SessionToJson(LoadSession(*conn, call.principal, call.params)));
}

ApiResponse Api::PatchSession(const Call& call) {
  const json body = DecodeBody(call.request);
  ThrowIf(RejectUnknown(body, {"safety"}));
  if (!body.contains("safety")) {
    throw ApiError::BadRequest("missing_field", "'safety' is required (the limits to change)",
                               "safety");
  }
  store::Database::Lease conn = db_.Acquire();
  store::WriteTransaction tx(conn);
  store::SessionRow row = LoadSession(*conn, call.principal, call.params);
  if (row.state != "active") {
    throw ApiError::Conflict("session_archived", "session '" + row.id + "' is archived");
  }
  const ModelType* type = types_.Find(row.model_type);
  if (type == nullptr) {
    throw ApiError::Unprocessable("this server cannot run model type '" + row.model_type + "'",
                                  "model_type");
  }
  FieldError fe;
  std::optional<SafetySpec> merged = type->ValidateSafetyPatch(ConfigOf(row), body.at("safety"), &fe);
  if (!merged) throw FromFieldError(fe);
  const std::string now = NowUtc();
  const std::string before = row.safety_json;
  row.safety_json = merged->ToJson().dump();
  row.updated_at = now;
  store::UpdateSessionSafety(*conn, row.id, row.safety_json, now);
  // A pending suggestion was computed under the old limits: it no longer stands.
  store::ClosePendingSuggestion(*conn, row.id, "expired");
  store::AppendAudit(*conn,
                     {call.principal.id, "session.patch", row.id, call.request.request_id,
                      json{{"before", json::parse(before)}, {"after", merged->ToJson()}}.dump()},
                     now);
  tx.Commit();
  return ApiResponse::Json(200, SessionToJson(row));
}

ApiResponse Api::ArchiveSession(const Call& call) {
  RejectUnknownQuery(call.params, {});
  store::Database::Lease conn = db_.Acquire();
  store::WriteTransaction tx(conn);
  store::SessionRow row = LoadSession(*conn, call.principal, call.params);
  if (row.state == "active") {
    const std::string now = NowUtc();
    store::ArchiveSession(*conn, row.id, now);
    store::ClosePendingSuggestion(*conn, row.id, "expired");
    store::AppendAudit(*conn, {call.principal.id, "session.archive", row.id, call.request.request_id, std::nullopt}, now);
    tx.Commit();
    row.state = "archived";
    row.updated_at = now;
  }
  return ApiResponse::Json(200, SessionToJson(row));
}

ApiResponse Api::CreateObservation(const Call& call) {
  const std::string key = ValidIdempotencyKey(call.request);
  const json body = DecodeBody(call.request);
  ThrowIf(RejectUnknown(body, {"setting", "outcome", "status", "suggestion_id"}));
  std::string status;
  std::optional<std::string> suggestion_id;
  ThrowIf(RequireString(body, "status", 16, &status));
  ThrowIf(OptionalString(body, "suggestion_id", kMaxIdLength, &suggestion_id));
  if (std::find(std::begin(kObservationStatuses), std::end(kObservationStatuses), status) ==
      std::end(kObservationStatuses)) {
    throw ApiError::Unprocessable("status must be one of completed, failed, aborted, adverse",
                                  "status");
  }
  if (!body.contains("setting") || body.at("setting").is_null()) {
    throw ApiError::BadRequest("missing_field", "'setting' is required (the setting applied)",
                               "setting");
  }
  const bool has_data = status == "completed" || status == "adverse";
  const json& outcome = MemberOrNull(body, "outcome");
  if (has_data && outcome.is_null()) {
    throw ApiError::BadRequest("missing_field", "'outcome' is required when status is " + status,
                               "outcome");
  }
  if (!has_data && !outcome.is_null()) {
    throw ApiError::Unprocessable("'outcome' must be null when status is " + status +
                                      " (no data was collected)",
                                  "outcome");
  }
  const std::vector<unsigned char> hash = service::Sha256(body.dump());

  // The write is one job of a group commit: its answer waits for the COMMIT (one fsync shared
  // by every observation written meanwhile), so 201 still means durable.
  return committer_->Run<ApiResponse>([&](store::Connection& conn) -> ApiResponse {
    store::SessionRow session = LoadSession(conn, call.principal, call.params);
    if (!key.empty()) {
      if (std::optional<store::ObservationRow> existing =
              store::FindObservationByKey(conn, session.id, key)) {
        if (!service::ConstantTimeEquals(existing->request_sha256, hash)) {
          throw ApiError::Conflict("idempotency_conflict",
                                   "Idempotency-Key '" + key +
                                       "' was already used with a different body",
                                   "Idempotency-Key");
        }
        return ApiResponse::Json(200, ObservationToJson(*existing));
      }
    }
    if (session.state != "active") {
      throw ApiError::Conflict("session_archived", "session '" + session.id + "' is archived");
    }
    const ModelType* type = types_.Find(session.model_type);
    if (type == nullptr) {
      throw ApiError::Unprocessable("this server cannot run model type '" + session.model_type + "'",
                                    "model_type");
    }
    const SessionConfig config = ConfigOf(session);
    FieldError fe;
    if (!type->ValidateSetting(config, body.at("setting"), &fe)) throw FromFieldError(fe);
    if (has_data && !type->ValidateOutcome(outcome, &fe)) throw FromFieldError(fe);
    if (suggestion_id && !store::SuggestionExists(conn, session.id, *suggestion_id)) {
      throw ApiError::Unprocessable("no suggestion '" + *suggestion_id + "' in this session",
                                    "suggestion_id");
    }
    store::ObservationRow row;
    row.id = "obs_" + service::RandomHex(12);
    row.session_id = session.id;
    row.setting_json = body.at("setting").dump();
    if (has_data) row.outcome_json = outcome.dump();
    row.status = status;
    row.suggestion_id = suggestion_id;
    if (!key.empty()) row.idempotency_key = key;
    row.request_sha256 = hash;
    const std::string now = NowUtc();
    row = store::InsertObservation(conn, std::move(row), now);
    // Any outcome but `failed` (retryable: the same suggestion may be delivered again) ends the
    // pending suggestion: consumed when this observation answers it (whatever setting was actually
    // applied), expired otherwise (the history it was computed from has changed).
    if (status != "failed") {
      std::optional<store::SuggestionRow> pending = store::FindPendingSuggestion(conn, session.id);
      if (pending) {
        store::ClosePendingSuggestion(
            conn, session.id,
            suggestion_id && *suggestion_id == pending->id ? "consumed" : "expired");
      }
    }
    store::AppendAudit(conn,
                       {call.principal.id, "observation.create", row.id, call.request.request_id,
                        json{{"session_id", session.id}, {"seq", row.seq}, {"status", status}}.dump()},
                       now);
    ApiResponse r = ApiResponse::Json(201, ObservationToJson(row));
    r.headers.push_back({"Location", "/v1/sessions/" + session.id + "/observations"});
    return r;
  });
}

ApiResponse Api::ListObservations(const Call& call) {
  RejectUnknownQuery(call.params, {"page_size", "page_token"});
  const int page_size = PageSize(call.params, options_);
  const std::int64_t after = DecodePageToken(call.params, 'o');
  std::vector<store::ObservationRow> rows;
  {
    store::Database::Lease conn = db_.Acquire();
    store::Transaction tx(*conn, store::TxMode::kDeferred);  // one consistent snapshot
    const store::SessionRow session = LoadSession(*conn, call.principal, call.params);
    rows = store::ListObservations(*conn, session.id, after, page_size + 1);
    tx.Commit();
  }
  const bool more = static_cast<int>(rows.size()) > page_size;
  if (more) rows.pop_back();
  json items = json::array();
  for (const auto& r : rows) items.push_back(ObservationToJson(r));
  return ApiResponse::Json(
      200, {{"items", items},
            {"next_page_token", more ? json(EncodePageToken('o', rows.back().seq)) : json(nullptr)}});
}


const service::AdmetsAdvisor& Api::RequireAdvisor() const {
  if (advisor_ == nullptr) {
    throw ApiError{503, "models_unavailable",
                   "this server was started without its trained models (see safetune serve "
                   "--models)",
                   "", {}};
  }
  return *advisor_;
}

ApiResponse Api::CreateSuggestion(const Call& call) {
  RejectUnknownQuery(call.params, {});
  const std::string key = ValidIdempotencyKey(call.request);
  int lease_seconds = options_.default_lease_seconds;
  if (!call.request.body.empty()) {
    const json body = DecodeBody(call.request);
    ThrowIf(RejectUnknown(body, {"lease_seconds"}));
    std::optional<long long> lease;
    ThrowIf(OptionalInteger(body, "lease_seconds", 1, options_.max_lease_seconds, &lease));
    if (lease) lease_seconds = static_cast<int>(*lease);
  }
  const service::AdmetsAdvisor& advisor = RequireAdvisor();
  // A stored suggestion answers the ask (200) when the key names one, or one is pending.
  auto answer_stored = [&](store::Connection& conn,
                           const store::SessionRow& session) -> std::optional<ApiResponse> {
    const std::string now = NowUtc();
    if (!key.empty()) {
      if (std::optional<store::SuggestionRow> by_key =
              store::FindSuggestionByKey(conn, session.id, key)) {
        return ApiResponse::Json(200, SuggestionToJson(*by_key, now));
      }
    }
    if (std::optional<store::SuggestionRow> pending =
            store::FindPendingSuggestion(conn, session.id)) {
      if (pending->lease_expires_at > now) {
        return ApiResponse::Json(200, SuggestionToJson(*pending, now));
      }
    }
    return std::nullopt;
  };
  constexpr int kAttempts = 3;
  for (int attempt = 0; attempt < kAttempts; ++attempt) {
    // 1. One consistent snapshot of the session and its history (no write lock).
    service::AdviceInput input;
    std::string safety_json;
    {
      store::Database::Lease conn = db_.Acquire();
      store::Transaction tx(*conn, store::TxMode::kDeferred);
      const store::SessionRow session = LoadSession(*conn, call.principal, call.params);
      if (std::optional<ApiResponse> stored = answer_stored(*conn, session)) return *stored;
      if (session.state != "active") {
        throw ApiError::Conflict("session_archived", "session '" + session.id + "' is archived");
      }
      RequireAdmets(session);
      input = AdviceInputOf(*conn, session, options_.max_model_points);
      safety_json = session.safety_json;
      tx.Commit();
    }
    // 2. The GP fit and the policy (the MILP for meta), outside every lock.
    service::Advice advice = advisor.Suggest(input);
    if (advice.provenance.contains("timing_ms")) {
      const json& t = advice.provenance.at("timing_ms");
      metrics_.RecordSuggestionStage("gp_fit", t.at("fit").get<double>() / 1000.0);
      metrics_.RecordSuggestionStage("propose", t.at("propose").get<double>() / 1000.0);
      if (advice.provenance.contains("milp") && advice.provenance.at("milp").is_object()) {
        metrics_.RecordSuggestionStage(
            "milp_solve", advice.provenance.at("milp").at("solver_seconds").get<double>());
      }
    }
    if (!advice.IsUsable()) throw AdviceError(advice);
    // 3. One write transaction: re-check that nothing changed, then store it with its lease.
    store::Database::Lease conn = db_.Acquire();
    store::WriteTransaction tx(conn);
    const store::SessionRow session = LoadSession(*conn, call.principal, call.params);
    if (std::optional<ApiResponse> stored = answer_stored(*conn, session)) return *stored;
    if (session.state != "active") {
      throw ApiError::Conflict("session_archived", "session '" + session.id + "' is archived");
    }
    if (session.observation_count != input.observation_count ||
        session.safety_json != safety_json) {
      continue;  // an observation or new limits arrived meanwhile: compute again
    }
    const std::string now = NowUtc();
    store::ClosePendingSuggestion(*conn, session.id, "expired");  // its lease has run out
    store::SuggestionRow row;
    row.id = "sug_" + service::RandomHex(12);
    row.session_id = session.id;
    row.state = "pending";
    row.setting_json = json{{"amplitude", advice.setting}}.dump();
    row.provenance_json = advice.provenance.dump();
    if (!advice.lp_text.empty()) row.milp_lp = advice.lp_text;
    if (!key.empty()) row.idempotency_key = key;
    row.lease_expires_at = UtcAfter(lease_seconds);
    row.created_at = now;
    row = store::InsertSuggestion(*conn, std::move(row));
    store::AppendAudit(*conn,
                       {call.principal.id, "suggestion.create", row.id, call.request.request_id,
                        json{{"session_id", session.id},
                             {"seq", row.seq},
                             {"setting", json{{"amplitude", advice.setting}}},
                             {"policy", input.policy}}
                            .dump()},
                       now);
    tx.Commit();
    ApiResponse r = ApiResponse::Json(201, SuggestionToJson(row, now));
    r.headers.push_back({"Location", "/v1/sessions/" + session.id + "/suggestions/" + row.id});
    return r;
  }
  throw ApiError::Conflict("history_changed",
                           "the session's history kept changing while the suggestion was "
                           "computed; ask again");
}

ApiResponse Api::ListSuggestions(const Call& call) {
  RejectUnknownQuery(call.params, {"page_size", "page_token"});
  const int page_size = PageSize(call.params, options_);
  const std::int64_t after = DecodePageToken(call.params, 'g');
  std::vector<store::SuggestionRow> rows;
  {
    store::Database::Lease conn = db_.Acquire();
    store::Transaction tx(*conn, store::TxMode::kDeferred);
    const store::SessionRow session = LoadSession(*conn, call.principal, call.params);
    rows = store::ListSuggestions(*conn, session.id, after, page_size + 1);
    tx.Commit();
  }
  const bool more = static_cast<int>(rows.size()) > page_size;
  if (more) rows.pop_back();
  const std::string now = NowUtc();
  json items = json::array();
  for (const auto& r : rows) items.push_back(SuggestionToJson(r, now));
  return ApiResponse::Json(
      200, {{"items", items},
            {"next_page_token", more ? json(EncodePageToken('g', rows.back().seq)) : json(nullptr)}});
}

ApiResponse Api::GetSuggestion(const Call& call) {
  RejectUnknownQuery(call.params, {});
  store::Database::Lease conn = db_.Acquire();
  store::Transaction tx(*conn, store::TxMode::kDeferred);
  const store::SessionRow session = LoadSession(*conn, call.principal, call.params);
  const std::string& sid = call.params.path.at("sid");
  std::optional<store::SuggestionRow> row = store::FindSuggestion(*conn, session.id, sid, false);
  if (!row) throw ApiError::NotFound("no suggestion '" + sid + "' in session '" + session.id + "'");
  return ApiResponse::Json(200, SuggestionToJson(*row, NowUtc()));
}

ApiResponse Api::GetSuggestionMilp(const Call& call) {
  RejectUnknownQuery(call.params, {});
  store::Database::Lease conn = db_.Acquire();
  store::Transaction tx(*conn, store::TxMode::kDeferred);
  const store::SessionRow session = LoadSession(*conn, call.principal, call.params);
  const std::string& sid = call.params.path.at("sid");
  std::optional<store::SuggestionRow> row = store::FindSuggestion(*conn, session.id, sid, true);
  if (!row) throw ApiError::NotFound("no suggestion '" + sid + "' in session '" + session.id + "'");
  if (!row->milp_lp) {
    ApiError e = ApiError::NotFound("suggestion '" + sid + "' was not computed by a MILP (policy '" +
                                    json::parse(row->provenance_json).value("policy", "") + "')");
    e.code = "no_milp";
    throw e;
  }
  ApiResponse r;
  r.status = 200;
  r.content_type = "text/plain; charset=utf-8";
  r.body = *row->milp_lp;
  r.headers.push_back({"Content-Disposition", "inline; filename=\"" + sid + ".lp\""});
  return r;
}

ApiResponse Api::GetPosterior(const Call& call) {
  RejectUnknownQuery(call.params, {});
  const service::AdmetsAdvisor& advisor = RequireAdvisor();
  service::AdviceInput input;
  {
    store::Database::Lease conn = db_.Acquire();
    store::Transaction tx(*conn, store::TxMode::kDeferred);
    const store::SessionRow session = LoadSession(*conn, call.principal, call.params);
    RequireAdmets(session);
    input = AdviceInputOf(*conn, session, options_.max_model_points);
    tx.Commit();
  }
  std::string code;
  std::string why;
  std::optional<json> posterior = advisor.Posterior(input, &code, &why);
  if (!posterior) {
    ApiError e = ApiError::Unprocessable(why, "observations");
    e.code = code;
    throw e;
  }
  (*posterior)["session_id"] = input.session_id;
  return ApiResponse::Json(200, *posterior);
}

namespace {

// Decrements the running-replay count on every exit path.
struct ReplaySlot {
  std::atomic<int>& count;
  ~ReplaySlot() { count.fetch_sub(1); }
};

}  // namespace

ApiResponse Api::CreateReplay(const Call& call) {
  const ApiRequest& req = call.request;
  const bool csv = IsCsvContentType(req.Header("content-type"));
  if (req.body.empty()) {
    throw ApiError::BadRequest("missing_field",
                               "the body is the dataset: text/csv, or JSON with 'rows' or 'csv'",
                               "rows");
  }
  // Parameters: the query string for a CSV body, the JSON members otherwise.
  json params = json::object();
  json body;
  static const std::vector<std::string> kParams = {
      "subject", "policy", "steps", "trials", "seed", "lambda1",
      "subject_column", "amplitude_column", "ds_column"};
  if (csv) {
    for (const auto& [k, v] : call.params.query) {
      if (std::find(kParams.begin(), kParams.end(), k) == kParams.end()) {
        throw ApiError::BadRequest("unknown_parameter", "unknown query parameter '" + k + "'", k);
      }
      params[k] = v;
    }
  } else {
    RejectUnknownQuery(call.params, {});
    body = DecodeBody(req);
    std::vector<std::string> allowed = kParams;
    allowed.push_back("rows");
    allowed.push_back("csv");
    ThrowIf(RejectUnknown(body, allowed));
    for (const std::string& k : kParams) {
      if (body.contains(k)) params[k] = body.at(k);
    }
  }
  auto param_string = [&](const std::string& k, const std::string& fallback) {
    if (!params.contains(k)) return fallback;
    const json& v = params.at(k);
    if (!v.is_string()) {
      throw ApiError::BadRequest("invalid_argument", k + " must be a string of 1 to 128 characters",
                                 k);
    }
    if (std::optional<std::string> why = CheckIdentifierText(v.get_ref<const std::string&>(), 128)) {
      throw ApiError::BadRequest("invalid_argument", k + " " + *why, k);
    }
    return v.get<std::string>();
  };
  const std::string subject = param_string("subject", "");
  const std::string policy_name = param_string("policy", "");
  if (subject.empty()) throw ApiError::BadRequest("missing_field", "'subject' is required", "subject");
  if (policy_name.empty()) throw ApiError::BadRequest("missing_field", "'policy' is required", "policy");
  admets::ReplayOptions options;
  options.steps = static_cast<int>(
      params.contains("steps") ? IntegerParam(params.at("steps"), "steps", 1, 1000) : 15);
  options.trials = static_cast<int>(
      params.contains("trials") ? IntegerParam(params.at("trials"), "trials", 1, 100000) : 30);
  options.seed = static_cast<std::uint64_t>(
      params.contains("seed") ? IntegerParam(params.at("seed"), "seed", 0, (1LL << 53)) : 0);
  const double lambda1 = params.contains("lambda1") ? NumberParam(params.at("lambda1"), "lambda1") : 1.0;
  const long long proposals = static_cast<long long>(options.steps) * options.trials;
  if (proposals > options_.max_replay_proposals) {
    ApiError e = ApiError::Unprocessable(
        "trials x steps = " + std::to_string(proposals) + " exceeds this server's bound of " +
            std::to_string(options_.max_replay_proposals) +
            " proposals per replay (use safetune replay for larger runs)",
        "trials");
    e.code = "replay_too_large";
    throw e;
  }

  admets::Dataset dataset;
  const auto too_many_rows = [&](long long n) {
    return ApiError{413, "too_many_rows",
                    "the dataset has " + (n >= 0 ? std::to_string(n) : std::string("more than ") +
                                                                std::to_string(options_.max_replay_rows)) +
                        " rows; at most " + std::to_string(options_.max_replay_rows) +
                        " are accepted",
                    "rows", {}};
  };
  if (!csv && body.contains("rows")) {
    if (body.contains("csv")) {
      throw ApiError::BadRequest("invalid_argument", "give either 'rows' or 'csv', not both", "csv");
    }
    const json& rows = body.at("rows");
    if (!rows.is_array()) {
      throw ApiError::BadRequest("invalid_type", "rows must be an array of {subject, amplitude, ds}",
                                 "rows");
    }
    if (static_cast<long long>(rows.size()) > options_.max_replay_rows) {
      throw too_many_rows(static_cast<long long>(rows.size()));
    }
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const std::string path = "rows[" + std::to_string(i) + "]";
      const json& r = rows[i];
      if (!r.is_object()) throw ApiError::BadRequest("invalid_type", path + " must be an object", path);
      ThrowIf(RejectUnknown(r, {"subject", "amplitude", "ds"}, path));
      if (!r.contains("subject") || !r.at("subject").is_string() ||
          CheckIdentifierText(r.at("subject").get_ref<const std::string&>(), 128)) {
        throw ApiError::BadRequest("invalid_argument",
                                   path + ".subject must be a string of 1 to 128 characters",
                                   path + ".subject");
      }
      admets::Sample sample;
      for (const char* k : {"amplitude", "ds"}) {
        if (!r.contains(k) || !r.at(k).is_number()) {
          throw ApiError::BadRequest("invalid_argument", path + "." + k + " must be a number",
                                     path + "." + k);
        }
      }
      sample.amplitude = r.at("amplitude").get<double>();
      sample.ds = r.at("ds").get<double>();
      if (!(sample.amplitude >= 0.0 && sample.amplitude <= 20.0)) {
        throw ApiError::Unprocessable(path + ".amplitude must be in [0, 20] V", path + ".amplitude");
      }
      if (!(sample.ds >= -1.0 && sample.ds <= 1.0)) {
        throw ApiError::Unprocessable(path + ".ds must be in [-1, 1]", path + ".ds");
      }
      dataset.subjects[r.at("subject").get<std::string>()].push_back(sample);
    }
  } else {
    std::string text;
    if (csv) {
      if (!IsValidUtf8(req.body)) {
        throw ApiError::BadRequest("invalid_encoding", "the CSV body is not valid UTF-8", "body");
      }
      text = req.body;
    } else {
      if (!body.contains("csv") || !body.at("csv").is_string()) {
        throw ApiError::BadRequest("missing_field",
                                   "the dataset is required: 'rows' (array) or 'csv' (string)",
                                   "rows");
      }
      text = body.at("csv").get<std::string>();
    }
    admets::DatasetOptions dopt;
    dopt.subject_column = param_string("subject_column", dopt.subject_column);
    dopt.amplitude_column = param_string("amplitude_column", dopt.amplitude_column);
    dopt.ds_column = param_string("ds_column", dopt.ds_column);
    dopt.max_rows = static_cast<std::size_t>(options_.max_replay_rows);
    admets::DatasetSummary ds;
    std::optional<admets::Dataset> parsed = admets::ParseDatasetCsv(text, dopt, &ds);
    if (!parsed) {
      if (ds.status == admets::DatasetStatus::kTooLarge) throw too_many_rows(-1);
      ApiError e = ApiError::Unprocessable(
          (ds.line > 0 ? "line " + std::to_string(ds.line) + ": " : std::string()) + ds.message,
          csv ? "body" : "csv");
      e.code = "invalid_dataset";
      throw e;
    }
    dataset = std::move(*parsed);
  }

  const service::AdmetsAdvisor& advisor = RequireAdvisor();
  if (!service::AdmetsAdvisor::IsKnownPolicy(policy_name)) {
    std::string names;
    for (std::string_view n : admets::AdmetsPolicyNames()) names += " " + std::string(n);
    throw ApiError::Unprocessable("unknown policy '" + policy_name + "' (one of:" + names + ")",
                                  "policy");
  }
  std::string why;
  if (!advisor.IsAvailable(policy_name, lambda1, &why)) {
    ApiError e{503, "policy_unavailable", "policy '" + policy_name + "': " + why, "policy", {}};
    if (why.find("lambda1") != std::string::npos) {
      e = ApiError::Unprocessable(why, "lambda1");
    }
    throw e;
  }
  admets::RatTwinSummary ts;
  const std::optional<admets::RatTwin> twin =
      admets::RatTwin::FromDataset(dataset, subject, admets::RatTwinOptions{}, &ts);
  if (!twin) {
    ApiError e = ApiError::Unprocessable(ts.BriefReport(), "subject");
    e.code = "invalid_subject";
    throw e;
  }
  if (replays_running_.fetch_add(1) >= options_.max_concurrent_replays) {
    replays_running_.fetch_sub(1);
    ApiError e = ApiError::Unavailable("another replay is running; retry shortly", 5);
    e.code = "replay_busy";
    throw e;
  }
  ReplaySlot slot{replays_running_};
  admets::AdmetsPolicyOptions po;
  po.lambda1 = lambda1;
  std::unique_ptr<policy::Policy> policy = advisor.MakePolicy(policy_name, po, &why);
  if (!policy) throw ApiError{503, "policy_unavailable", why, "policy", {}};
  admets::ReplaySummary rs;
  const std::optional<admets::ReplayResult> result =
      admets::RunReplay(*twin, *policy, options, &rs);
  if (!result) {
    ApiError e = ApiError::Unprocessable(rs.BriefReport(), "subject");
    e.code = std::string(admets::ToString(rs.status));
    throw e;
  }
  return ApiResponse::Json(200, admets::ToJson(*result));
}

}  // namespace safetune::api
