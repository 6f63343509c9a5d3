// /v1/sessions: create, list, get, patch the limits, archive, and a session's audit trail.
#include "server/api/routes.h"

namespace safetune::api {

void AddSessionRoutes(RouteSink& sink, const service::SessionService& sessions,
                      const PageLimits& pages) {
  sink.Add("POST", "/v1/sessions", Execution::kWorker, Scope::kClinician,
           [&sessions](const Call& c) {
             RejectUnknownQuery(c.params, {});
             const CreateSessionDto dto = Unwrap(CreateSessionDto::FromJson(DecodeBody(c.request)));
             const service::SessionService::Created s = Unwrap(sessions.Create(c.actor(), dto));
             ApiResponse r =
                 ApiResponse::Json(s.created ? 201 : 200, SessionJson(s.row, sessions.types()));
             if (s.created) r.headers.push_back({"Location", "/v1/sessions/" + s.row.id});
             return r;
           });
  sink.Add(
      "GET", "/v1/sessions", Execution::kWorker, Scope::kRead,
      [&sessions, pages](const Call& c) {
        RejectUnknownQuery(c.params, {"subject", "page_size", "page_token"});
        const PageRequest page = ReadPage(c.params, 's', pages);
        std::optional<std::string> subject;
        if (auto it = c.params.query.find("subject"); it != c.params.query.end()) {
          subject = it->second;
        }
        return PageResponse<store::SessionRow>(
            sessions.List(c.actor(), subject, page.after, page.size + 1), page, 's',
            [](const store::SessionRow& r) { return r.rowid; },
            [&sessions](const store::SessionRow& r) { return SessionJson(r, sessions.types()); });
      },
      {.read_audit = "sessions.list"});
  sink.Add("GET", "/v1/sessions/{id}", Execution::kWorker, Scope::kRead,
           [&sessions](const Call& c) {
             RejectUnknownQuery(c.params, {});
             return ApiResponse::Json(
                 200, SessionJson(Unwrap(sessions.Get(c.actor(), c.path("id"))), sessions.types()));
           },
           {.read_audit = "session.read"});
  sink.Add("PATCH", "/v1/sessions/{id}", Execution::kWorker, Scope::kClinician,
           [&sessions](const Call& c) {
             RejectUnknownQuery(c.params, {});
             const PatchSessionDto dto = Unwrap(PatchSessionDto::FromJson(DecodeBody(c.request)));
             return ApiResponse::Json(
                 200, SessionJson(Unwrap(sessions.PatchSafety(c.actor(), c.path("id"), dto)),
                                  sessions.types()));
           });
  sink.Add("POST", "/v1/sessions/{id}/archive", Execution::kWorker, Scope::kClinician,
           [&sessions](const Call& c) {
             RejectUnknownQuery(c.params, {});
             return ApiResponse::Json(
                 200,
                 SessionJson(Unwrap(sessions.Archive(c.actor(), c.path("id"))), sessions.types()));
           });
  // Reading the trail is itself a read of the session's data, so it is audited too.
  sink.Add("GET", "/v1/sessions/{id}/audit", Execution::kWorker, Scope::kRead,
           [&sessions, pages](const Call& c) {
             RejectUnknownQuery(c.params, {"changes_only", "page_size", "page_token"});
             const PageRequest page = ReadPage(c.params, 'a', pages);
             const bool changes_only = BoolQuery(c.params, "changes_only");
             return PageResponse<store::AuditRow>(
                 Unwrap(sessions.ListAudit(c.actor(), c.path("id"), page.after, page.size + 1,
                                           changes_only)),
                 page, 'a', [](const store::AuditRow& r) { return r.id; }, AuditJson);
           },
           {.read_audit = "audit.read"});
}

}  // namespace safetune::api
