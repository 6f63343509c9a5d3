#include "server/ui/console_routes.h"

#include <string>

#include "server/ui/assets.h"

namespace safetune::ui {

namespace {

void AddSecurityHeaders(api::ApiResponse* r) {
  r->headers.push_back({"Content-Security-Policy", kConsoleCsp});
  r->headers.push_back({"Referrer-Policy", "no-referrer"});
  r->headers.push_back({"X-Frame-Options", "DENY"});
  r->headers.push_back({"Cross-Origin-Opener-Policy", "same-origin"});
  r->headers.push_back({"Cross-Origin-Resource-Policy", "same-origin"});
}

api::ApiResponse Redirect(const std::string& location) {
  api::ApiResponse r;
  r.status = 302;
  r.content_type = "text/plain; charset=utf-8";
  r.body = "see " + location + "\n";
  r.headers.push_back({"Location", location});
  AddSecurityHeaders(&r);
  return r;
}

api::ApiResponse Serve(std::string_view name) {
  const Asset* asset = FindAsset(name);
  if (asset == nullptr) {
    throw api::ApiError::NotFound("no console asset named '" + std::string(name) + "'");
  }
  api::ApiResponse r;
  r.status = 200;
  r.content_type = std::string(asset->content_type);
  r.body = std::string(asset->body);
  AddSecurityHeaders(&r);
  return r;
}

}  // namespace

void AddConsoleRoutes(api::RouteSink& sink) {
  using api::Call;
  using api::Execution;
  sink.Add("GET", "/", Execution::kInline, api::kPublic,
           [](const Call&) { return Redirect("/ui/"); });
  sink.Add("GET", "/ui", Execution::kInline, api::kPublic,
           [](const Call&) { return Redirect("/ui/"); });
  sink.Add("GET", "/ui/", Execution::kInline, api::kPublic,
           [](const Call&) { return Serve("index.html"); });
  sink.Add("GET", "/ui/{asset}", Execution::kInline, api::kPublic,
           [](const Call& c) { return Serve(c.path("asset")); });
}

}  // namespace safetune::ui
