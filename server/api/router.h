// Router: method + path pattern ("/v1/sessions/{id}") -> handler, with 404 / 405 (+ Allow).
// The route table is also the source of truth the OpenAPI contract test compares against.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "server/api/api_types.h"

namespace safetune::api {

// Where a handler runs: kInline on the I/O thread (trivial, no I/O), kWorker on the bounded
// worker pool (database, numerics).
enum class Execution { kInline, kWorker };

struct RouteParams {
  std::map<std::string, std::string> path;   // {id} -> value
  std::map<std::string, std::string> query;  // percent-decoded
};

struct RequestContext;  // defined by the handlers (principal, request id, ...)
using Handler = std::function<ApiResponse(const ApiRequest&, const RouteParams&)>;

struct Route {
  std::string method;
  std::string pattern;
  Execution execution = Execution::kWorker;
  bool requires_auth = true;
  Handler handler;
};

struct RouteMatch {
  const Route* route = nullptr;  // null: see status
  RouteParams params;
  int status = 200;   // 404 no such path, 405 path exists but not this method
  std::string allow;  // for 405: "GET, POST"
  // For 400: what is wrong with the target ("a malformed %-escape", "invalid UTF-8").
  std::string bad_query_reason;
  bool bad_encoding = false;  // 400 because the target or a decoded part is not UTF-8
};

class Router {
 public:
  void Add(Route route);
  // `target` may carry a query string. A malformed query (bad %-escape) matches with status 400,
  // and so does a target, or a decoded query key or value, that is not well-formed UTF-8
  // (bad_encoding): nothing downstream ever sees bytes it could not echo.
  RouteMatch Match(const std::string& method, const std::string& target) const;
  const std::vector<Route>& routes() const { return routes_; }

 private:
  std::vector<Route> routes_;
};

// Percent-decoding ('+' is a space in queries); false on a malformed escape.
bool PercentDecode(const std::string& in, std::string* out);

}  // namespace safetune::api
