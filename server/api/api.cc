#include "server/api/api.h"

#include <cassert>
#include <chrono>
#include <cstdio>

#include "server/api/json_input.h"
#include "server/log.h"
#include "server/service/crypto.h"
#include "server/store/repository.h"
#include "server/ui/console_routes.h"

namespace safetune::api {

namespace {

using nlohmann::json;

// Metric labels must have bounded cardinality: unknown methods are counted as "other".
std::string MethodLabel(const std::string& method) {
  for (const char* m : {"GET", "POST", "PATCH", "PUT", "DELETE", "HEAD", "OPTIONS"}) {
    if (method == m) return method;
  }
  return "other";
}

}  // namespace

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

Api::Api(store::Database& db, const ModelTypeRegistry& types, Metrics& metrics, ApiOptions options,
         service::AdvisorRegistry advisors)
    : db_(db),
      types_(types),
      metrics_(metrics),
      options_(std::move(options)),
      committer_(std::make_unique<store::GroupCommitter>(db, store::GroupCommitter::Options{})),
      sessions_(db, types, *committer_),
      asks_(db, types, std::move(advisors), metrics,
            {.max_model_points = options_.max_model_points,
             .max_concurrent_replays = options_.max_concurrent_replays}),
      rate_limiter_(options_.rate_limit),
      auth_failures_(options_.auth_failures, [](const std::string& message,
                                                const json& fields) { LogWarn(message, fields); }),
      recorder_(db, options_.access_recorder) {
  // The scope each route needs: read for every GET (a read token can never change anything),
  // clinician for the clinical writes, admin for replays (they run a whole dataset).
  const PageLimits pages{options_.default_page_size, options_.max_page_size};
  AddOpsRoutes(*this, metrics_, types_, [this] { return health_probe_; });
  AddSessionRoutes(*this, sessions_, pages);
  AddObservationRoutes(*this, sessions_, pages);
  AddSuggestionRoutes(*this, asks_, pages,
                      {options_.default_lease_seconds, options_.max_lease_seconds});
  AddReplayRoutes(*this, asks_, {options_.max_replay_rows, options_.max_replay_proposals});
  ui::AddConsoleRoutes(*this);  // the clinician's console at /ui/ (public static assets)

  if (options_.auth == AuthMode::kNone) {
    store::Database::Lease conn = db_.Acquire();
    store::WriteTransaction tx(conn);
    dev_principal_id_ = store::UpsertPrincipal(*conn, options_.dev_principal, NowUtc()).id;
    tx.Commit();
  }
}

Api::~Api() { Shutdown(); }

void Api::Add(const std::string& method, const std::string& pattern, Execution exec,
              std::optional<Scope> scope, RouteHandler handler, RouteExtras extras) {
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
  specs_.push_back({scope, std::move(handler), extras});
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
    throw ApiError{415,
                   "unsupported_media_type",
                   accepts_csv ? "request bodies must be sent as Content-Type: application/json "
                                 "or text/csv"
                               : "request bodies must be sent as Content-Type: application/json",
                   "",
                   {}};
  }
  const Call call{req, params, *principal};
  ApiResponse response = spec.handler(call);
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
      detail.empty()
          ? std::nullopt
          : std::optional<std::string>(detail.dump(-1, ' ', false, json::error_handler_t::replace));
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
      throw ApiError::NotFound("no route for " +
                               request.target.substr(0, request.target.find('?')));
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
      response =
          ApiError::Unavailable("the database is busy; retry", 1).ToResponse(request.request_id);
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
      response =
          ApiError{500, "internal", "internal error (see the server log)", "", {}}.ToResponse(
              request.request_id);
    }
  } catch (const std::exception& e) {
    LogError("unhandled exception", {{"request_id", request.request_id}, {"error", e.what()}});
    response = ApiError{500, "internal", "internal error (see the server log)", "", {}}.ToResponse(
        request.request_id);
  } catch (...) {
    // A bug, not a request error: a 500 and a log line, never a dead process.
    LogError("unhandled non-standard exception", {{"request_id", request.request_id}});
    response = ApiError{500, "internal", "internal error (see the server log)", "", {}}.ToResponse(
        request.request_id);
  }
  response.principal_id = principal.id;
  if (!request.request_id.empty()) response.headers.push_back({"X-Request-Id", request.request_id});
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  metrics_.RecordRequest(MethodLabel(request.method), route_label, response.status, seconds);
  return response;
}

std::optional<ApiError> Api::Admit(const ApiRequest& request, Scope needed, Principal* principal) {
  if (std::optional<ApiError> e = Authenticate(request, principal)) return e;
  int retry_after = 0;
  if (!rate_limiter_.Admit(principal->id, Now(), &retry_after)) {
    metrics_.RecordRejected("rate_limited");
    char rate[32];
    std::snprintf(rate, sizeof(rate), "%g", options_.rate_limit.requests_per_second);
    return ApiError{429,
                    "rate_limited",
                    "principal '" + principal->name + "' is over its request rate (" + rate +
                        " per second, bursts of " + std::to_string(options_.rate_limit.burst) +
                        "); retry after " + std::to_string(retry_after) + " s",
                    "",
                    {{"Retry-After", std::to_string(retry_after)}}};
  }
  if (!Satisfies(principal->scope, needed)) {
    const std::string need = ToString(needed);
    ApiError e{
        403,
        "insufficient_scope",
        std::string("this request needs a token with scope '") + need +
            "'; this token's scope is '" + ToString(principal->scope) + "'",
        "",
        {{"WWW-Authenticate", "Bearer error=\"insufficient_scope\", scope=\"" + need + "\""}}};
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
    return ApiError{429,
                    "too_many_requests",
                    "too many failed authentications from this address; retry after " +
                        std::to_string(retry_after) + " s",
                    "",
                    {{"Retry-After", std::to_string(retry_after)}}};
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

}  // namespace safetune::api
