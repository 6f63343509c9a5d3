#include "server/api/api.h"

#include <chrono>
#include <cstdio>
#include <ctime>
#include <limits>

#include "server/api/json_input.h"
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

ApiError FromFieldError(const FieldError& fe) {
  if (fe.kind == FieldError::Kind::kMalformed) {
    return ApiError::BadRequest(fe.code.empty() ? "invalid_argument" : fe.code,
                                fe.field + " " + fe.message, fe.field);
  }
  ApiError e = ApiError::Unprocessable(fe.field + " " + fe.message, fe.field);
  if (!fe.code.empty()) e.code = fe.code;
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

bool IsJsonContentType(const std::string& content_type) {
  std::string ct;
  for (char c : content_type) ct.push_back(static_cast<char>(std::tolower(c)));
  const std::string base = ct.substr(0, ct.find(';'));
  std::size_t b = base.find_first_not_of(' ');
  std::size_t e = base.find_last_not_of(' ');
  return b != std::string::npos && base.substr(b, e - b + 1) == "application/json";
}

// Page tokens are opaque to clients: hex of "<kind>:<position>".
std::string EncodePageToken(char kind, std::int64_t position) {
  const std::string raw = std::string(1, kind) + ":" + std::to_string(position);
  return service::ToHex(service::Digest(raw.begin(), raw.end()));
}

std::int64_t DecodePageToken(const RouteParams& params, char kind) {
  auto it = params.query.find("page_token");
  if (it == params.query.end() || it->second.empty()) return 0;
  const std::string& hex = it->second;
  const ApiError bad =
      ApiError::BadRequest("invalid_page_token", "page_token is not one this server issued",
                           "page_token");
  if (hex.size() % 2 != 0 || hex.size() > 64) throw bad;
  std::string raw;
  for (std::size_t i = 0; i < hex.size(); i += 2) {
    unsigned int byte = 0;
    if (std::sscanf(hex.substr(i, 2).c_str(), "%2x", &byte) != 1) throw bad;
    raw.push_back(static_cast<char>(byte));
  }
  if (raw.size() < 3 || raw[0] != kind || raw[1] != ':') throw bad;
  std::int64_t pos = 0;
  for (std::size_t i = 2; i < raw.size(); ++i) {
    if (raw[i] < '0' || raw[i] > '9' || pos > std::numeric_limits<std::int64_t>::max() / 10)
      throw bad;
    pos = pos * 10 + (raw[i] - '0');
  }
  return pos;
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
          {"safety", json::parse(r.safety_json)},
          {"lambda", r.lambda},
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
  const json s = json::parse(r.safety_json);
  c.safety.threshold = s.at("threshold").get<double>();
  c.safety.epsilon = s.at("epsilon").get<double>();
  c.safety.hard_max = s.at("hard_max").get<double>();
  c.safety.max_step = s.at("max_step").get<double>();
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

}  // namespace

std::string NowUtc() {
  const auto now = std::chrono::system_clock::now();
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

bool ApiOptions::IsValid(std::string* why) const {
  if (dev_principal.empty()) {
    *why = "dev_principal is empty";
    return false;
  }
  if (default_page_size < 1 || default_page_size > max_page_size) {
    *why = "default_page_size must be in [1, max_page_size]";
    return false;
  }
  return true;
}

Api::Api(store::Database& db, const ModelTypeRegistry& types, Metrics& metrics,
         ApiOptions options)
    : db_(db), types_(types), metrics_(metrics), options_(std::move(options)) {
  AddRoute("GET", "/healthz", Execution::kInline, false, &Api::Healthz);
  AddRoute("GET", "/readyz", Execution::kWorker, false, &Api::Readyz);
  AddRoute("GET", "/metrics", Execution::kWorker, false, &Api::MetricsText);
  AddRoute("GET", "/v1/model-types", Execution::kWorker, true, &Api::ListModelTypes);
  AddRoute("POST", "/v1/sessions", Execution::kWorker, true, &Api::CreateSession);
  AddRoute("GET", "/v1/sessions", Execution::kWorker, true, &Api::ListSessions);
  AddRoute("GET", "/v1/sessions/{id}", Execution::kWorker, true, &Api::GetSession);
  AddRoute("PATCH", "/v1/sessions/{id}", Execution::kWorker, true, &Api::PatchSession);
  AddRoute("POST", "/v1/sessions/{id}/archive", Execution::kWorker, true, &Api::ArchiveSession);
  AddRoute("POST", "/v1/sessions/{id}/observations", Execution::kWorker, true,
           &Api::CreateObservation);
  AddRoute("GET", "/v1/sessions/{id}/observations", Execution::kWorker, true,
           &Api::ListObservations);

  if (options_.auth == AuthMode::kNone) {
    store::Database::Lease conn = db_.Acquire();
    store::WriteTransaction tx(conn);
    dev_principal_id_ = store::UpsertPrincipal(*conn, options_.dev_principal, NowUtc()).id;
    tx.Commit();
  }
}

void Api::AddRoute(const std::string& method, const std::string& pattern, Execution exec,
                   bool requires_auth, Method handler) {
  Route r;
  r.method = method;
  r.pattern = pattern;
  r.execution = exec;
  r.requires_auth = requires_auth;
  // The router only holds the pattern-level data; dispatch goes through the member pointer.
  r.handler = [this, handler, requires_auth](const ApiRequest& req, const RouteParams& params) {
    Principal principal;
    if (requires_auth) ThrowIf(Authenticate(req, &principal));
    // After authentication, so an anonymous caller learns nothing but 401.
    if (!req.body.empty() && !IsJsonContentType(req.Header("content-type"))) {
      throw ApiError{415, "unsupported_media_type",
                     "request bodies must be sent as Content-Type: application/json", "", {}};
    }
    return (this->*handler)(Call{req, params, principal});
  };
  router_.Add(std::move(r));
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
  try {
    if (m.status == 400) {
      throw ApiError::BadRequest("invalid_query", "the query string has a malformed %-escape");
    }
    if (m.status == 404) {
      throw ApiError::NotFound("no route for " + request.target.substr(0, request.target.find('?')));
    }
    if (m.status == 405) {
      ApiError e{405, "method_not_allowed", request.method + " is not allowed here", "", {}};
      e.headers.push_back({"Allow", m.allow});
      throw e;
    }
    response = m.route->handler(request, m.params);
  } catch (const ApiError& e) {
    response = e.ToResponse(request.request_id);
  } catch (const store::StoreError& e) {
    if (e.IsBusy()) {
      response = ApiError::Unavailable("the database is busy; retry", 1).ToResponse(request.request_id);
    } else {
      LogError("database error", {{"request_id", request.request_id}, {"error", e.what()}});
      response = ApiError{500, "internal", "internal error (see the server log)", "", {}}
                     .ToResponse(request.request_id);
    }
  } catch (const std::exception& e) {
    LogError("unhandled exception", {{"request_id", request.request_id}, {"error", e.what()}});
    response = ApiError{500, "internal", "internal error (see the server log)", "", {}}
                   .ToResponse(request.request_id);
  }
  if (!request.request_id.empty()) response.headers.push_back({"X-Request-Id", request.request_id});
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  metrics_.RecordRequest(MethodLabel(request.method), route_label, response.status, seconds);
  return response;
}

std::optional<ApiError> Api::Authenticate(const ApiRequest& request, Principal* principal) {
  if (options_.auth == AuthMode::kNone) {
    *principal = {dev_principal_id_, options_.dev_principal};
    return std::nullopt;
  }
  const std::string header = request.Header("authorization");
  if (header.empty()) return ApiError::Unauthorized("missing 'Authorization: Bearer <token>'");
  std::string scheme = header.substr(0, 7);
  for (char& c : scheme) c = static_cast<char>(std::tolower(c));
  if (scheme != "bearer ") return ApiError::Unauthorized("the Authorization scheme must be Bearer");
  std::optional<service::ParsedToken> parsed = service::ParseToken(header.substr(7));
  if (!parsed) return ApiError::Unauthorized("invalid bearer token");
  std::optional<store::TokenRow> row;
  {
    store::Database::Lease conn = db_.Acquire();
    row = store::FindToken(*conn, parsed->token_id);
  }
  if (!row || row->revoked || !service::ConstantTimeEquals(row->secret_sha256, parsed->secret_sha256)) {
    return ApiError::Unauthorized("invalid bearer token");
  }
  *principal = {row->principal_id, row->principal_name};
  return std::nullopt;
}

ApiResponse Api::Healthz(const Call&) { return ApiResponse::Json(200, {{"status", "ok"}}); }

ApiResponse Api::Readyz(const Call& call) {
  try {
    store::Database::Lease conn = db_.Acquire();
    store::WriteTransaction tx(conn);  // proves we can take the write lock
    tx.Rollback();
  } catch (const store::StoreError& e) {
    LogWarn("not ready", {{"error", e.what()}});
    return ApiError::Unavailable("the database is not writable", 5)
        .ToResponse(call.request.request_id);
  }
  return ApiResponse::Json(200, {{"status", "ready"}});
}

ApiResponse Api::MetricsText(const Call&) {
  std::int64_t open = 0;
  {
    store::Database::Lease conn = db_.Acquire();
    open = store::CountActiveSessions(*conn);
  }
  ApiResponse r;
  r.status = 200;
  r.content_type = "text/plain; version=0.0.4";
  r.body = metrics_.Render({{"safetune_open_sessions", static_cast<double>(open)}});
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
                               "seed"}));
  std::string model_type;
  std::string subject_id;
  std::optional<std::string> name;
  std::optional<long long> seed;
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

  store::Database::Lease conn = db_.Acquire();
  store::WriteTransaction tx(conn);
  store::SessionRow session = LoadSession(*conn, call.principal, call.params);
  if (!key.empty()) {
    if (std::optional<store::ObservationRow> existing =
            store::FindObservationByKey(*conn, session.id, key)) {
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
  if (suggestion_id && !store::SuggestionExists(*conn, session.id, *suggestion_id)) {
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
  row = store::InsertObservation(*conn, std::move(row), now);
  store::AppendAudit(*conn,
                     {call.principal.id, "observation.create", row.id, call.request.request_id,
                      json{{"session_id", session.id}, {"seq", row.seq}, {"status", status}}.dump()},
                     now);
  tx.Commit();
  ApiResponse r = ApiResponse::Json(201, ObservationToJson(row));
  r.headers.push_back({"Location", "/v1/sessions/" + session.id + "/observations"});
  return r;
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

}  // namespace safetune::api
