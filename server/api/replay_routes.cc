// POST /v1/replays: a policy replayed against a twin built from a dataset (text/csv or JSON).
#include "server/api/routes.h"

namespace safetune::api {

void AddReplayRoutes(RouteSink& sink, const service::AskService& asks,
                     const ReplayDto::Limits& limits) {
  sink.Add("POST", "/v1/replays", Execution::kWorker, Scope::kAdmin,
           [&asks, limits, vocabulary = asks.ReplayVocabulary()](const Call& c) {
             const bool csv = IsCsvContentType(c.request.Header("content-type"));
             ReplayDto dto =
                 Unwrap(ReplayDto::FromRequest(c.request, c.params, csv, limits, vocabulary));
             return ApiResponse::Json(200, Unwrap(asks.Replay(std::move(dto))));
           },
           {.accepts_csv = true});
}

}  // namespace safetune::api
