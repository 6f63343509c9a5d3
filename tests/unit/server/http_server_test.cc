// The Beast front end over loopback: keep-alive, pipelining order, body limit, 100-continue,
// 503 from a saturated pool, malformed HTTP, graceful stop.
#include "server/http/server.h"

#include <future>
#include <thread>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read_until.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <gtest/gtest.h>

#include "server/log.h"

namespace safetune::http {
namespace {

namespace net = boost::asio;
namespace bhttp = boost::beast::http;
using tcp = net::ip::tcp;

class HttpServerTest : public ::testing::Test {
 protected:
  void Start(WorkerPool::Options pool_options = {.threads = 2, .queue_limit = 16},
             std::size_t max_body = 4096) {
    SetQuietLogging(true);
    std::string why;
    db_ = store::Database::Open({.path = ":memory:"}, &why);
    ASSERT_TRUE(db_) << why;
    api_ = std::make_unique<api::Api>(*db_, registry_, metrics_,
                                      api::ApiOptions{.auth = api::AuthMode::kNone});
    pool_ = std::make_unique<WorkerPool>(pool_options);
    ServerOptions o;
    o.port = 0;
    o.max_body_bytes = max_body;
    o.read_timeout = std::chrono::milliseconds(2000);
    o.access_log = false;
    server_ = std::make_unique<HttpServer>(o, *api_, *pool_, metrics_);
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

  tcp::socket Connect() {
    tcp::socket s(ioc_);
    s.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), server_->port()));
    return s;
  }

  static bhttp::response<bhttp::string_body> Read(tcp::socket& s, boost::beast::flat_buffer& buf) {
    bhttp::response<bhttp::string_body> res;
    bhttp::read(s, buf, res);
    return res;
  }

  static std::string Post(const std::string& target, const std::string& body,
                          const std::string& extra = "") {
    return "POST " + target + " HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n" +
           extra + "Content-Length: " + std::to_string(body.size()) + "\r\n\r\n" + body;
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
  const std::string head = "POST /v1/sessions HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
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

}  // namespace
}  // namespace safetune::http
