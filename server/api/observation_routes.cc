// /v1/sessions/{id}/observations: record one (idempotent with Idempotency-Key), list them.
#include "server/api/routes.h"

namespace safetune::api {

void AddObservationRoutes(RouteSink& sink, const service::SessionService& sessions,
                          const PageLimits& pages) {
  sink.Add(
      "POST", "/v1/sessions/{id}/observations", Execution::kWorker, Scope::kClinician,
      [&sessions](const Call& c) {
        RejectUnknownQuery(c.params, {});
        const std::string key = IdempotencyKey(c.request);
        const CreateObservationDto dto =
            Unwrap(CreateObservationDto::FromJson(DecodeBody(c.request)));
        const service::SessionService::Recorded o =
            Unwrap(sessions.Observe(c.actor(), c.path("id"), dto, key));
        ApiResponse r = ApiResponse::Json(o.created ? 201 : 200, ObservationJson(o.row));
        if (o.created) {
          r.headers.push_back({"Location", "/v1/sessions/" + o.row.session_id + "/observations"});
        }
        return r;
      });
  sink.Add(
      "GET", "/v1/sessions/{id}/observations", Execution::kWorker, Scope::kRead,
      [&sessions, pages](const Call& c) {
        RejectUnknownQuery(c.params, {"page_size", "page_token"});
        const PageRequest page = ReadPage(c.params, 'o', pages);
        return PageResponse<store::ObservationRow>(
            Unwrap(sessions.ListObservations(c.actor(), c.path("id"), page.after, page.size + 1)),
            page, 'o', [](const store::ObservationRow& r) { return r.seq; }, ObservationJson);
      },
      {.read_audit = "observations.read"});
}

}  // namespace safetune::api
