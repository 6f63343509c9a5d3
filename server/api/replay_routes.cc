// POST /v1/replays: a policy replayed against a twin built from a dataset (text/csv or JSON).
#include "server/api/routes.h"

namespace safetune::api {

void AddReplayRoutes(RouteSink& sink, const service::AskService& asks,
                     const ReplayDto::Limits& limits) {
  sink.Add(
      "POST", "/v1/replays", Execution::kWorker, Scope::kAdmin,
      [&asks, limits](const Call& c) {
        const bool csv = IsCsvContentType(c.request.Header("content-type"));
        const ReplayDto dto = Unwrap(ReplayDto::FromRequest(c.request, c.params, csv, limits));
        return ApiResponse::Json(200, Unwrap(asks.Replay(dto)));
      },
      {.accepts_csv = true});
}

}  // namespace safetune::api
