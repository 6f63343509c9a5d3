// GET /healthz, /readyz, /metrics (inline: never the database) and GET /v1/model-types.
#include "server/api/routes.h"

namespace safetune::api {

ApiError StorageUnavailable(store::StorageFault fault, std::string message) {
  ApiError e{503, "storage_unavailable", std::move(message), "", {}};
  // A fault that can clear without a restore (space freed, permissions restored, a transient
  // I/O error) invites a retry; a damaged file does not.
  if (fault != store::StorageFault::kCorrupt) {
    e.headers.push_back({"Retry-After", std::to_string(kStorageRetryAfterSeconds)});
  }
  return e;
}

namespace {

ApiResponse Readyz(store::HealthProbe* probe) {
  if (probe == nullptr) {
    throw ApiError::Unavailable("readiness is not being probed", kStorageRetryAfterSeconds);
  }
  const store::HealthProbe::Readiness r = probe->Check(std::chrono::steady_clock::now());
  if (r.ready) return ApiResponse::Json(200, {{"status", "ready"}});
  if (r.fault != store::StorageFault::kNone || r.stale) {
    throw StorageUnavailable(r.fault, r.message);
  }
  throw ApiError::Unavailable(r.message, kStorageRetryAfterSeconds);
}

ApiResponse MetricsText(const Metrics& metrics, store::HealthProbe* probe) {
  std::vector<Gauge> gauges;
  if (probe != nullptr) {
    const auto now = std::chrono::steady_clock::now();
    const store::ProbeSummary last = probe->Latest();
    if (last.gauges_known) {
      gauges.push_back({"safetune_open_sessions",
                        "Active (not archived) sessions, as counted by the last storage probe.",
                        static_cast<double>(last.open_sessions)});
      gauges.push_back({"safetune_pending_leases",
                        "Pending suggestions whose lease has not expired, as counted by the "
                        "last storage probe.",
                        static_cast<double>(last.pending_leases)});
    }
    gauges.push_back({"safetune_ready", "1 when /readyz answers 200, else 0.",
                      probe->Check(now).ready ? 1.0 : 0.0});
    if (last.status != store::ProbeStatus::kNotRun) {
      gauges.push_back({"safetune_storage_probe_age_seconds",
                        "Time since the last storage probe finished.",
                        std::chrono::duration<double>(now - last.finished_at).count()});
      gauges.push_back({"safetune_storage_probe_duration_seconds",
                        "How long the last storage probe took.", last.seconds});
    }
    if (last.free_bytes >= 0) {
      gauges.push_back({"safetune_storage_free_bytes",
                        "Free bytes on the file system that holds the database.",
                        static_cast<double>(last.free_bytes)});
    }
  }
  ApiResponse r;
  r.status = 200;
  r.content_type = "text/plain; version=0.0.4";
  r.body = metrics.Render(gauges);
  return r;
}

}  // namespace

void AddOpsRoutes(RouteSink& sink, Metrics& metrics, const ModelTypeRegistry& types,
                  std::function<store::HealthProbe*()> probe) {
  sink.Add("GET", "/healthz", Execution::kInline, kPublic, [](const Call&) {
    return ApiResponse::Json(200, {{"status", "ok"}});
  });
  // Inline: they read the health probe's cached state, never the database (store/health_probe.h).
  sink.Add("GET", "/readyz", Execution::kInline, kPublic,
           [probe](const Call&) { return Readyz(probe()); });
  sink.Add("GET", "/metrics", Execution::kInline, kPublic,
           [&metrics, probe](const Call&) { return MetricsText(metrics, probe()); });
  sink.Add("GET", "/v1/model-types", Execution::kWorker, Scope::kRead, [&types](const Call& c) {
    RejectUnknownQuery(c.params, {});
    nlohmann::json items = nlohmann::json::array();
    for (const ModelType* t : types.All()) {
      // Every type lists its policies the same way (the console's create form reads them).
      nlohmann::json d = t->Describe();
      if (!d.contains("policies")) d["policies"] = t->PolicyNames();
      if (!d.contains("default_policy")) d["default_policy"] = t->DefaultPolicy();
      items.push_back(std::move(d));
    }
    return ApiResponse::Json(200, {{"items", items}, {"next_page_token", nullptr}});
  });
}

}  // namespace safetune::api
