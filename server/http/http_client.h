// HttpClient: a small synchronous HTTP/1.1 client (Boost.Beast 1.74) for the CLI's own clients of
// the service (`safetune sim aircraft fly`, `safetune sim admets fly`).
//
// Plain http://host:port only (no TLS, no redirects, no proxies); one connection per request
// (`Connection: close`), so nothing is shared between calls and a server restart between two
// calls costs nothing. Every phase is bounded: the connect by connect_timeout, the write and the
// whole response by request_timeout (Beast's tcp_stream expiry), the body by max_body. Nothing a
// server, a network or a URL can do makes it throw or crash: every failure is a status and a
// message (a refused connection, a name that does not resolve, a timeout, a broken or oversized
// response, a body that is not JSON).
//
//   std::string why;
//   std::optional<HttpClient> c = HttpClient::Create("http://127.0.0.1:8080", {}, &why);
//   if (!c) { report(why); }
//   HttpResult r = c->Call("POST", "/v1/sessions", &body, {{"Authorization", "Bearer st_..."}});
//   if (!r.IsUsable()) { report(r.BriefReport()); }        // transport or not JSON
//   else if (r.http_status != 201) { report(r.ErrorCode() + ": " + r.ErrorMessage()); }
//   else { use(r.json); }
#pragma once

#include <chrono>
#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

namespace safetune::http {

// A parsed http://host:port[/prefix] URL. The prefix (no trailing slash) is put before every
// request target, so a service behind a path-routing proxy works.
struct HttpUrl {
  std::string host;
  std::string port;
  std::string prefix;
};
// nullopt and *why for anything but http://HOST:PORT[/PATH]: another scheme (https is named:
// this client has no TLS), no host, no or a non-numeric port, a port outside 1..65535, a query,
// a fragment, user info, or a control character or space.
std::optional<HttpUrl> ParseHttpUrl(std::string_view url, std::string* why);

struct HttpClientOptions {
  std::chrono::milliseconds connect_timeout{5000};
  std::chrono::milliseconds request_timeout{60000};  // the write and the whole response
  std::size_t max_body = 16u << 20;                  // response body limit, bytes
  std::string user_agent = "safetune-client";
  bool IsValid(std::string* why) const;
};

struct HttpResult {
  enum class Status {
    kOk = 0,         // a complete response; json holds its body when IsUsable()
    kConnectFailed,  // refused, unreachable, or the host name does not resolve
    kTimeout,        // connect, write or response over its limit
    kProtocolError,  // a broken or oversized response, or the connection dropped mid-way
    kNotJson,        // a complete response whose body is not JSON
  };
  Status status = Status::kOk;
  std::string message;               // why, for anything but kOk
  int http_status = 0;               // the response status (also for kNotJson)
  std::string body;                  // the raw body (also for kNotJson)
  nlohmann::json json;               // the parsed body (null for an empty body)
  std::optional<int> retry_after_s;  // Retry-After, when it is a number of seconds

  // A complete JSON (or empty) response, whatever its HTTP status.
  bool IsUsable() const { return status == Status::kOk; }
  bool IsSuccess() const { return IsUsable() && http_status >= 200 && http_status < 300; }
  // The service's error shape {"error": {"code", "message", ...}}; empty when absent.
  std::string ErrorCode() const;
  std::string ErrorMessage() const;
  // "connect_failed: ..." / "HTTP 409 no_safe_setting: ..." / "HTTP 200" for reports.
  std::string BriefReport() const;
};
std::string_view ToString(HttpResult::Status s);

class HttpClient {
 public:
  using Headers = std::vector<std::pair<std::string, std::string>>;

  // nullopt and *why for a bad URL or invalid options. Nothing is connected yet.
  static std::optional<HttpClient> Create(std::string_view url, const HttpClientOptions& options,
                                          std::string* why);

  // One request: target is the path and query ("/v1/sessions?page_size=5"), put after the URL's
  // prefix. With a body, it is sent as application/json. Never throws.
  HttpResult Call(std::string_view method, std::string_view target,
                  const nlohmann::json* body = nullptr, const Headers& headers = {}) const;

  const HttpUrl& url() const { return url_; }
  const HttpClientOptions& options() const { return options_; }

 private:
  HttpClient(HttpUrl url, HttpClientOptions options)
      : url_(std::move(url)), options_(std::move(options)) {}
  HttpUrl url_;
  HttpClientOptions options_;
};

}  // namespace safetune::http
