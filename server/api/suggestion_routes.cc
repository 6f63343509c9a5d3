// /v1/sessions/{id}/suggestions (ask, list, get, the MILP as LP text) and .../posterior.
#include "server/api/routes.h"

namespace safetune::api {

void AddSuggestionRoutes(RouteSink& sink, const service::AskService& asks, const PageLimits& pages,
                         const LeaseLimits& leases) {
  sink.Add("POST", "/v1/sessions/{id}/suggestions", Execution::kWorker, Scope::kClinician,
           [&asks, leases](const Call& c) {
             RejectUnknownQuery(c.params, {});
             const std::string key = IdempotencyKey(c.request);
             int lease_seconds = leases.default_seconds;
             nlohmann::json state;
             if (!c.request.body.empty()) {
               CreateSuggestionDto dto =
                   Unwrap(CreateSuggestionDto::FromJson(DecodeBody(c.request), leases.max_seconds));
               if (dto.lease_seconds) lease_seconds = *dto.lease_seconds;
               state = std::move(dto.state);
             }
             const service::AskService::Asked a =
                 Unwrap(asks.Ask(c.actor(), c.path("id"), key, lease_seconds, state));
             ApiResponse r = ApiResponse::Json(a.created ? 201 : 200, SuggestionJson(a.row, a.now));
             if (a.created) {
               r.headers.push_back(
                   {"Location", "/v1/sessions/" + a.row.session_id + "/suggestions/" + a.row.id});
             }
             return r;
           });
  sink.Add("GET", "/v1/sessions/{id}/suggestions", Execution::kWorker, Scope::kRead,
           [&asks, pages](const Call& c) {
             RejectUnknownQuery(c.params, {"page_size", "page_token"});
             const PageRequest page = ReadPage(c.params, 'g', pages);
             std::vector<store::SuggestionRow> rows =
                 Unwrap(asks.List(c.actor(), c.path("id"), page.after, page.size + 1));
             const std::string now = service::NowUtc();
             return PageResponse<store::SuggestionRow>(
                 std::move(rows), page, 'g', [](const store::SuggestionRow& r) { return r.seq; },
                 [&now](const store::SuggestionRow& r) { return SuggestionJson(r, now); });
           },
           {.read_audit = "suggestions.read"});
  sink.Add("GET", "/v1/sessions/{id}/suggestions/{sid}", Execution::kWorker, Scope::kRead,
           [&asks](const Call& c) {
             RejectUnknownQuery(c.params, {});
             const store::SuggestionRow row =
                 Unwrap(asks.Get(c.actor(), c.path("id"), c.path("sid"), false));
             return ApiResponse::Json(200, SuggestionJson(row, service::NowUtc()));
           },
           {.read_audit = "suggestion.read"});
  sink.Add("GET", "/v1/sessions/{id}/suggestions/{sid}/milp", Execution::kWorker, Scope::kRead,
           [&asks](const Call& c) {
             RejectUnknownQuery(c.params, {});
             const std::string& sid = c.path("sid");
             ApiResponse r;
             r.status = 200;
             r.content_type = "text/plain; charset=utf-8";
             r.body = Unwrap(asks.MilpText(c.actor(), c.path("id"), sid));
             r.headers.push_back({"Content-Disposition", "inline; filename=\"" + sid + ".lp\""});
             return r;
           },
           {.read_audit = "suggestion_milp.read"});
  sink.Add("GET", "/v1/sessions/{id}/posterior", Execution::kWorker, Scope::kRead,
           [&asks](const Call& c) {
             RejectUnknownQuery(c.params, {});
             return ApiResponse::Json(200, Unwrap(asks.Posterior(c.actor(), c.path("id"))));
           },
           {.read_audit = "posterior.read"});
}

}  // namespace safetune::api
