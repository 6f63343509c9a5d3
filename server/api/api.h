// Api: the v1 REST resources over a Database, without sockets.
//
// Handle() does everything a request needs after the bytes have arrived: routing (404/405),
// authentication (401; 429 for an address with too many failures), the principal's request
// rate (429), the route's scope (403), content-type checks (415), body decoding and validation
// (400/422), the handler's one transaction, the read audit, error rendering, metrics. The HTTP
// layer only asks NeedsWorker() to decide whether to run Handle() on the worker pool or inline.
//
// Each route names in its table entry the scope a token needs (scope.h) and, for reads of a
// session's data, the audit action; the audit row and the token's last-used time are written
// off the request's path by an AccessRecorder (access_recorder.h).
//
// GET /readyz and GET /metrics run inline on the network thread and never touch the database:
// they answer from the HealthProbe's last result (store/health_probe.h). Without an attached
// probe /readyz is 503 and /metrics has no database gauges.
//
// The routes live in one file per resource (routes.h): each decodes its DTO (dto.h), calls a
// service (server/service/session_service.h, ask_service.h) and renders the result. The
// suggestion, posterior and replay routes ask the Advisor of the session's model type (the
// trained artifacts, loaded once at startup: service/advisor_registry.h); a model type without
// one answers 503 `models_unavailable` naming the type.
//
//   Api api(*db, registry, metrics, {.auth = AuthMode::kToken}, advisors);
//   ApiResponse r = api.Handle(request);
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "models/model_type.h"
#include "server/api/access_recorder.h"
#include "server/api/api_types.h"
#include "server/api/metrics.h"
#include "server/api/rate_limits.h"
#include "server/api/router.h"
#include "server/api/routes.h"
#include "server/api/scope.h"
#include "server/service/advisor_registry.h"
#include "server/service/ask_service.h"
#include "server/service/session_service.h"
#include "server/service/utc_time.h"
#include "server/store/database.h"
#include "server/store/group_commit.h"
#include "server/store/health_probe.h"

namespace safetune::api {

enum class AuthMode { kToken, kNone };

struct ApiOptions {
  AuthMode auth = AuthMode::kToken;
  // With AuthMode::kNone every request acts as this principal (local development only).
  std::string dev_principal = "local-dev";
  int default_page_size = 50;
  int max_page_size = 200;
  // Suggestions: the lease of a new pending suggestion unless the ask names one.
  int default_lease_seconds = 900;
  int max_lease_seconds = 86400;
  // A session's GP is refused (422 history_too_long) beyond this many data points.
  int max_model_points = 1000;
  // POST /v1/replays: at most this many dataset rows (413) and trials x steps proposals (422);
  // at most `max_concurrent_replays` run at once (503 replay_busy beyond).
  int max_replay_rows = 20000;
  int max_replay_proposals = 1000;
  int max_concurrent_replays = 1;
  // Requests per principal (a token bucket; 429 rate_limited beyond it).
  RateLimiter::Options rate_limit{};
  // Failed authentications per client address (429 too_many_requests beyond them).
  AuthFailureLimiter::Options auth_failures{};
  // The read-audit rows and token last-used times, written in batches off the request path.
  AccessRecorder::Options access_recorder{};
  // The clock of the limits and of last_used_at's granularity; null: steady_clock::now.
  Clock clock{};
  bool IsValid(std::string* why) const;
};

class Api : private RouteSink {
 public:
  // Does NOT take ownership; all three must outlive the Api. `advisors` is copied (it shares
  // its advisors, which must outlive the Api when added unowned); empty: no models loaded.
  Api(store::Database& db, const ModelTypeRegistry& types, Metrics& metrics, ApiOptions options,
      service::AdvisorRegistry advisors = {});

  ~Api() override;

  ApiResponse Handle(const ApiRequest& request);
  bool NeedsWorker(const ApiRequest& request) const;
  // The probe /readyz and /metrics answer from, told about storage faults that requests see.
  // Does NOT take ownership; it must outlive the Api. Attach before serving.
  void AttachHealthProbe(store::HealthProbe* probe) { health_probe_ = probe; }
  const Router& router() const { return router_; }
  // The scope `route` (one of router().routes()) needs; std::nullopt for the public ones.
  std::optional<Scope> RequiredScope(const Route& route) const;
  // Blocks until every read audit and last-used time queued so far is committed.
  bool FlushAccessRecords() { return recorder_.Flush(); }
  // Writes what is queued and stops the background writer: call before closing the database.
  void Shutdown() { recorder_.Stop(); }

 private:
  struct RouteSpec {
    std::optional<Scope> scope;  // std::nullopt: public (no token)
    RouteHandler handler;
    RouteExtras extras;
  };
  // RouteSink: the route files add their routes here.
  void Add(const std::string& method, const std::string& pattern, Execution exec,
           std::optional<Scope> scope, RouteHandler handler, RouteExtras extras) override;
  const RouteSpec& SpecOf(const Route& route) const;
  // Authentication, rate, scope, content type, the handler, the read audit. Sets *principal as
  // soon as the token is known to be valid.
  ApiResponse Dispatch(const RouteSpec& spec, const ApiRequest& request, const RouteParams& params,
                       Principal* principal);
  std::optional<ApiError> Admit(const ApiRequest& request, Scope needed, Principal* principal);
  std::optional<ApiError> Authenticate(const ApiRequest& request, Principal* principal);
  void AuditRead(const RouteSpec& spec, const Call& call);
  SteadyTime Now() const;

  store::Database& db_;
  const ModelTypeRegistry& types_;
  Metrics& metrics_;
  ApiOptions options_;
  Router router_;
  std::int64_t dev_principal_id_ = 0;
  store::HealthProbe* health_probe_ = nullptr;
  // Observation writes share commits (server/store/group_commit.h).
  std::unique_ptr<store::GroupCommitter> committer_;
  service::SessionService sessions_;
  service::AskService asks_;
  std::vector<RouteSpec> specs_;  // parallel to router_.routes()
  RateLimiter rate_limiter_;
  AuthFailureLimiter auth_failures_;
  AccessRecorder recorder_;
};

using service::NowUtc;
using service::UtcAfter;

}  // namespace safetune::api
