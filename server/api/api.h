// Api: the v1 REST resources over a Database, without sockets.
//
// Handle() does everything a request needs after the bytes have arrived: routing (404/405),
// authentication (401), content-type checks (415), body decoding and validation (400/422),
// the handler's one transaction, error rendering, metrics. The HTTP layer only asks
// NeedsWorker() to decide whether to run Handle() on the worker pool or inline.
//
//   Api api(*db, registry, metrics, {.auth = AuthMode::kToken});
//   ApiResponse r = api.Handle(request);
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "models/model_type.h"
#include "server/api/api_types.h"
#include "server/api/metrics.h"
#include "server/api/router.h"
#include "server/store/database.h"

namespace safetune::api {

enum class AuthMode { kToken, kNone };

struct ApiOptions {
  AuthMode auth = AuthMode::kToken;
  // With AuthMode::kNone every request acts as this principal (local development only).
  std::string dev_principal = "local-dev";
  int default_page_size = 50;
  int max_page_size = 200;
  bool IsValid(std::string* why) const;
};

struct Principal {
  std::int64_t id = 0;
  std::string name;
};

class Api {
 public:
  // Does NOT take ownership; all three must outlive the Api.
  Api(store::Database& db, const ModelTypeRegistry& types, Metrics& metrics, ApiOptions options);

  ApiResponse Handle(const ApiRequest& request);
  bool NeedsWorker(const ApiRequest& request) const;
  const Router& router() const { return router_; }

 private:
  struct Call {
    const ApiRequest& request;
    const RouteParams& params;
    Principal principal;
  };
  using Method = ApiResponse (Api::*)(const Call&);
  void AddRoute(const std::string& method, const std::string& pattern, Execution exec,
                bool requires_auth, Method handler);

  std::optional<ApiError> Authenticate(const ApiRequest& request, Principal* principal);

  ApiResponse Healthz(const Call& call);
  ApiResponse Readyz(const Call& call);
  ApiResponse MetricsText(const Call& call);
  ApiResponse ListModelTypes(const Call& call);
  ApiResponse CreateSession(const Call& call);
  ApiResponse ListSessions(const Call& call);
  ApiResponse GetSession(const Call& call);
  ApiResponse PatchSession(const Call& call);
  ApiResponse ArchiveSession(const Call& call);
  ApiResponse CreateObservation(const Call& call);
  ApiResponse ListObservations(const Call& call);

  store::Database& db_;
  const ModelTypeRegistry& types_;
  Metrics& metrics_;
  ApiOptions options_;
  Router router_;
  std::int64_t dev_principal_id_ = 0;
};

// "2026-12-13T07:20:00.123Z"
std::string NowUtc();

}  // namespace safetune::api
