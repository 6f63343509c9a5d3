#include "server/http/http_client.h"

#include <cctype>
#include <charconv>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

namespace safetune::http {

namespace {

namespace beast = boost::beast;
namespace bhttp = boost::beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;

bool AllDigits(std::string_view s) {
  if (s.empty()) return false;
  for (char c : s) {
    if (!std::isdigit(static_cast<unsigned char>(c))) return false;
  }
  return true;
}

HttpResult Failure(HttpResult::Status status, std::string message) {
  HttpResult r;
  r.status = status;
  r.message = std::move(message);
  return r;
}

// Runs the io_context until the pending operation completes (each operation carries its own
// expiry, so this returns within it).
void RunOne(net::io_context& ioc) {
  ioc.restart();
  ioc.run();
}

}  // namespace

std::optional<HttpUrl> ParseHttpUrl(std::string_view url, std::string* why) {
  auto fail = [&](const std::string& what) {
    if (why) *why = "bad server URL '" + std::string(url) + "': " + what;
    return std::nullopt;
  };
  for (char c : url) {
    if (static_cast<unsigned char>(c) <= 0x20 || c == 0x7f) {
      return fail("contains a space or a control character");
    }
  }
  constexpr std::string_view kScheme = "http://";
  if (url.substr(0, 8) == "https://") {
    return fail("https is not supported by this client (plain http://host:port only)");
  }
  if (url.substr(0, kScheme.size()) != kScheme) return fail("must start with http://");
  std::string_view rest = url.substr(kScheme.size());
  const std::size_t slash = rest.find('/');
  std::string_view authority = rest.substr(0, slash);
  std::string_view path = slash == std::string_view::npos ? std::string_view() : rest.substr(slash);
  if (path.find_first_of("?#") != std::string_view::npos)
    return fail("a query or fragment is not allowed");
  if (authority.find('@') != std::string_view::npos) return fail("user info is not allowed");
  HttpUrl u;
  std::string_view port;
  if (!authority.empty() && authority.front() == '[') {  // [v6]:port
    const std::size_t close = authority.find(']');
    if (close == std::string_view::npos) return fail("unterminated IPv6 address");
    u.host = std::string(authority.substr(1, close - 1));
    if (authority.substr(close + 1, 1) != ":") return fail("a port is required (http://host:port)");
    port = authority.substr(close + 2);
  } else {
    const std::size_t colon = authority.rfind(':');
    if (colon == std::string_view::npos) return fail("a port is required (http://host:port)");
    u.host = std::string(authority.substr(0, colon));
    port = authority.substr(colon + 1);
  }
  if (u.host.empty()) return fail("no host");
  if (!AllDigits(port) || port.size() > 5) return fail("the port must be a number in 1..65535");
  int p = 0;
  std::from_chars(port.data(), port.data() + port.size(), p);
  if (p < 1 || p > 65535) return fail("the port must be a number in 1..65535");
  u.port = std::to_string(p);
  while (!path.empty() && path.back() == '/') path.remove_suffix(1);
  u.prefix = std::string(path);
  return u;
}

bool HttpClientOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* what) {
    if (why) *why = what;
    return false;
  };
  if (connect_timeout.count() <= 0) return fail("connect_timeout must be > 0");
  if (request_timeout.count() <= 0) return fail("request_timeout must be > 0");
  if (max_body == 0) return fail("max_body must be > 0");
  return true;
}

std::string_view ToString(HttpResult::Status s) {
  switch (s) {
    case HttpResult::Status::kOk: return "ok";
    case HttpResult::Status::kConnectFailed: return "connect_failed";
    case HttpResult::Status::kTimeout: return "timeout";
    case HttpResult::Status::kProtocolError: return "protocol_error";
    case HttpResult::Status::kNotJson: return "not_json";
  }
  return "unknown";
}

std::string HttpResult::ErrorCode() const {
  if (!json.is_object() || !json.contains("error") || !json["error"].is_object()) return "";
  const nlohmann::json& e = json["error"];
  return e.contains("code") && e["code"].is_string() ? e["code"].get<std::string>() : "";
}

std::string HttpResult::ErrorMessage() const {
  if (!json.is_object() || !json.contains("error") || !json["error"].is_object()) return "";
  const nlohmann::json& e = json["error"];
  return e.contains("message") && e["message"].is_string() ? e["message"].get<std::string>() : "";
}

std::string HttpResult::BriefReport() const {
  if (status != Status::kOk) {
    std::string s = std::string(ToString(status)) + ": " + message;
    if (http_status != 0) s += " (HTTP " + std::to_string(http_status) + ")";
    return s;
  }
  std::string s = "HTTP " + std::to_string(http_status);
  const std::string code = ErrorCode();
  if (!code.empty()) s += " " + code + ": " + ErrorMessage();
  return s;
}

std::optional<HttpClient> HttpClient::Create(std::string_view url, const HttpClientOptions& options,
                                             std::string* why) {
  if (!options.IsValid(why)) return std::nullopt;
  std::optional<HttpUrl> u = ParseHttpUrl(url, why);
  if (!u) return std::nullopt;
  return HttpClient(std::move(*u), options);
}

HttpResult HttpClient::Call(std::string_view method, std::string_view target,
                            const nlohmann::json* body, const Headers& headers) const {
  const bhttp::verb verb = bhttp::string_to_verb(beast::string_view(method.data(), method.size()));
  if (verb == bhttp::verb::unknown) {
    return Failure(HttpResult::Status::kProtocolError,
                   "unknown method '" + std::string(method) + "'");
  }
  if (target.empty() || target.front() != '/') {
    return Failure(HttpResult::Status::kProtocolError, "the request target must start with /");
  }
  const std::string where = url_.host + ":" + url_.port;
  try {
    net::io_context ioc;
    tcp::resolver resolver(ioc);
    beast::error_code ec;
    const tcp::resolver::results_type endpoints = resolver.resolve(url_.host, url_.port, ec);
    if (ec) {
      return Failure(HttpResult::Status::kConnectFailed,
                     "cannot resolve " + url_.host + ": " + ec.message());
    }
    beast::tcp_stream stream(ioc);
    stream.expires_after(options_.connect_timeout);
    stream.async_connect(endpoints, [&](beast::error_code e, const tcp::endpoint&) { ec = e; });
    RunOne(ioc);
    if (ec == beast::error::timeout) {
      return Failure(HttpResult::Status::kTimeout,
                     "no connection to " + where + " within " +
                         std::to_string(options_.connect_timeout.count()) + " ms");
    }
    if (ec)
      return Failure(HttpResult::Status::kConnectFailed,
                     "cannot connect to " + where + ": " + ec.message());

    bhttp::request<bhttp::string_body> req(verb, url_.prefix + std::string(target), 11);
    req.set(bhttp::field::host, url_.host + ":" + url_.port);
    req.set(bhttp::field::user_agent, options_.user_agent);
    req.set(bhttp::field::accept, "application/json");
    req.keep_alive(false);
    for (const auto& [name, value] : headers) req.set(name, value);
    if (body != nullptr) {
      req.set(bhttp::field::content_type, "application/json");
      req.body() = body->dump();
    }
    req.prepare_payload();

    stream.expires_after(options_.request_timeout);
    bhttp::async_write(stream, req, [&](beast::error_code e, std::size_t) { ec = e; });
    RunOne(ioc);
    auto timed_out = [&] {
      return Failure(HttpResult::Status::kTimeout,
                     "no complete answer from " + where + " within " +
                         std::to_string(options_.request_timeout.count()) + " ms");
    };
    if (ec == beast::error::timeout) return timed_out();
    if (ec)
      return Failure(HttpResult::Status::kProtocolError,
                     "sending to " + where + ": " + ec.message());

    beast::flat_buffer buffer;
    bhttp::response_parser<bhttp::string_body> parser;
    parser.body_limit(options_.max_body);
    parser.header_limit(64 * 1024);
    const auto too_large = [&] {
      return Failure(HttpResult::Status::kProtocolError,
                     "the answer's body is over " + std::to_string(options_.max_body) + " bytes");
    };
    // The header first, and the declared length checked here: with one async_read of the whole
    // message, Beast 1.74 let a Content-Length over body_limit through (HttpClientTest.
    // BodyOverTheLimitIsAProtocolError); the body's size is checked again at the end.
    bhttp::async_read_header(stream, buffer, parser,
                             [&](beast::error_code e, std::size_t) { ec = e; });
    RunOne(ioc);
    if (ec == beast::error::timeout) return timed_out();
    if (ec == bhttp::error::body_limit) return too_large();
    if (ec)
      return Failure(HttpResult::Status::kProtocolError,
                     "reading from " + where + ": " + ec.message());
    if (parser.content_length() && *parser.content_length() > options_.max_body) return too_large();
    if (!parser.is_done()) {
      bhttp::async_read(stream, buffer, parser, [&](beast::error_code e, std::size_t) { ec = e; });
      RunOne(ioc);
    }
    if (ec == beast::error::timeout) return timed_out();
    if (ec == bhttp::error::body_limit) return too_large();
    if (ec)
      return Failure(HttpResult::Status::kProtocolError,
                     "reading from " + where + ": " + ec.message());
    if (parser.get().body().size() > options_.max_body) return too_large();
    beast::error_code ignored;
    stream.socket().shutdown(tcp::socket::shutdown_both, ignored);

    const bhttp::response<bhttp::string_body>& res = parser.get();
    HttpResult r;
    r.http_status = static_cast<int>(res.result_int());
    r.body = res.body();
    if (auto it = res.find(bhttp::field::retry_after); it != res.end()) {
      const std::string_view v(it->value().data(), it->value().size());
      int s = 0;
      if (AllDigits(v) && v.size() < 7 &&
          std::from_chars(v.data(), v.data() + v.size(), s).ec == std::errc()) {
        r.retry_after_s = s;
      }
    }
    if (r.body.empty()) return r;  // json stays null
    r.json = nlohmann::json::parse(r.body, nullptr, /*allow_exceptions=*/false);
    if (r.json.is_discarded()) {
      r.json = nullptr;
      r.status = HttpResult::Status::kNotJson;
      const auto ct = res.find(bhttp::field::content_type);
      r.message = "the answer (HTTP " + std::to_string(r.http_status) + ", " +
                  (ct == res.end() ? std::string("no Content-Type")
                                   : std::string(ct->value().data(), ct->value().size())) +
                  ") is not JSON: " + r.body.substr(0, 120);
    }
    return r;
  } catch (const std::exception& e) {  // allocation or an asio internal error: still a status
    return Failure(HttpResult::Status::kProtocolError,
                   std::string("request to ") + where + ": " + e.what());
  }
}

}  // namespace safetune::http
