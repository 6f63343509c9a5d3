// HttpClient (server/http/http_client.h): the URL rules and every way a request can fail without
// an exception or a crash (refused port, a server that never answers, a body that is not JSON,
// a dropped or oversized answer), against throwaway sockets on 127.0.0.1.
#include "server/http/http_client.h"

#include <memory>
#include <stdexcept>
#include <string>
#include <thread>

#include <gtest/gtest.h>
#include <boost/asio/buffers_iterator.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read_until.hpp>
#include <boost/asio/streambuf.hpp>
#include <boost/asio/write.hpp>

namespace safetune::http {
namespace {

namespace net = boost::asio;
using tcp = net::ip::tcp;
using Status = HttpResult::Status;

// Accepts one connection on 127.0.0.1:0, reads one request (headers and a Content-Length body),
// keeps it, writes `response` verbatim and closes.
class OneShotServer {
 public:
  explicit OneShotServer(std::string response)
      : acceptor_(ioc_, tcp::endpoint(net::ip::make_address("127.0.0.1"), 0)),
        response_(std::move(response)) {
    thread_ = std::thread([this] { Serve(); });
  }
  ~OneShotServer() { thread_.join(); }
  std::string url() const {
    return "http://127.0.0.1:" + std::to_string(acceptor_.local_endpoint().port());
  }
  const std::string& request() const { return request_; }  // after the call returned

 private:
  void Serve() {
    boost::system::error_code ec;
    tcp::socket s(ioc_);
    acceptor_.accept(s, ec);
    if (ec) return;
    net::streambuf buf;
    const std::size_t n = net::read_until(s, buf, "\r\n\r\n", ec);
    if (ec) return;
    std::string text(net::buffers_begin(buf.data()), net::buffers_end(buf.data()));
    const std::string head = text.substr(0, n);
    std::size_t length = 0;
    if (const std::size_t p = head.find("Content-Length: "); p != std::string::npos) {
      length = std::stoul(head.substr(p + 16));
    }
    while (text.size() < n + length) {
      char chunk[4096];
      const std::size_t got = s.read_some(net::buffer(chunk), ec);
      if (ec) break;
      text.append(chunk, got);
    }
    request_ = text;
    net::write(s, net::buffer(response_), ec);
    s.shutdown(tcp::socket::shutdown_both, ec);
  }

  net::io_context ioc_;
  tcp::acceptor acceptor_;
  std::string response_;
  std::string request_;
  std::thread thread_;
};

HttpClient ClientFor(const std::string& url, HttpClientOptions o = {}) {
  std::string why;
  std::optional<HttpClient> c = HttpClient::Create(url, o, &why);
  if (!c) throw std::runtime_error("HttpClient::Create: " + why);
  return std::move(*c);
}

TEST(HttpUrlTest, AcceptsHostPortAndAPrefix) {
  std::string why;
  std::optional<HttpUrl> u = ParseHttpUrl("http://127.0.0.1:8080", &why);
  ASSERT_TRUE(u) << why;
  EXPECT_EQ(u->host, "127.0.0.1");
  EXPECT_EQ(u->port, "8080");
  EXPECT_EQ(u->prefix, "");
  u = ParseHttpUrl("http://localhost:80/safetune/", &why);
  ASSERT_TRUE(u) << why;
  EXPECT_EQ(u->host, "localhost");
  EXPECT_EQ(u->prefix, "/safetune");
  u = ParseHttpUrl("http://[::1]:9000", &why);
  ASSERT_TRUE(u) << why;
  EXPECT_EQ(u->host, "::1");
  EXPECT_EQ(u->port, "9000");
}

TEST(HttpUrlTest, RefusesEverythingElseSayingWhy) {
  const std::pair<const char*, const char*> cases[] = {
      {"https://127.0.0.1:8443", "https is not supported"},
      {"ftp://127.0.0.1:21", "must start with http://"},
      {"127.0.0.1:8080", "must start with http://"},
      {"", "must start with http://"},
      {"http://127.0.0.1", "a port is required"},
      {"http://:8080", "no host"},
      {"http://127.0.0.1:http", "1..65535"},
      {"http://127.0.0.1:0", "1..65535"},
      {"http://127.0.0.1:70000", "1..65535"},
      {"http://127.0.0.1:8080/v1?x=1", "query"},
      {"http://me@127.0.0.1:8080", "user info"},
      {"http://127.0.0.1 :8080", "control character"},
      {"http://[::1:8080", "IPv6"},
  };
  for (const auto& [url, what] : cases) {
    std::string why;
    EXPECT_FALSE(ParseHttpUrl(url, &why)) << url;
    EXPECT_NE(why.find(what), std::string::npos) << url << ": " << why;
    why.clear();
    EXPECT_FALSE(HttpClient::Create(url, {}, &why)) << url;
    EXPECT_NE(why.find(url), std::string::npos) << "the message names the URL: " << why;
  }
}

TEST(HttpClientTest, RefusesInvalidOptions) {
  HttpClientOptions o;
  o.request_timeout = std::chrono::milliseconds(0);
  std::string why;
  EXPECT_FALSE(HttpClient::Create("http://127.0.0.1:1", o, &why));
  EXPECT_NE(why.find("request_timeout"), std::string::npos) << why;
}

TEST(HttpClientTest, RefusedConnectionIsAStatus) {
  unsigned short port = 0;
  {
    net::io_context ioc;
    tcp::acceptor a(ioc, tcp::endpoint(net::ip::make_address("127.0.0.1"), 0));
    port = a.local_endpoint().port();
  }  // closed: nothing listens there now
  const HttpClient c = ClientFor("http://127.0.0.1:" + std::to_string(port));
  const HttpResult r = c.Call("GET", "/healthz");
  EXPECT_EQ(r.status, Status::kConnectFailed) << r.BriefReport();
  EXPECT_FALSE(r.IsUsable());
  EXPECT_NE(r.message.find("127.0.0.1:" + std::to_string(port)), std::string::npos) << r.message;
  EXPECT_EQ(r.BriefReport().rfind("connect_failed: ", 0), 0u) << r.BriefReport();
}

TEST(HttpClientTest, ServerThatNeverAnswersTimesOut) {
  // Listening, never accepting: the kernel completes the connect from the backlog, and nobody
  // ever reads the request or answers it.
  net::io_context ioc;
  tcp::acceptor silent(ioc, tcp::endpoint(net::ip::make_address("127.0.0.1"), 0));
  HttpClientOptions o;
  o.request_timeout = std::chrono::milliseconds(200);
  const HttpClient c =
      ClientFor("http://127.0.0.1:" + std::to_string(silent.local_endpoint().port()), o);
  const nlohmann::json body = {{"state", {{"tas_fps", 136.7}}}};
  const HttpResult r = c.Call("POST", "/v1/sessions/ses_1/suggestions", &body);
  EXPECT_EQ(r.status, Status::kTimeout) << r.BriefReport();
  EXPECT_NE(r.message.find("200 ms"), std::string::npos) << r.message;
}

TEST(HttpClientTest, BodyThatIsNotJsonIsAStatusWithTheBody) {
  OneShotServer server(
      "HTTP/1.1 200 OK\r\nContent-Type: text/html\r\nContent-Length: 15\r\nConnection: "
      "close\r\n\r\n"
      "<html>hi</html>");
  const HttpClient c = ClientFor(server.url());
  const HttpResult r = c.Call("GET", "/v1/sessions");
  EXPECT_EQ(r.status, Status::kNotJson) << r.BriefReport();
  EXPECT_EQ(r.http_status, 200);
  EXPECT_EQ(r.body, "<html>hi</html>");
  EXPECT_TRUE(r.json.is_null());
  EXPECT_NE(r.message.find("text/html"), std::string::npos) << r.message;
}

TEST(HttpClientTest, SendsTheRequestAndReadsTheServiceErrorShape) {
  const std::string error =
      R"({"error": {"code": "no_safe_setting", "message": "nothing is safe", "request_id": "r1"}})";
  OneShotServer server(
      "HTTP/1.1 409 Conflict\r\nContent-Type: application/json\r\nRetry-After: 3\r\n"
      "Content-Length: " +
      std::to_string(error.size()) + "\r\nConnection: close\r\n\r\n" + error);
  const HttpClient c = ClientFor(server.url() + "/prefix");
  const nlohmann::json body = {{"a", 1}};
  const HttpResult r =
      c.Call("POST", "/v1/x", &body, {{"Authorization", "Bearer st_t"}, {"Idempotency-Key", "k1"}});
  ASSERT_TRUE(r.IsUsable()) << r.BriefReport();
  EXPECT_FALSE(r.IsSuccess());
  EXPECT_EQ(r.http_status, 409);
  EXPECT_EQ(r.ErrorCode(), "no_safe_setting");
  EXPECT_EQ(r.ErrorMessage(), "nothing is safe");
  ASSERT_TRUE(r.retry_after_s.has_value());
  EXPECT_EQ(*r.retry_after_s, 3);
  EXPECT_EQ(r.BriefReport(), "HTTP 409 no_safe_setting: nothing is safe");
  const std::string& req = server.request();
  EXPECT_EQ(req.rfind("POST /prefix/v1/x HTTP/1.1\r\n", 0), 0u) << req;
  EXPECT_NE(req.find("Authorization: Bearer st_t\r\n"), std::string::npos) << req;
  EXPECT_NE(req.find("Idempotency-Key: k1\r\n"), std::string::npos) << req;
  EXPECT_NE(req.find("Content-Type: application/json\r\n"), std::string::npos) << req;
  EXPECT_NE(req.find("\r\n\r\n{\"a\":1}"), std::string::npos) << req;
}

TEST(HttpClientTest, AnswerCutShortIsAProtocolError) {
  OneShotServer server(
      "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{\"a\":");
  const HttpResult r = ClientFor(server.url()).Call("GET", "/v1/sessions");
  EXPECT_EQ(r.status, Status::kProtocolError) << r.BriefReport();
}

TEST(HttpClientTest, GarbageInsteadOfHttpIsAProtocolError) {
  OneShotServer server("SSH-2.0-OpenSSH_9.2\r\n\r\n");
  const HttpResult r = ClientFor(server.url()).Call("GET", "/v1/sessions");
  EXPECT_EQ(r.status, Status::kProtocolError) << r.BriefReport();
}

TEST(HttpClientTest, BodyOverTheLimitIsAProtocolError) {
  OneShotServer server("HTTP/1.1 200 OK\r\nContent-Length: 64\r\n\r\n" + std::string(64, 'x'));
  HttpClientOptions o;
  o.max_body = 16;
  const HttpResult r = ClientFor(server.url(), o).Call("GET", "/v1/sessions");
  EXPECT_EQ(r.status, Status::kProtocolError) << r.BriefReport();
  EXPECT_NE(r.message.find("over 16 bytes"), std::string::npos) << r.message;
}

TEST(HttpClientTest, ChunkedBodyOverTheLimitIsAProtocolError) {
  OneShotServer server("HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n\r\n40\r\n" +
                       std::string(64, 'x') + "\r\n0\r\n\r\n");
  HttpClientOptions o;
  o.max_body = 16;
  const HttpResult r = ClientFor(server.url(), o).Call("GET", "/v1/sessions");
  EXPECT_EQ(r.status, Status::kProtocolError) << r.BriefReport();
  EXPECT_NE(r.message.find("over 16 bytes"), std::string::npos) << r.message;
}

TEST(HttpClientTest, EmptyBodyIsUsableWithNullJson) {
  OneShotServer server("HTTP/1.1 204 No Content\r\n\r\n");
  const HttpResult r = ClientFor(server.url()).Call("DELETE", "/v1/x");
  ASSERT_TRUE(r.IsUsable()) << r.BriefReport();
  EXPECT_TRUE(r.IsSuccess());
  EXPECT_EQ(r.http_status, 204);
  EXPECT_TRUE(r.json.is_null());
  EXPECT_EQ(r.ErrorCode(), "");
}

TEST(HttpClientTest, BadMethodOrTargetIsAStatus) {
  const HttpClient c = ClientFor("http://127.0.0.1:1");
  EXPECT_EQ(c.Call("FETCH", "/x").status, Status::kProtocolError);
  EXPECT_EQ(c.Call("GET", "x").status, Status::kProtocolError);
}

}  // namespace
}  // namespace safetune::http
