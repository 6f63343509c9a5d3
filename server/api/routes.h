// The v1 route files: one per resource, each a few dozen lines of decode DTO -> call a service
// -> render. Api (api.h) owns the services and the table and does everything before and after a
// handler (authentication, rate, scope, media type, the read audit, error rendering).
//
// A route file adds its routes to a RouteSink, naming for each the method, the pattern, where
// it runs, the scope a token needs and, for reads of a session's data, the audit action. A
// handler raises ApiError for anything the request got wrong (request_params.h); Api::Handle
// renders it in the one error shape.
//
//   sink.Add("GET", "/v1/sessions/{id}", Execution::kWorker, Scope::kRead,
//            [&](const Call& c) { return ApiResponse::Json(200, SessionJson(...)); },
//            {.read_audit = "session.read"});
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include "models/model_type.h"
#include "server/api/api_types.h"
#include "server/api/metrics.h"
#include "server/api/request_params.h"
#include "server/api/router.h"
#include "server/api/scope.h"
#include "server/service/ask_service.h"
#include "server/service/session_service.h"
#include "server/service/utc_time.h"
#include "server/store/health_probe.h"

namespace safetune::api {

struct Principal {
  std::int64_t id = 0;
  std::string name;
  Scope scope = Scope::kAdmin;
  std::string token_id;  // empty with AuthMode::kNone
};

// What an Api route's table entry says beyond method, pattern, execution and scope.
struct RouteExtras {
  bool accepts_csv = false;
  // Audit action of a successful read of a session's data ("session.read"); null: none.
  const char* read_audit = nullptr;
};

// One admitted request as a handler sees it.
struct Call {
  const ApiRequest& request;
  const RouteParams& params;
  const Principal& principal;
  service::Actor actor() const { return {principal.id, request.request_id}; }
  const std::string& path(const std::string& name) const { return params.path.at(name); }
};
using RouteHandler = std::function<ApiResponse(const Call&)>;

inline constexpr std::optional<Scope> kPublic = std::nullopt;

class RouteSink {
 public:
  virtual ~RouteSink() = default;
  // `scope` std::nullopt: public (no token). A route that is not GET never needs only kRead.
  virtual void Add(const std::string& method, const std::string& pattern, Execution exec,
                   std::optional<Scope> scope, RouteHandler handler, RouteExtras extras = {}) = 0;
};

// GET /healthz, /readyz, /metrics, /v1/model-types. `probe` returns the attached health probe
// (null: none).
void AddOpsRoutes(RouteSink& sink, Metrics& metrics, const ModelTypeRegistry& types,
                  std::function<store::HealthProbe*()> probe);
// /v1/sessions and /v1/sessions/{id} (create, list, get, patch, archive).
void AddSessionRoutes(RouteSink& sink, const service::SessionService& sessions,
                      const PageLimits& pages);
// /v1/sessions/{id}/observations.
void AddObservationRoutes(RouteSink& sink, const service::SessionService& sessions,
                          const PageLimits& pages);
// /v1/sessions/{id}/suggestions[/{sid}[/milp]] and /v1/sessions/{id}/posterior.
struct LeaseLimits {
  int default_seconds = 900;
  int max_seconds = 86400;
};
void AddSuggestionRoutes(RouteSink& sink, const service::AskService& asks, const PageLimits& pages,
                         const LeaseLimits& leases);
// POST /v1/replays.
void AddReplayRoutes(RouteSink& sink, const service::AskService& asks,
                     const ReplayDto::Limits& limits);

// The 503 of a storage fault (store::StorageFault): Retry-After unless the file is damaged.
ApiError StorageUnavailable(store::StorageFault fault, std::string message);
inline constexpr int kStorageRetryAfterSeconds = 5;

}  // namespace safetune::api
