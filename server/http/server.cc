#include "server/http/server.h"

#include <array>
#include <csignal>
#include <optional>

#include <boost/asio/dispatch.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/version.hpp>

#include "server/log.h"
#include "server/service/crypto.h"

namespace safetune::http {

namespace beast = boost::beast;
namespace bhttp = boost::beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;

bool ServerOptions::IsValid(std::string* why) const {
  if (address.empty()) {
    *why = "listen address is empty";
    return false;
  }
  if (io_threads < 1 || io_threads > 64) {
    *why = "io-threads must be in [1, 64]";
    return false;
  }
  if (max_body_bytes < 1024 || max_body_bytes > (std::size_t{1} << 30)) {
    *why = "max-body must be in [1024, 1073741824] bytes";
    return false;
  }
  if (read_timeout.count() <= 0 || write_timeout.count() <= 0) {
    *why = "timeouts must be positive";
    return false;
  }
  return true;
}

struct HttpServer::Impl {
  Impl(ServerOptions o, api::Api& a, WorkerPool& p, api::Metrics& m)
      : options(std::move(o)), api(a), pool(p), metrics(m), ioc(options.io_threads),
        acceptor(net::make_strand(ioc)), signals(ioc, SIGINT, SIGTERM), retry_timer(ioc) {}

  void DoAccept();
  void OnAccept(beast::error_code ec, tcp::socket socket);
  void BeginShutdown();

  void Register(const std::shared_ptr<HttpSession>& s);

  ServerOptions options;
  api::Api& api;
  WorkerPool& pool;
  api::Metrics& metrics;
  net::io_context ioc;
  tcp::acceptor acceptor;
  net::signal_set signals;
  net::steady_timer retry_timer;
  std::atomic<bool> stopping{false};
  std::atomic<int> live_sessions{0};
  std::mutex sessions_mu;
  std::list<std::weak_ptr<HttpSession>> sessions;
  std::thread drainer;
};

namespace {

bool IsValidRequestId(const std::string& id) {
  if (id.empty() || id.size() > 64) return false;
  for (char c : id) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.'))
      return false;
  }
  return true;
}

}  // namespace

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(tcp::socket&& socket, HttpServer::Impl& server)
      : stream_(std::move(socket)), server_(server) {
    ++server_.live_sessions;
    beast::error_code ec;
    auto ep = stream_.socket().remote_endpoint(ec);
    if (!ec) {
      peer_address_ = ep.address().to_string();
      peer_ = peer_address_ + ":" + std::to_string(ep.port());
    }
  }
  ~HttpSession() { --server_.live_sessions; }

  void Start() {
    net::dispatch(stream_.get_executor(),
                  beast::bind_front_handler(&HttpSession::DoRead, shared_from_this()));
  }

  // Posted by the server on shutdown: idle connections close now, busy ones after answering.
  void OnShutdown() {
    net::post(stream_.get_executor(), [self = shared_from_this()] {
      self->close_after_response_ = true;
      if (!self->busy_) self->DoClose();
    });
  }

 private:
  void DoRead() {
    if (server_.stopping) {
      DoClose();
      return;
    }
    head_request_ = false;
    parser_.emplace();
    parser_->body_limit(server_.options.max_body_bytes);
    parser_->header_limit(16 * 1024);
    stream_.expires_after(server_.options.read_timeout);
    bhttp::async_read_header(stream_, buffer_, *parser_,
                             beast::bind_front_handler(&HttpSession::OnReadHeader,
                                                       shared_from_this()));
  }

  void OnReadHeader(beast::error_code ec, std::size_t) {
    if (ec) return OnReadError(ec);
    busy_ = true;  // a request has started arriving: shutdown waits for its answer
    const auto& req = parser_->get();
    if (beast::iequals(req[bhttp::field::expect], "100-continue")) {
      auto cont = std::make_shared<bhttp::response<bhttp::empty_body>>(bhttp::status::continue_,
                                                                        req.version());
      stream_.expires_after(server_.options.write_timeout);
      bhttp::async_write(stream_, *cont,
                         [self = shared_from_this(), cont](beast::error_code wec, std::size_t) {
                           if (wec) return self->DoClose();
                           self->ReadBody();
                         });
      return;
    }
    ReadBody();
  }

  void ReadBody() {
    stream_.expires_after(server_.options.read_timeout);
    bhttp::async_read(stream_, buffer_, *parser_,
                      beast::bind_front_handler(&HttpSession::OnRead, shared_from_this()));
  }

  void OnReadError(beast::error_code ec) {
    if (ec == bhttp::error::end_of_stream || ec == net::error::eof ||
        ec == beast::error::timeout || ec == net::error::operation_aborted ||
        ec == net::error::connection_reset) {
      return DoClose();
    }
    if (ec == bhttp::error::body_limit) {
      server_.metrics.RecordRejected("body_too_large");
      api::ApiError e{413, "payload_too_large",
                      "the request body exceeds the limit of " +
                          std::to_string(server_.options.max_body_bytes) + " bytes",
                      "", {}};
      return SendError(e, 11);
    }
    if (ec == bhttp::error::header_limit) {
      server_.metrics.RecordRejected("header_too_large");
      return SendError({431, "headers_too_large", "the request headers exceed 16 KiB", "", {}}, 11);
    }
    // Anything else is a malformed HTTP message: answer 400 and close.
    server_.metrics.RecordRejected("bad_http");
    SendError(api::ApiError::BadRequest("bad_http", std::string("malformed HTTP request: ") +
                                                        ec.message()),
              11);
  }

  void SendError(const api::ApiError& e, unsigned version) {
    busy_ = true;
    close_after_response_ = true;
    linger_ = true;  // the client may still be sending the body we refused
    const std::string rid = service::RandomHex(8);
    api::ApiResponse r = e.ToResponse(rid);
    r.headers.push_back({"X-Request-Id", rid});
    Write(std::move(r), version, false);
  }

  void OnRead(beast::error_code ec, std::size_t) {
    if (ec) return OnReadError(ec);
    bhttp::request<bhttp::string_body> req = parser_->release();
    stream_.expires_never();  // no operation is pending while the handler runs

    api::ApiRequest request;
    request.method = std::string(req.method_string());
    request.target = std::string(req.target());
    for (const auto& field : req) {
      std::string name(field.name_string());
      for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      request.headers[name] = std::string(field.value());
    }
    request.body = std::move(req.body());
    request.peer_address = peer_address_;
    const std::string client_id = request.Header("x-request-id");
    request.request_id = IsValidRequestId(client_id) ? client_id : service::RandomHex(8);
    const unsigned version = req.version();
    const bool keep_alive = req.keep_alive();
    head_request_ = req.method() == bhttp::verb::head;
    started_ = std::chrono::steady_clock::now();

    if (!server_.api.NeedsWorker(request)) {
      api::ApiResponse r = server_.api.Handle(request);
      return Finish(request, std::move(r), version, keep_alive);
    }
    auto shared_request = std::make_shared<api::ApiRequest>(std::move(request));
    auto self = shared_from_this();
    const bool accepted = server_.pool.TrySubmit([self, shared_request, version, keep_alive] {
      api::ApiResponse r = self->server_.api.Handle(*shared_request);
      net::post(self->stream_.get_executor(),
                [self, shared_request, r = std::move(r), version, keep_alive]() mutable {
                  self->Finish(*shared_request, std::move(r), version, keep_alive);
                });
    });
    if (!accepted) {
      server_.metrics.RecordRejected("pool_full");
      api::ApiResponse r = api::ApiError::Unavailable("the server is at capacity; retry shortly", 1)
                               .ToResponse(shared_request->request_id);
      r.headers.push_back({"X-Request-Id", shared_request->request_id});
      Finish(*shared_request, std::move(r), version, keep_alive);
    }
  }

  void Finish(const api::ApiRequest& request, api::ApiResponse r, unsigned version,
              bool keep_alive) {
    if (server_.options.access_log) {
      const double ms = std::chrono::duration<double, std::milli>(
                            std::chrono::steady_clock::now() - started_)
                            .count();
      LogInfo("request", {{"request_id", request.request_id},
                          {"method", request.method},
                          {"path", request.target.substr(0, request.target.find('?'))},
                          {"status", r.status},
                          {"ms", ms},
                          {"peer", peer_}});
    }
    Write(std::move(r), version, keep_alive);
  }

  void Write(api::ApiResponse r, unsigned version, bool keep_alive) {
    auto res = std::make_shared<bhttp::response<bhttp::string_body>>(
        static_cast<bhttp::status>(r.status), version);
    res->set(bhttp::field::server, "safetune/" SAFETUNE_VERSION);
    res->set(bhttp::field::content_type, r.content_type);
    res->set(bhttp::field::cache_control, "no-store");
    for (const auto& [name, value] : r.headers) res->set(name, value);
    res->body() = std::move(r.body);
    res->keep_alive(keep_alive && !close_after_response_ && !server_.stopping);
    res->prepare_payload();
    if (head_request_) res->body().clear();  // HEAD: the headers of the GET, no body
    stream_.expires_after(server_.options.write_timeout);
    bhttp::async_write(stream_, *res,
                       [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
                         self->OnWrite(ec, res->need_eof());
                       });
  }

  void OnWrite(beast::error_code ec, bool close) {
    busy_ = false;
    if (!ec && linger_) return DoLingeringClose();
    if (ec || close || close_after_response_ || server_.stopping) return DoClose();
    DoRead();
  }

  // After refusing a request mid-body (413, 400), closing at once would make the kernel answer
  // the client's remaining bytes with a reset, and the client could lose our response. So: stop
  // sending, read and discard for up to a second or 8 MiB, then close.
  void DoLingeringClose() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    stream_.expires_after(std::chrono::seconds(1));
    DrainSome();
  }

  void DrainSome() {
    stream_.async_read_some(
        net::buffer(drain_buffer_),
        [self = shared_from_this()](beast::error_code ec, std::size_t n) {
          self->drained_ += n;
          if (ec || self->drained_ > (std::size_t{8} << 20)) {
            beast::error_code ignored;
            self->stream_.socket().close(ignored);
            return;
          }
          self->DrainSome();
        });
  }

  void DoClose() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    stream_.socket().close(ec);
  }

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<bhttp::request_parser<bhttp::string_body>> parser_;
  HttpServer::Impl& server_;
  std::string peer_;
  std::string peer_address_;
  bool busy_ = false;
  bool close_after_response_ = false;
  bool head_request_ = false;
  bool linger_ = false;
  std::size_t drained_ = 0;
  std::array<char, 16384> drain_buffer_{};
  std::chrono::steady_clock::time_point started_;
};

void HttpServer::Impl::DoAccept() {
  acceptor.async_accept(net::make_strand(ioc),
                        beast::bind_front_handler(&HttpServer::Impl::OnAccept, this));
}

void HttpServer::Impl::OnAccept(beast::error_code ec, tcp::socket socket) {
  if (stopping || !acceptor.is_open()) return;
  if (ec) {
    if (ec == net::error::no_descriptors || ec == net::error::no_buffer_space ||
        ec.value() == ENFILE) {
      // Out of file descriptors is transient (beast#3010): back off, keep accepting.
      LogWarn("accept: out of descriptors; retrying in 100 ms", {{"error", ec.message()}});
      retry_timer.expires_after(std::chrono::milliseconds(100));
      retry_timer.async_wait([this](beast::error_code) {
        if (!stopping) DoAccept();
      });
      return;
    }
    LogWarn("accept failed", {{"error", ec.message()}});
    return DoAccept();
  }
  auto session = std::make_shared<HttpSession>(std::move(socket), *this);
  Register(session);
  session->Start();
  DoAccept();
}

void HttpServer::Impl::Register(const std::shared_ptr<HttpSession>& s) {
  std::lock_guard<std::mutex> lock(sessions_mu);
  // Drop entries of sessions that have ended, so the list stays as long as the live set.
  sessions.remove_if([](const std::weak_ptr<HttpSession>& w) { return w.expired(); });
  sessions.push_back(s);
}

void HttpServer::Impl::BeginShutdown() {
  if (stopping.exchange(true)) return;
  LogInfo("shutting down: finishing in-flight requests");
  net::post(acceptor.get_executor(), [this] {
    beast::error_code ec;
    acceptor.close(ec);
    retry_timer.cancel();
  });
  {
    std::lock_guard<std::mutex> lock(sessions_mu);
    for (auto& w : sessions) {
      if (auto s = w.lock()) s->OnShutdown();
    }
  }
  drainer = std::thread([this] {
    const auto deadline = std::chrono::steady_clock::now() + options.shutdown_grace;
    while (live_sessions > 0 && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    if (live_sessions > 0) {
      LogWarn("shutdown grace period over; closing remaining connections",
              {{"connections", live_sessions.load()}});
    }
    ioc.stop();
  });
}

HttpServer::HttpServer(ServerOptions options, api::Api& api, WorkerPool& pool,
                       api::Metrics& metrics)
    : impl_(std::make_unique<Impl>(std::move(options), api, pool, metrics)) {}

HttpServer::~HttpServer() {
  if (impl_->drainer.joinable()) impl_->drainer.join();
}

bool HttpServer::Listen(std::string* why) {
  beast::error_code ec;
  const net::ip::address address = net::ip::make_address(impl_->options.address, ec);
  if (ec) {
    *why = "invalid listen address '" + impl_->options.address + "': " + ec.message();
    return false;
  }
  const tcp::endpoint endpoint(address, impl_->options.port);
  const std::string where = impl_->options.address + ":" + std::to_string(impl_->options.port);
  tcp::acceptor& a = impl_->acceptor;
  a.open(endpoint.protocol(), ec);
  if (!ec) a.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) a.bind(endpoint, ec);
  if (!ec) a.listen(net::socket_base::max_listen_connections, ec);
  if (ec) {
    *why = "cannot listen on " + where + ": " + ec.message();
    return false;
  }
  bound_port_ = a.local_endpoint().port();
  return true;
}

void HttpServer::Run() {
  impl_->signals.async_wait([this](beast::error_code ec, int signo) {
    if (ec) return;
    LogInfo("signal received", {{"signal", signo == SIGINT ? "SIGINT" : "SIGTERM"}});
    impl_->BeginShutdown();
  });
  impl_->DoAccept();
  auto guard = net::make_work_guard(impl_->ioc);  // idle servers keep running until stopped
  std::vector<std::thread> threads;
  for (int i = 1; i < impl_->options.io_threads; ++i) {
    threads.emplace_back([this] { impl_->ioc.run(); });
  }
  impl_->ioc.run();
  for (std::thread& t : threads) t.join();
  if (impl_->drainer.joinable()) impl_->drainer.join();
  impl_->pool.Shutdown();
}

void HttpServer::Stop() {
  net::post(impl_->ioc, [this] { impl_->BeginShutdown(); });
}

}  // namespace safetune::http
