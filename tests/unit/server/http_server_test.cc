// The Beast front end over loopback: keep-alive, pipelining order, body limit, 100-continue,
// 503 from a saturated pool, malformed HTTP, graceful stop; the hardening of issue 14
// (ambiguous duplicate headers, Content-Encoding, Host, request ids and nosniff on every
// response, connection caps, a throwing handler, the access log's principal). TLS is covered by
// tests/integration/tls.sh.
#include "server/http/server.h"

#include <chrono>
#include <future>
#include <stdexcept>
#include <thread>

#include <boost/asio/io_context.hpp>
#include <boost/asio/post.hpp>

#include <gtest/gtest.h>
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read_until.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include "server/http/connection_limiter.h"
#include "server/log.h"

namespace safetune::http {
namespace {

namespace net = boost::asio;
namespace bhttp = boost::beast::http;
using tcp = net::ip::tcp;

// Stands in for the Api: "/inline..." runs on the I/O thread, the rest on a worker; "...throw"
// throws an int (not a std::exception), "/std-throw" a std::runtime_error, "/route-throw" throws
// from NeedsWorker; anything else is 200 for principal 7.
class ScriptedHandler : public RequestHandler {
 public:
  bool NeedsWorker(const api::ApiRequest& r) const override {
    if (r.target == "/route-throw") throw 7;
    return r.target.rfind("/inline", 0) != 0;
  }
  api::ApiResponse Handle(const api::ApiRequest& r) override {
    if (r.target == "/std-throw") throw std::runtime_error("boom");
    if (r.target.size() >= 5 && r.target.compare(r.target.size() - 5, 5, "throw") == 0) throw 42;
    api::ApiResponse ok = api::ApiResponse::Json(200, {{"status", "ok"}});
    ok.principal_id = 7;
    ok.headers.push_back({"X-Request-Id", r.request_id});
    return ok;
  }
};

class HttpServerTest : public ::testing::Test {
 protected:
  static ServerOptions TestOptions(std::size_t max_body = 4096) {
    ServerOptions o;
    o.port = 0;
    o.max_body_bytes = max_body;
    o.read_timeout = std::chrono::milliseconds(2000);
    o.access_log = false;
    return o;
  }

  void Start(WorkerPool::Options pool_options = {.threads = 2, .queue_limit = 16},
             std::size_t max_body = 4096) {
    StartWith(TestOptions(max_body), pool_options);
  }

  // With the real Api (auth none) unless `handler` is given.
  void StartWith(ServerOptions o,
                 WorkerPool::Options pool_options = {.threads = 2, .queue_limit = 16},
                 RequestHandler* handler = nullptr) {
    SetQuietLogging(true);
    std::string why;
    db_ = store::Database::Open({.path = ":memory:"}, &why);
    ASSERT_TRUE(db_) << why;
    api_ = std::make_unique<api::Api>(*db_, registry_, metrics_,
                                      api::ApiOptions{.auth = api::AuthMode::kNone});
    pool_ = std::make_unique<WorkerPool>(pool_options);
    server_ = handler != nullptr ? std::make_unique<HttpServer>(o, *handler, *pool_, metrics_)
                                 : std::make_unique<HttpServer>(o, *api_, *pool_, metrics_);
    ASSERT_TRUE(server_->Listen(&why)) << why;
    runner_ = std::thread([this] { server_->Run(); });
  }

  void TearDown() override {
    if (server_) {
      server_->Stop();
      runner_.join();
    }
    SetQuietLogging(false);
  }

  // Waits (bounded) until the worker pool has nothing queued or running. A worker route's
  // answer is posted to its connection before the task returns, so a client can hold the answer
  // while the pool still counts that task: a test that fills the pool right after such an
  // exchange must wait for the slot to come back first.
  void WaitUntilPoolIdle() {
    for (int i = 0; i < 10000 && pool_->in_flight() > 0; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    ASSERT_EQ(pool_->in_flight(), 0u) << "the worker pool did not drain";
  }

  // A connection from `from` (any 127.0.0.0/8 address is loopback on Linux).
  tcp::socket Connect(const std::string& from = "127.0.0.1") {
    tcp::socket s(ioc_);
    s.open(tcp::v4());
    s.bind(tcp::endpoint(net::ip::make_address(from), 0));
    s.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), server_->port()));
    return s;
  }

  // One request on a fresh connection; its response.
  bhttp::response<bhttp::string_body> Exchange(const std::string& raw) {
    tcp::socket s = Connect();
    net::write(s, net::buffer(raw));
    boost::beast::flat_buffer buf;
    return Read(s, buf);
  }

  // True when a request on `s` gets no response because the server closed the connection.
  static bool RequestIsRefused(tcp::socket& s) {
    boost::system::error_code ec;
    net::write(s, net::buffer(std::string("GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")), ec);
    boost::beast::flat_buffer buf;
    bhttp::response<bhttp::string_body> res;
    bhttp::read(s, buf, res, ec);
    return ec == bhttp::error::end_of_stream || ec == net::error::eof ||
           ec == net::error::connection_reset || ec == net::error::broken_pipe;
  }

  static bhttp::response<bhttp::string_body> Read(tcp::socket& s, boost::beast::flat_buffer& buf) {
    bhttp::response<bhttp::string_body> res;
    bhttp::read(s, buf, res);
    return res;
  }

  static std::string Post(const std::string& target, const std::string& body,
                          const std::string& extra = "") {
    return "POST " + target + " HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n" + extra +
           "Content-Length: " + std::to_string(body.size()) + "\r\n\r\n" + body;
  }

  ModelTypeRegistry registry_ = ModelTypeRegistry::BuiltIn();
  api::Metrics metrics_;
  std::unique_ptr<store::Database> db_;
  std::unique_ptr<api::Api> api_;
  std::unique_ptr<WorkerPool> pool_;
  std::unique_ptr<HttpServer> server_;
  std::thread runner_;
  net::io_context ioc_;
};

TEST_F(HttpServerTest, KeepAliveAndPipelinedRequestsAreAnsweredInOrder) {
  Start();
  tcp::socket s = Connect();
  const std::string create = Post("/v1/sessions", R"({"model_type":"admets","subject_id":"a"})");
  const std::string req = create + "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n" + create +
                          "GET /v1/nothing HTTP/1.1\r\nHost: x\r\nX-Request-Id: mine-1\r\n\r\n";
  net::write(s, net::buffer(req));
  boost::beast::flat_buffer buf;
  auto r1 = Read(s, buf);
  auto r2 = Read(s, buf);
  auto r3 = Read(s, buf);
  auto r4 = Read(s, buf);
  EXPECT_EQ(r1.result_int(), 201);
  EXPECT_EQ(r2.result_int(), 200);
  EXPECT_EQ(r2.body(), R"({"status":"ok"})");
  EXPECT_EQ(r3.result_int(), 201);
  EXPECT_NE(r1.body(), r3.body());
  EXPECT_EQ(r4.result_int(), 404);
  EXPECT_EQ(r4[bhttp::field::content_type], "application/json");
  EXPECT_EQ(r4["X-Request-Id"], "mine-1");
  EXPECT_TRUE(r4.keep_alive());
  EXPECT_FALSE(r1["X-Request-Id"].empty());
}

TEST_F(HttpServerTest, OversizedBodyIs413AndTheConnectionCloses) {
  Start({.threads = 1, .queue_limit = 4}, /*max_body=*/2048);
  tcp::socket s = Connect();
  net::write(s, net::buffer(Post("/v1/sessions", std::string(5000, ' '))));
  boost::beast::flat_buffer buf;
  auto r = Read(s, buf);
  EXPECT_EQ(r.result_int(), 413);
  EXPECT_NE(r.body().find("payload_too_large"), std::string::npos);
  EXPECT_FALSE(r.keep_alive());
}

TEST_F(HttpServerTest, OversizedBodyWithoutExpectStillGets413) {
  Start({.threads = 1, .queue_limit = 4}, /*max_body=*/2048);
  for (int attempt = 0; attempt < 5; ++attempt) {
    tcp::socket s = Connect();
    const std::string body(3 << 20, ' ');
    // Send the head, then as much of the body as the server takes before it answers.
    net::write(s, net::buffer(std::string("POST /v1/sessions HTTP/1.1\r\nHost: x\r\n"
                                          "Content-Type: application/json\r\nContent-Length: ") +
                              std::to_string(body.size()) + "\r\n\r\n"));
    boost::system::error_code ec;
    net::write(s, net::buffer(body), ec);  // may fail once the server stops reading
    boost::beast::flat_buffer buf;
    bhttp::response<bhttp::string_body> r;
    bhttp::read(s, buf, r, ec);
    ASSERT_FALSE(ec) << "attempt " << attempt << ": the 413 was lost: " << ec.message();
    EXPECT_EQ(r.result_int(), 413);
  }
}

TEST_F(HttpServerTest, HeadResponsesHaveNoBody) {
  Start();
  tcp::socket s = Connect();
  net::write(s, net::buffer(std::string("HEAD /healthz HTTP/1.1\r\nHost: x\r\n\r\n"
                                        "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")));
  boost::beast::flat_buffer buf;
  bhttp::response_parser<bhttp::empty_body> head;
  head.skip(true);  // a HEAD response: Content-Length describes a body that is not sent
  bhttp::read(s, buf, head);
  EXPECT_EQ(head.get().result_int(), 405);
  auto get = Read(s, buf);
  EXPECT_EQ(get.result_int(), 200) << "the next response follows directly: no stray body bytes";
  EXPECT_EQ(get.body(), R"({"status":"ok"})");
}

TEST_F(HttpServerTest, ExpectContinueIsAnswered) {
  Start();
  tcp::socket s = Connect();
  const std::string body = R"({"model_type":"admets","subject_id":"a"})";
  const std::string head =
      "POST /v1/sessions HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
      "Expect: 100-continue\r\nContent-Length: " +
      std::to_string(body.size()) + "\r\n\r\n";
  net::write(s, net::buffer(head));
  boost::beast::flat_buffer buf;
  bhttp::response_parser<bhttp::empty_body> p;
  bhttp::read_header(s, buf, p);
  EXPECT_EQ(p.get().result(), bhttp::status::continue_);
  net::write(s, net::buffer(body));
  auto r = Read(s, buf);
  EXPECT_EQ(r.result_int(), 201) << r.body();
}

TEST_F(HttpServerTest, SaturatedPoolAnswers503WithRetryAfter) {
  Start({.threads = 1, .queue_limit = 1});
  std::promise<void> release;
  std::shared_future<void> gate = release.get_future().share();
  ASSERT_TRUE(pool_->TrySubmit([gate] { gate.wait(); }));
  tcp::socket s = Connect();
  net::write(s, net::buffer(std::string("GET /v1/sessions HTTP/1.1\r\nHost: x\r\n\r\n")));
  boost::beast::flat_buffer buf;
  auto r = Read(s, buf);
  EXPECT_EQ(r.result_int(), 503);
  EXPECT_EQ(r[bhttp::field::retry_after], "1");
  EXPECT_NE(r.body().find("unavailable"), std::string::npos);
  // Inline routes still answer while the workers are busy.
  net::write(s, net::buffer(std::string("GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")));
  EXPECT_EQ(Read(s, buf).result_int(), 200);
  release.set_value();
}

TEST_F(HttpServerTest, MalformedHttpIs400) {
  Start();
  tcp::socket s = Connect();
  net::write(s, net::buffer(std::string("GARBAGE\r\n\r\n")));
  boost::beast::flat_buffer buf;
  auto r = Read(s, buf);
  EXPECT_EQ(r.result_int(), 400);
  EXPECT_NE(r.body().find("bad_http"), std::string::npos);
}

TEST_F(HttpServerTest, StopLetsAnInFlightRequestFinish) {
  Start({.threads = 1, .queue_limit = 4});
  std::promise<void> release;
  std::shared_future<void> gate = release.get_future().share();
  ASSERT_TRUE(pool_->TrySubmit([gate] { gate.wait(); }));  // the worker is busy
  tcp::socket s = Connect();
  net::write(s, net::buffer(Post("/v1/sessions", R"({"model_type":"admets","subject_id":"a"})")));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));  // request queued behind the gate
  server_->Stop();
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  release.set_value();
  boost::beast::flat_buffer buf;
  auto r = Read(s, buf);
  EXPECT_EQ(r.result_int(), 201) << "the accepted request completes during shutdown";
  EXPECT_FALSE(r.keep_alive()) << "and the connection is closed after it";
  runner_.join();
  server_.reset();
  // The session really was stored.
  store::Database::Lease c = db_->Acquire();
  store::Statement st = c->Prepare("SELECT count(*) FROM sessions");
  st.Step();
  EXPECT_EQ(st.Int(0), 1);
}

TEST_F(HttpServerTest, ListenFailsClearlyWhenThePortIsTaken) {
  Start();
  ServerOptions o;
  o.port = server_->port();
  WorkerPool pool({.threads = 1, .queue_limit = 1});
  HttpServer second(o, *api_, pool, metrics_);
  std::string why;
  EXPECT_FALSE(second.Listen(&why));
  EXPECT_NE(why.find("cannot listen on 127.0.0.1:" + std::to_string(server_->port())),
            std::string::npos)
      << why;
}

TEST_F(HttpServerTest, AmbiguousDuplicateHeadersAre400DuplicateHeader) {
  Start();
  const std::string body = R"({"model_type":"admets","subject_id":"a"})";
  for (const std::string header : {"Authorization: Bearer st_a", "Content-Type: application/json",
                                   "Host: y", "Idempotency-Key: k-1", "X-Request-Id: rid-1"}) {
    const std::string name = header.substr(0, header.find(':'));
    // Once is fine ...
    auto once = Exchange(Post("/v1/sessions", body,
                              name == "Content-Type" || name == "Host" ? "" : header + "\r\n"));
    EXPECT_EQ(once.result_int(), 201) << name << ": " << once.body();
    // ... twice (the test's Post already sends Host and Content-Type once) is refused.
    const std::string twice = name == "Content-Type" || name == "Host"
                                  ? header + "\r\n"
                                  : header + "\r\n" + header + "\r\n";
    auto r = Exchange(Post("/v1/sessions", body, twice));
    EXPECT_EQ(r.result_int(), 400) << name;
    EXPECT_NE(r.body().find(R"("code":"duplicate_header")"), std::string::npos) << r.body();
    EXPECT_NE(r.body().find(R"("field":")" + name + R"(")"), std::string::npos) << r.body();
    EXPECT_FALSE(r["X-Request-Id"].empty());
    EXPECT_NE(r["X-Request-Id"], "rid-1") << "an ambiguous request id is not echoed";
  }
  // Repeats of a list header are not ambiguous and reach the handler.
  auto r = Exchange("GET /healthz HTTP/1.1\r\nHost: x\r\nAccept: a/b\r\nAccept: */*\r\n\r\n");
  EXPECT_EQ(r.result_int(), 200);
  store::Database::Lease c = db_->Acquire();
  store::Statement st = c->Prepare("SELECT count(*) FROM sessions");
  st.Step();
  EXPECT_EQ(st.Int(0), 5) << "only the five requests with single headers created a session";
}

TEST_F(HttpServerTest, ContentEncodingOtherThanIdentityIs415) {
  Start();
  const std::string body = R"({"model_type":"admets","subject_id":"a"})";
  for (const std::string encoding : {"gzip", "br", "identity, gzip", "x-unknown"}) {
    auto r = Exchange(Post("/v1/sessions", body, "Content-Encoding: " + encoding + "\r\n"));
    EXPECT_EQ(r.result_int(), 415) << encoding;
    EXPECT_NE(r.body().find(R"("code":"unsupported_encoding")"), std::string::npos) << r.body();
  }
  EXPECT_EQ(Exchange(Post("/v1/sessions", body, "Content-Encoding: identity\r\n")).result_int(),
            201);
  EXPECT_EQ(Exchange(Post("/v1/sessions", body, "Content-Encoding: Identity \r\n")).result_int(),
            201);
}

TEST_F(HttpServerTest, Http11WithoutHostIs400AndHttp10IsServed) {
  Start();
  auto r = Exchange("GET /healthz HTTP/1.1\r\n\r\n");
  EXPECT_EQ(r.result_int(), 400);
  EXPECT_NE(r.body().find(R"("code":"missing_host")"), std::string::npos) << r.body();
  EXPECT_EQ(Exchange("GET /healthz HTTP/1.0\r\n\r\n").result_int(), 200);
  EXPECT_EQ(Exchange("GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").result_int(), 200);
}

TEST_F(HttpServerTest, TheClientsRequestIdIsEchoedOnErrorsTheHttpLayerSends) {
  Start({.threads = 1, .queue_limit = 4}, /*max_body=*/2048);
  // 413 decided on Content-Length, with the id before and after that header.
  for (const bool id_first : {true, false}) {
    const std::string id = "X-Request-Id: big-body-1\r\n";
    const std::string head = std::string("POST /v1/sessions HTTP/1.1\r\nHost: x\r\n") +
                             (id_first ? id : "") + "Content-Length: 5000\r\n" +
                             (id_first ? "" : id) + "Content-Type: application/json\r\n\r\n";
    auto r = Exchange(head);
    EXPECT_EQ(r.result_int(), 413);
    EXPECT_EQ(r["X-Request-Id"], "big-body-1") << (id_first ? "id first" : "id last");
  }
  // 431: the head is never parsed.
  auto r = Exchange("GET /healthz HTTP/1.1\r\nHost: x\r\nX-Request-Id: big-head-1\r\nX-Pad: " +
                    std::string(20000, 'a') + "\r\n\r\n");
  EXPECT_EQ(r.result_int(), 431);
  EXPECT_EQ(r["X-Request-Id"], "big-head-1");
  EXPECT_NE(r.body().find(R"("request_id":"big-head-1")"), std::string::npos) << r.body();
  // 400 bad_http (conflicting Content-Length), 400 missing_host, 415.
  r = Exchange(
      "POST /v1/sessions HTTP/1.1\r\nHost: x\r\nX-Request-Id: bad-1\r\n"
      "Content-Length: 1\r\nContent-Length: 2\r\n\r\nab");
  EXPECT_EQ(r.result_int(), 400);
  EXPECT_EQ(r["X-Request-Id"], "bad-1");
  r = Exchange("GET /healthz HTTP/1.1\r\nX-Request-Id: no-host-1\r\n\r\n");
  EXPECT_EQ(r.result_int(), 400);
  EXPECT_EQ(r["X-Request-Id"], "no-host-1");
  r = Exchange(Post("/v1/sessions", "{}", "Content-Encoding: gzip\r\nX-Request-Id: gz-1\r\n"));
  EXPECT_EQ(r.result_int(), 415);
  EXPECT_EQ(r["X-Request-Id"], "gz-1");
  // An invalid id is replaced, never echoed.
  r = Exchange("GET /healthz HTTP/1.1\r\nHost: x\r\nX-Request-Id: <script>\r\nX-Pad: " +
               std::string(20000, 'a') + "\r\n\r\n");
  EXPECT_EQ(r.result_int(), 431);
  EXPECT_EQ(r["X-Request-Id"].size(), 16u) << r["X-Request-Id"];
}

TEST_F(HttpServerTest, EveryResponseCarriesNosniff) {
  Start({.threads = 1, .queue_limit = 1}, /*max_body=*/2048);
  std::vector<bhttp::response<bhttp::string_body>> responses;
  responses.push_back(Exchange("GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n"));     // 200
  responses.push_back(Exchange("GET /v1/nothing HTTP/1.1\r\nHost: x\r\n\r\n"));  // 404
  responses.push_back(Exchange(Post("/v1/sessions", "not json")));               // 400
  responses.push_back(Exchange(Post("/v1/sessions", std::string(3000, ' '))));   // 413
  responses.push_back(Exchange("GARBAGE\r\n\r\n"));                              // bad_http
  std::promise<void> release;
  std::shared_future<void> gate = release.get_future().share();
  ASSERT_NO_FATAL_FAILURE(WaitUntilPoolIdle());  // the 404's and 400's tasks may still count
  ASSERT_TRUE(pool_->TrySubmit([gate] { gate.wait(); }));
  responses.push_back(Exchange("GET /v1/sessions HTTP/1.1\r\nHost: x\r\n\r\n"));  // 503
  release.set_value();
  const std::vector<int> statuses = {200, 404, 400, 413, 400, 503};
  ASSERT_EQ(responses.size(), statuses.size());
  for (std::size_t i = 0; i < responses.size(); ++i) {
    EXPECT_EQ(responses[i].result_int(), statuses[i]);
    EXPECT_EQ(responses[i]["X-Content-Type-Options"], "nosniff") << statuses[i];
    EXPECT_FALSE(responses[i]["X-Request-Id"].empty()) << statuses[i];
  }
}

TEST_F(HttpServerTest, AThrowingHandlerIs500OnEitherThreadAndTheConnectionLivesOn) {
  ScriptedHandler handler;
  StartWith(TestOptions(), {.threads = 1, .queue_limit = 4}, &handler);
  tcp::socket s = Connect();
  boost::beast::flat_buffer buf;
  for (const std::string target :
       {"/inline-throw", "/worker-throw", "/std-throw", "/route-throw"}) {
    net::write(s,
               net::buffer("GET " + target + " HTTP/1.1\r\nHost: x\r\nX-Request-Id: t-1\r\n\r\n"));
    auto r = Read(s, buf);
    EXPECT_EQ(r.result_int(), 500) << target;
    EXPECT_NE(r.body().find(R"("code":"internal")"), std::string::npos) << r.body();
    EXPECT_EQ(r["X-Request-Id"], "t-1") << target;
    EXPECT_TRUE(r.keep_alive()) << target;
  }
  net::write(s, net::buffer(std::string("GET /inline-ok HTTP/1.1\r\nHost: x\r\n\r\n"
                                        "GET /worker-ok HTTP/1.1\r\nHost: x\r\n\r\n")));
  EXPECT_EQ(Read(s, buf).result_int(), 200);
  EXPECT_EQ(Read(s, buf).result_int(), 200);
}

TEST(RunIoContextTest, AnExceptionEscapingAHandlerDoesNotEndTheLoop) {
  SetQuietLogging(true);
  net::io_context ioc;
  int ran = 0;
  net::post(ioc, [] { throw 42; });
  net::post(ioc, [] { throw std::logic_error("a bug"); });
  net::post(ioc, [&] {
    ++ran;
    ioc.stop();
  });
  RunIoContext(ioc);  // returns once stopped
  EXPECT_EQ(ran, 1);
  SetQuietLogging(false);
}

TEST_F(HttpServerTest, TheAccessLogNamesThePrincipal) {
  ScriptedHandler handler;
  ServerOptions o = TestOptions();
  o.access_log = true;
  StartWith(o, {.threads = 1, .queue_limit = 4}, &handler);
  SetQuietLogging(false);
  testing::internal::CaptureStderr();
  tcp::socket s = Connect();
  boost::beast::flat_buffer buf;
  net::write(s, net::buffer(std::string(
                    "GET /worker-ok HTTP/1.1\r\nHost: x\r\nX-Request-Id: who-1\r\n\r\n")));
  EXPECT_EQ(Read(s, buf).result_int(), 200);
  net::write(
      s, net::buffer(std::string("GET /x HTTP/1.1\r\nX-Request-Id: who-2\r\n\r\n")));  // no Host
  EXPECT_EQ(Read(s, buf).result_int(), 400);
  const std::string log = testing::internal::GetCapturedStderr();
  SetQuietLogging(true);
  const auto line_of = [&](const std::string& rid) {
    const auto at = log.find(R"("request_id":")" + rid + "\"");
    if (at == std::string::npos) return std::string();
    const auto begin = log.rfind('\n', at);
    return log.substr(begin == std::string::npos ? 0 : begin + 1,
                      log.find('\n', at) - (begin == std::string::npos ? 0 : begin + 1));
  };
  EXPECT_NE(line_of("who-1").find(R"("principal":7)"), std::string::npos) << log;
  EXPECT_NE(line_of("who-2").find(R"("principal":null)"), std::string::npos) << log;
  EXPECT_NE(line_of("who-2").find(R"("status":400)"), std::string::npos) << log;
}

TEST(ConnectionLimiterTest, CapsPerAddressAndInTotalAndFreesOnRelease) {
  ConnectionLimiter limiter({.max_total = 3, .max_per_address = 2});
  ConnectionLimiter::Admission a1 = limiter.TryAdmit("10.0.0.1");
  ConnectionLimiter::Admission a2 = limiter.TryAdmit("10.0.0.1");
  EXPECT_EQ(limiter.TryAdmit("10.0.0.1").verdict, ConnectionLimiter::Verdict::kOverPerAddress);
  ConnectionLimiter::Admission b1 = limiter.TryAdmit("10.0.0.2");
  EXPECT_EQ(b1.verdict, ConnectionLimiter::Verdict::kAdmitted);
  EXPECT_TRUE(b1.slot.held());
  EXPECT_EQ(limiter.TryAdmit("10.0.0.3").verdict, ConnectionLimiter::Verdict::kOverTotal);
  EXPECT_EQ(limiter.open(), 3u);
  { ConnectionLimiter::Slot gone = std::move(a1.slot); }
  EXPECT_EQ(limiter.open(), 2u);
  EXPECT_EQ(limiter.TryAdmit("10.0.0.3").verdict, ConnectionLimiter::Verdict::kAdmitted);
  EXPECT_EQ(limiter.open(), 2u) << "a refused or dropped admission holds nothing";
  b1 = {};
  a2 = {};
  EXPECT_EQ(limiter.open(), 0u);
  EXPECT_EQ(limiter.addresses(), 0u) << "the per-address map shrinks with the live set";
}

TEST_F(HttpServerTest, OneClientOverItsCapDoesNotLockOutAnother) {
  ServerOptions o = TestOptions();
  o.max_connections = 16;
  o.max_connections_per_client = 2;
  StartWith(o);
  tcp::socket a = Connect("127.0.0.1");
  tcp::socket b = Connect("127.0.0.1");
  tcp::socket over = Connect("127.0.0.1");
  EXPECT_TRUE(RequestIsRefused(over)) << "the third connection from 127.0.0.1 is closed at once";
  tcp::socket other = Connect("127.0.0.2");
  net::write(other, net::buffer(std::string("GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")));
  boost::beast::flat_buffer buf;
  EXPECT_EQ(Read(other, buf).result_int(), 200);
  // The held ones are served too.
  net::write(a, net::buffer(std::string("GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")));
  boost::beast::flat_buffer buf_a;
  EXPECT_EQ(Read(a, buf_a).result_int(), 200);
}

}  // namespace
}  // namespace safetune::http
