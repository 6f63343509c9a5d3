#include "server/http/server.h"

#include <array>
#include <cctype>
#include <csignal>
#include <cstdint>
#include <exception>
#include <optional>
#include <string_view>
#include <type_traits>

#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/ssl.h>
#include <openssl/x509.h>
#include <boost/asio/dispatch.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/version.hpp>

#include "server/http/connection_limiter.h"
#include "server/log.h"
#include "server/service/crypto.h"

namespace safetune::http {

namespace beast = boost::beast;
namespace bhttp = boost::beast::http;
namespace net = boost::asio;
namespace ssl = boost::asio::ssl;
using tcp = net::ip::tcp;

using PlainStream = beast::tcp_stream;
using TlsStream = beast::ssl_stream<beast::tcp_stream>;
using TlsContextPtr = std::shared_ptr<ssl::context>;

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
  if (read_timeout.count() <= 0 || write_timeout.count() <= 0 ||
      tls_handshake_timeout.count() <= 0) {
    *why = "timeouts must be positive";
    return false;
  }
  if (tls_cert_file.empty() != tls_key_file.empty()) {
    *why = "--tls-cert and --tls-key go together";
    return false;
  }
  return ConnectionLimiter::Options{max_connections, max_connections_per_client}.IsValid(why);
}

namespace {

// What a `catch (...)` caught, for the log.
std::string CurrentExceptionMessage() {
  try {
    throw;
  } catch (const std::exception& e) {
    return e.what();
  } catch (...) {
    return "an exception not derived from std::exception";
  }
}

// At most one log line per period for an event that a client can repeat at will (refused
// connections, failed handshakes), with the number of occurrences not logged since the last.
class LogThrottle {
 public:
  explicit LogThrottle(std::chrono::seconds period) : period_(period) {}
  bool Allow(std::uint64_t* suppressed) {
    std::lock_guard<std::mutex> lock(mu_);
    const auto now = std::chrono::steady_clock::now();
    if (logged_once_ && now - last_ < period_) {
      ++suppressed_;
      return false;
    }
    logged_once_ = true;
    last_ = now;
    *suppressed = suppressed_;
    suppressed_ = 0;
    return true;
  }

 private:
  const std::chrono::steady_clock::duration period_;
  std::mutex mu_;
  bool logged_once_ = false;
  std::chrono::steady_clock::time_point last_;
  std::uint64_t suppressed_ = 0;
};

// --- TLS -------------------------------------------------------------------------------------

// TLS 1.2 suites: ECDHE key exchange with AEAD ciphers only (Mozilla's "intermediate" list minus
// DHE). TLS 1.3 keeps OpenSSL's default suites, which are all AEAD.
constexpr const char* kTls12Ciphers =
    "ECDHE-ECDSA-AES128-GCM-SHA256:ECDHE-RSA-AES128-GCM-SHA256:"
    "ECDHE-ECDSA-AES256-GCM-SHA384:ECDHE-RSA-AES256-GCM-SHA384:"
    "ECDHE-ECDSA-CHACHA20-POLY1305:ECDHE-RSA-CHACHA20-POLY1305";

struct TlsCertificateInfo {
  std::string sha256_fingerprint;  // "AB:CD:...", as `openssl x509 -fingerprint -sha256` prints
  std::string subject;
  std::string not_after;
  bool expired = false;
  nlohmann::json ToLogFields() const {
    return {{"sha256_fingerprint", sha256_fingerprint},
            {"subject", subject},
            {"not_after", not_after},
            {"expired", expired}};
  }
};

std::string Asn1TimeText(const ASN1_TIME* t) {
  BIO* bio = BIO_new(BIO_s_mem());
  if (bio == nullptr) return "";
  std::string out;
  if (ASN1_TIME_print(bio, t) == 1) {
    char* data = nullptr;
    const long n = BIO_get_mem_data(bio, &data);
    if (n > 0) out.assign(data, static_cast<std::size_t>(n));
  }
  BIO_free(bio);
  return out;
}

TlsCertificateInfo DescribeCertificate(X509* cert) {
  TlsCertificateInfo info;
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  if (X509_digest(cert, EVP_sha256(), md, &n) == 1) {
    static constexpr char kHex[] = "0123456789ABCDEF";
    for (unsigned int i = 0; i < n; ++i) {
      if (i > 0) info.sha256_fingerprint += ':';
      info.sha256_fingerprint += kHex[md[i] >> 4];
      info.sha256_fingerprint += kHex[md[i] & 0xF];
    }
  }
  std::array<char, 512> subject{};
  X509_NAME_oneline(X509_get_subject_name(cert), subject.data(), static_cast<int>(subject.size()));
  info.subject = subject.data();
  info.not_after = Asn1TimeText(X509_get0_notAfter(cert));
  info.expired = X509_cmp_current_time(X509_get0_notAfter(cert)) < 0;
  return info;
}

// A server context with the certificate chain and key read from PEM files, or null with *why.
TlsContextPtr MakeTlsContext(const std::string& cert_file, const std::string& key_file,
                             TlsCertificateInfo* info, std::string* why) {
  auto ctx = std::make_shared<ssl::context>(ssl::context::tls_server);
  SSL_CTX* native = ctx->native_handle();
  // No SSLv2/3, TLS 1.0/1.1; no compression (CRIME); no renegotiation; the server's order of
  // suites wins; a fresh ECDHE key per handshake.
  ctx->set_options(ssl::context::default_workarounds | ssl::context::no_sslv2 |
                   ssl::context::no_sslv3 | ssl::context::no_tlsv1 | ssl::context::no_tlsv1_1 |
                   ssl::context::no_compression | ssl::context::single_dh_use);
  SSL_CTX_set_options(native, SSL_OP_NO_RENEGOTIATION | SSL_OP_CIPHER_SERVER_PREFERENCE);
  SSL_CTX_set_min_proto_version(native, TLS1_2_VERSION);
  if (SSL_CTX_set_cipher_list(native, kTls12Ciphers) != 1) {
    ERR_clear_error();
    *why = "the TLS 1.2 cipher list is not supported by this OpenSSL";
    return nullptr;
  }
  beast::error_code ec;
  ctx->use_certificate_chain_file(cert_file, ec);
  if (ec) {
    ERR_clear_error();
    *why = "cannot read the TLS certificate '" + cert_file + "': " + ec.message();
    return nullptr;
  }
  ctx->use_private_key_file(key_file, ssl::context::pem, ec);
  if (ec) {
    ERR_clear_error();
    *why = "cannot read the TLS key '" + key_file + "': " + ec.message();
    return nullptr;
  }
  if (SSL_CTX_check_private_key(native) != 1) {
    ERR_clear_error();
    *why = "the TLS key '" + key_file + "' does not match the certificate '" + cert_file + "'";
    return nullptr;
  }
  X509* cert = SSL_CTX_get0_certificate(native);
  if (cert == nullptr) {
    *why = "no certificate in '" + cert_file + "'";
    return nullptr;
  }
  *info = DescribeCertificate(cert);
  return ctx;
}

// --- requests ----------------------------------------------------------------------------------

bool IsValidRequestId(const std::string& id) {
  if (id.empty() || id.size() > 64) return false;
  for (char c : id) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.'))
      return false;
  }
  return true;
}

// Headers whose repetition is ambiguous (which one counts?): 400 duplicate_header.
// Content-Length is Beast's (differing repeats are bad_http).
constexpr std::array<std::string_view, 5> kSingletonHeaders = {
    "Authorization", "Content-Type", "Host", "Idempotency-Key", "X-Request-Id"};

std::string_view TrimOws(std::string_view v) {
  while (!v.empty() && (v.front() == ' ' || v.front() == '\t')) v.remove_prefix(1);
  while (!v.empty() && (v.back() == ' ' || v.back() == '\t')) v.remove_suffix(1);
  return v;
}

// The request head's problems that the HTTP layer answers itself, before the body is read.
std::optional<api::ApiError> CheckRequestHead(const bhttp::request<bhttp::string_body>& req) {
  for (std::string_view name : kSingletonHeaders) {
    if (req.count(beast::string_view(name.data(), name.size())) > 1) {
      return api::ApiError::BadRequest(
          "duplicate_header", "the " + std::string(name) + " header appears more than once",
          std::string(name));
    }
  }
  if (req.version() >= 11 && req.count(bhttp::field::host) == 0) {
    return api::ApiError::BadRequest("missing_host", "HTTP/1.1 requests must carry a Host header",
                                     "Host");
  }
  const auto [first, last] = req.equal_range(bhttp::field::content_encoding);
  for (auto it = first; it != last; ++it) {
    const beast::string_view raw = it->value();
    const std::string_view v = TrimOws(std::string_view(raw.data(), raw.size()));
    if (!v.empty() && !beast::iequals(beast::string_view(v.data(), v.size()), "identity")) {
      return api::ApiError{415,
                           "unsupported_encoding",
                           "request bodies must not be compressed (Content-Encoding: identity)",
                           "Content-Encoding",
                           {}};
    }
  }
  return std::nullopt;
}

// The value of header `lower_name` in the raw head bytes (for a head too large or too broken to
// parse), or empty when it is absent or repeated.
std::string FindRawHeader(std::string_view head, std::string_view lower_name) {
  const std::size_t end = head.find("\r\n\r\n");
  if (end != std::string_view::npos) head = head.substr(0, end);
  std::string found;
  int seen = 0;
  std::size_t pos = head.find('\n');  // skip the request line
  while (pos != std::string_view::npos) {
    const std::size_t start = pos + 1;
    pos = head.find('\n', start);
    std::string_view line =
        head.substr(start, pos == std::string_view::npos ? std::string_view::npos : pos - start);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.size() <= lower_name.size() || line[lower_name.size()] != ':') continue;
    if (!beast::iequals(beast::string_view(line.data(), lower_name.size()),
                        beast::string_view(lower_name.data(), lower_name.size()))) {
      continue;
    }
    found = std::string(TrimOws(line.substr(lower_name.size() + 1)));
    ++seen;
  }
  return seen == 1 ? found : std::string();
}

api::ApiResponse InternalError(const std::string& request_id) {
  api::ApiResponse r =
      api::ApiError{500, "internal", "internal error (see the server log)", "", {}}.ToResponse(
          request_id);
  r.headers.push_back({"X-Request-Id", request_id});
  return r;
}

// Handle(), with anything it throws turned into a 500 and an error log line.
api::ApiResponse HandleOrInternalError(RequestHandler& handler, const api::ApiRequest& request) {
  try {
    return handler.Handle(request);
  } catch (...) {
    LogError("a request handler threw; answering 500",
             {{"request_id", request.request_id}, {"error", CurrentExceptionMessage()}});
  }
  return InternalError(request.request_id);
}

class ApiRequestHandler final : public RequestHandler {
 public:
  explicit ApiRequestHandler(api::Api& api) : api_(api) {}
  bool NeedsWorker(const api::ApiRequest& request) const override {
    return api_.NeedsWorker(request);
  }
  api::ApiResponse Handle(const api::ApiRequest& request) override { return api_.Handle(request); }

 private:
  api::Api& api_;
};

// A v4 client on a dual-stack socket counts as its v4 address.
std::string ClientAddress(const net::ip::address& a) {
  if (a.is_v6() && a.to_v6().is_v4_mapped()) {
    return net::ip::make_address_v4(net::ip::v4_mapped, a.to_v6()).to_string();
  }
  return a.to_string();
}

}  // namespace

// What the server keeps of each live connection, whatever its stream.
class SessionBase {
 public:
  virtual ~SessionBase() = default;
  // Posted by the server on shutdown: idle connections close now, busy ones after answering.
  virtual void OnShutdown() = 0;
};

struct HttpServer::Impl {
  Impl(ServerOptions o, RequestHandler& h, std::unique_ptr<RequestHandler> owned, WorkerPool& p,
       api::Metrics& m)
      : options(std::move(o)),
        owned_handler(std::move(owned)),
        handler(h),
        pool(p),
        metrics(m),
        limiter({options.max_connections, options.max_connections_per_client}),
        ioc(options.io_threads),
        acceptor(net::make_strand(ioc)),
        signals(ioc, SIGINT, SIGTERM),
        reload_signals(ioc, SIGHUP),
        retry_timer(ioc) {}

  void DoAccept();
  void OnAccept(beast::error_code ec, tcp::socket socket);
  void Refuse(tcp::socket& socket, const std::string& address, ConnectionLimiter::Verdict why);
  void NoteHandshakeFailure(const std::string& peer, const beast::error_code& ec);
  void BeginShutdown();
  void WaitForReloadSignal();
  bool ReloadTls(std::string* why);
  TlsContextPtr CurrentTlsContext();

  void Register(const std::shared_ptr<SessionBase>& s);

  ServerOptions options;
  std::unique_ptr<RequestHandler> owned_handler;
  RequestHandler& handler;
  WorkerPool& pool;
  api::Metrics& metrics;
  // Everything a session touches, also from its destructor, is declared before `ioc`: sessions
  // still pending when the server is destroyed die with the io_context, after what follows it.
  ConnectionLimiter limiter;
  std::atomic<bool> stopping{false};
  std::atomic<int> live_sessions{0};
  std::mutex sessions_mu;
  std::list<std::weak_ptr<SessionBase>> sessions;
  std::mutex tls_mu;
  TlsContextPtr tls_context;  // null: plain HTTP; replaced whole by ReloadTls()
  LogThrottle total_cap_log{std::chrono::seconds(10)};
  LogThrottle client_cap_log{std::chrono::seconds(10)};
  LogThrottle handshake_log{std::chrono::seconds(10)};
  net::io_context ioc;
  tcp::acceptor acceptor;
  net::signal_set signals;
  net::signal_set reload_signals;
  net::steady_timer retry_timer;
  std::thread drainer;
};

// One connection, over a plain TCP stream or a TLS stream: the same reads, writes, limits and
// shutdown, with the TLS handshake first and a close_notify last when Stream is TLS.
template <class Stream>
class HttpSession : public SessionBase, public std::enable_shared_from_this<HttpSession<Stream>> {
  static constexpr bool kTls = std::is_same_v<Stream, TlsStream>;

 public:
  HttpSession(tcp::socket&& socket, const tcp::endpoint& peer, HttpServer::Impl& server,
              ConnectionLimiter::Slot slot) requires(!kTls)
      : stream_(std::move(socket)), server_(server), slot_(std::move(slot)) {
    Init(peer);
  }
  HttpSession(tcp::socket&& socket, const tcp::endpoint& peer, TlsContextPtr tls_context,
              HttpServer::Impl& server, ConnectionLimiter::Slot slot) requires(kTls)
      : tls_context_(std::move(tls_context)),
        stream_(std::move(socket), *tls_context_),
        server_(server),
        slot_(std::move(slot)) {
    Init(peer);
  }
  ~HttpSession() override { --server_.live_sessions; }

  void Start() {
    net::dispatch(stream_.get_executor(), [self = this->shared_from_this()] {
      if constexpr (kTls) {
        self->DoHandshake();
      } else {
        self->DoRead();
      }
    });
  }

  void OnShutdown() override {
    net::post(stream_.get_executor(), [self = this->shared_from_this()] {
      self->close_after_response_ = true;
      // An idle connection has exactly one operation pending (handshake, read or drain):
      // cancelling it ends the connection through that operation's error path.
      if (!self->busy_) {
        beast::error_code ec;
        self->Tcp().socket().cancel(ec);
      }
    });
  }

 private:
  void Init(const tcp::endpoint& peer) {
    ++server_.live_sessions;
    peer_address_ = ClientAddress(peer.address());
    peer_ = peer_address_ + ":" + std::to_string(peer.port());
  }

  beast::tcp_stream& Tcp() { return beast::get_lowest_layer(stream_); }

  void DoHandshake() {
    if (server_.stopping) return DoClose();
    Tcp().expires_after(server_.options.tls_handshake_timeout);
    stream_.async_handshake(
        ssl::stream_base::server,
        beast::bind_front_handler(&HttpSession::OnHandshake, this->shared_from_this()));
  }

  void OnHandshake(beast::error_code ec) {
    if (ec) {
      server_.NoteHandshakeFailure(peer_, ec);
      return CloseTcp();
    }
    tls_up_ = true;
    DoRead();
  }

  void DoRead() {
    if (server_.stopping) {
      DoClose();
      return;
    }
    head_request_ = false;
    parser_.emplace();
    parser_->body_limit(server_.options.max_body_bytes);
    parser_->header_limit(16 * 1024);
    Tcp().expires_after(server_.options.read_timeout);
    bhttp::async_read_header(
        stream_, buffer_, *parser_,
        beast::bind_front_handler(&HttpSession::OnReadHeader, this->shared_from_this()));
  }

  void OnReadHeader(beast::error_code ec, std::size_t) {
    if (ec) return OnReadError(ec);
    busy_ = true;  // a request has started arriving: shutdown waits for its answer
    const auto& req = parser_->get();
    if (std::optional<api::ApiError> e = CheckRequestHead(req)) {
      server_.metrics.RecordRejected(e->code);
      return SendError(*e, req.version());
    }
    if (beast::iequals(req[bhttp::field::expect], "100-continue")) {
      // An interim response: no headers (nosniff and the rest come with the final one).
      auto cont = std::make_shared<bhttp::response<bhttp::empty_body>>(bhttp::status::continue_,
                                                                       req.version());
      Tcp().expires_after(server_.options.write_timeout);
      bhttp::async_write(
          stream_, *cont,
          [self = this->shared_from_this(), cont](beast::error_code wec, std::size_t) {
            if (wec) return self->DoClose();
            self->ReadBody();
          });
      return;
    }
    ReadBody();
  }

  void ReadBody() {
    Tcp().expires_after(server_.options.read_timeout);
    bhttp::async_read(stream_, buffer_, *parser_,
                      beast::bind_front_handler(&HttpSession::OnRead, this->shared_from_this()));
  }

  static bool IsDisconnect(const beast::error_code& ec) {
    return ec == bhttp::error::end_of_stream || ec == net::error::eof ||
           ec == beast::error::timeout || ec == net::error::operation_aborted ||
           ec == net::error::connection_reset || ec == net::error::bad_descriptor ||
           // TLS: the peer closed without close_notify, or sent something that is not TLS.
           ec == ssl::error::stream_truncated || ec.category() == net::error::get_ssl_category();
  }

  void OnReadError(beast::error_code ec) {
    if (IsDisconnect(ec)) return DoClose();
    if (ec == bhttp::error::body_limit) {
      server_.metrics.RecordRejected("body_too_large");
      api::ApiError e{413,
                      "payload_too_large",
                      "the request body exceeds the limit of " +
                          std::to_string(server_.options.max_body_bytes) + " bytes",
                      "",
                      {}};
      return SendError(e, 11);
    }
    if (ec == bhttp::error::header_limit) {
      server_.metrics.RecordRejected("header_too_large");
      return SendError({431, "headers_too_large", "the request headers exceed 16 KiB", "", {}}, 11);
    }
    // Anything else is a malformed HTTP message: answer 400 and close.
    server_.metrics.RecordRejected("bad_http");
    SendError(api::ApiError::BadRequest("bad_http",
                                        std::string("malformed HTTP request: ") + ec.message()),
              11);
  }

  // The client's X-Request-Id when it sent exactly one valid one (from the parsed head, or from
  // the raw bytes when the head was not parsed to the end: 431, 413 on Content-Length), else a
  // fresh one.
  std::string ErrorRequestId() {
    std::string id;
    const auto& req = parser_->get();
    const std::size_t n = req.count("X-Request-Id");
    if (n == 1) {
      id = std::string(req["X-Request-Id"]);
    } else if (n == 0 && !parser_->is_header_done()) {
      const auto data = buffer_.data();
      id = FindRawHeader(std::string_view(static_cast<const char*>(data.data()), data.size()),
                         "x-request-id");
    }
    return IsValidRequestId(id) ? id : service::RandomHex(8);
  }

  // An error the HTTP layer answers itself; the connection closes after it.
  void SendError(const api::ApiError& e, unsigned version) {
    busy_ = true;
    close_after_response_ = true;
    linger_ = true;  // the client may still be sending the body we refused
    api::ApiRequest request;
    request.request_id = ErrorRequestId();
    if (parser_->is_header_done()) {
      const auto& req = parser_->get();
      request.method = std::string(req.method_string());
      request.target = std::string(req.target());
    }
    api::ApiResponse r = e.ToResponse(request.request_id);
    r.headers.push_back({"X-Request-Id", request.request_id});
    started_ = std::chrono::steady_clock::now();
    Finish(request, std::move(r), version, false);
  }

  void OnRead(beast::error_code ec, std::size_t) {
    if (ec) return OnReadError(ec);
    bhttp::request<bhttp::string_body> req = parser_->release();
    Tcp().expires_never();  // no operation is pending while the handler runs

    api::ApiRequest request;
    request.method = std::string(req.method_string());
    request.target = std::string(req.target());
    for (const auto& field : req) {
      std::string name(field.name_string());
      for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      // Repeats of a list header combine (RFC 9110 5.3); the ambiguous ones were refused above.
      auto [it, inserted] = request.headers.emplace(name, std::string(field.value()));
      if (!inserted) it->second += ", " + std::string(field.value());
    }
    request.body = std::move(req.body());
    request.peer_address = peer_address_;
    const std::string client_id = request.Header("x-request-id");
    request.request_id = IsValidRequestId(client_id) ? client_id : service::RandomHex(8);
    const unsigned version = req.version();
    const bool keep_alive = req.keep_alive();
    head_request_ = req.method() == bhttp::verb::head;
    started_ = std::chrono::steady_clock::now();

    bool on_worker = true;
    try {
      on_worker = server_.handler.NeedsWorker(request);
    } catch (...) {
      LogError("routing a request threw; answering 500",
               {{"request_id", request.request_id}, {"error", CurrentExceptionMessage()}});
      return Finish(request, InternalError(request.request_id), version, keep_alive);
    }
    if (!on_worker) {
      api::ApiResponse r = HandleOrInternalError(server_.handler, request);
      return Finish(request, std::move(r), version, keep_alive);
    }
    auto shared_request = std::make_shared<api::ApiRequest>(std::move(request));
    auto self = this->shared_from_this();
    const bool accepted = server_.pool.TrySubmit([self, shared_request, version, keep_alive] {
      api::ApiResponse r = HandleOrInternalError(self->server_.handler, *shared_request);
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
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - started_)
              .count();
      LogInfo("request", {{"request_id", request.request_id},
                          {"method", request.method},
                          {"path", request.target.substr(0, request.target.find('?'))},
                          {"status", r.status},
                          {"ms", ms},
                          {"peer", peer_},
                          {"principal", r.principal_id != 0 ? nlohmann::json(r.principal_id)
                                                            : nlohmann::json(nullptr)}});
    }
    Write(std::move(r), version, keep_alive);
  }

  template <class Message>
  static void SetCommonHeaders(Message& m) {
    m.set(bhttp::field::server, "safetune/" SAFETUNE_VERSION);
    m.set("X-Content-Type-Options", "nosniff");
    // An API answer is data, never a document: opened in a browser it runs nothing, loads
    // nothing and cannot be framed. The console's pages send their own policy (server/ui).
    m.set("Content-Security-Policy", "default-src 'none'; frame-ancestors 'none'");
  }

  void Write(api::ApiResponse r, unsigned version, bool keep_alive) {
    auto res = std::make_shared<bhttp::response<bhttp::string_body>>(
        static_cast<bhttp::status>(r.status), version);
    SetCommonHeaders(*res);
    res->set(bhttp::field::content_type, r.content_type);
    res->set(bhttp::field::cache_control, "no-store");
    for (const auto& [name, value] : r.headers) res->set(name, value);
    res->body() = std::move(r.body);
    res->keep_alive(keep_alive && !close_after_response_ && !server_.stopping);
    res->prepare_payload();
    if (head_request_) res->body().clear();  // HEAD: the headers of the GET, no body
    Tcp().expires_after(server_.options.write_timeout);
    bhttp::async_write(stream_, *res,
                       [self = this->shared_from_this(), res](beast::error_code ec, std::size_t) {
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
  // sending (after TLS's close_notify), read and discard raw bytes for up to a second or 8 MiB,
  // then close.
  void DoLingeringClose() {
    SendCloseNotify([self = this->shared_from_this()] {
      beast::error_code ec;
      self->Tcp().socket().shutdown(tcp::socket::shutdown_send, ec);
      self->Tcp().expires_after(std::chrono::seconds(1));
      self->DrainSome();
    });
  }

  void DrainSome() {
    Tcp().async_read_some(net::buffer(drain_buffer_),
                          [self = this->shared_from_this()](beast::error_code ec, std::size_t n) {
                            self->drained_ += n;
                            if (ec || self->drained_ > (std::size_t{8} << 20)) {
                              beast::error_code ignored;
                              self->Tcp().socket().close(ignored);
                              return;
                            }
                            self->DrainSome();
                          });
  }

  // TLS: send our close_notify, then `next`. We do not wait for the client's close_notify (it
  // could hold the connection open that way): marking it received makes SSL_shutdown complete
  // once ours is written. Plain: `next` at once.
  template <class Next>
  void SendCloseNotify(Next next) {
    if constexpr (kTls) {
      if (tls_up_) {
        SSL* native = stream_.native_handle();
        SSL_set_shutdown(native, SSL_get_shutdown(native) | SSL_RECEIVED_SHUTDOWN);
        Tcp().expires_after(std::chrono::seconds(1));
        stream_.async_shutdown([self = this->shared_from_this(),
                                next = std::move(next)](beast::error_code) mutable { next(); });
        return;
      }
    }
    next();
  }

  void DoClose() {
    if (closing_) return;
    closing_ = true;
    SendCloseNotify([self = this->shared_from_this()] { self->CloseTcp(); });
  }

  void CloseTcp() {
    beast::error_code ec;
    Tcp().socket().shutdown(tcp::socket::shutdown_send, ec);
    Tcp().socket().close(ec);
  }

  TlsContextPtr tls_context_;  // TLS: the context this connection was accepted with
  Stream stream_;
  beast::flat_buffer buffer_;
  std::optional<bhttp::request_parser<bhttp::string_body>> parser_;
  HttpServer::Impl& server_;
  ConnectionLimiter::Slot slot_;  // this connection's place under the caps
  std::string peer_;
  std::string peer_address_;
  bool tls_up_ = false;
  bool busy_ = false;
  bool close_after_response_ = false;
  bool closing_ = false;
  bool head_request_ = false;
  bool linger_ = false;
  std::size_t drained_ = 0;
  std::array<char, 16384> drain_buffer_{};
  std::chrono::steady_clock::time_point started_;
};

bool CheckTlsFiles(const ServerOptions& options, std::string* why) {
  if (!options.tls()) return true;
  TlsCertificateInfo info;
  return MakeTlsContext(options.tls_cert_file, options.tls_key_file, &info, why) != nullptr;
}

void RunIoContext(net::io_context& ioc) {
  for (;;) {
    try {
      ioc.run();
      return;
    } catch (...) {
      LogError("an I/O handler threw; the I/O thread continues",
               {{"error", CurrentExceptionMessage()}});
    }
  }
}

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
  const tcp::endpoint peer = socket.remote_endpoint(ec);
  if (ec) {  // the client has already gone
    socket.close(ec);
    return DoAccept();
  }
  const std::string address = ClientAddress(peer.address());
  ConnectionLimiter::Admission admission = limiter.TryAdmit(address);
  if (admission.verdict != ConnectionLimiter::Verdict::kAdmitted) {
    Refuse(socket, address, admission.verdict);
    return DoAccept();
  }
  if (TlsContextPtr tls = CurrentTlsContext()) {
    auto session = std::make_shared<HttpSession<TlsStream>>(std::move(socket), peer, std::move(tls),
                                                            *this, std::move(admission.slot));
    Register(session);
    session->Start();
  } else {
    auto session = std::make_shared<HttpSession<PlainStream>>(std::move(socket), peer, *this,
                                                              std::move(admission.slot));
    Register(session);
    session->Start();
  }
  DoAccept();
}

// Over a cap: close at once, so that the descriptor is free again and clients from other
// addresses still get in. One log line per 10 s per cap, however hard a client pushes.
void HttpServer::Impl::Refuse(tcp::socket& socket, const std::string& address,
                              ConnectionLimiter::Verdict why) {
  const bool total = why == ConnectionLimiter::Verdict::kOverTotal;
  metrics.RecordRejected(total ? "connection_limit" : "client_connection_limit");
  beast::error_code ec;
  socket.close(ec);
  std::uint64_t suppressed = 0;
  if ((total ? total_cap_log : client_cap_log).Allow(&suppressed)) {
    LogWarn(total ? "connection refused: the server is at --max-connections"
                  : "connection refused: the client is at --max-connections-per-client",
            {{"client", address},
             {"limit", total ? limiter.options().max_total : limiter.options().max_per_address},
             {"open_connections", limiter.open()},
             {"refused_unlogged", suppressed}});
  }
}

void HttpServer::Impl::NoteHandshakeFailure(const std::string& peer, const beast::error_code& ec) {
  metrics.RecordRejected("tls_handshake_failed");
  std::uint64_t suppressed = 0;
  if (handshake_log.Allow(&suppressed)) {
    LogWarn("TLS handshake failed",
            {{"peer", peer}, {"error", ec.message()}, {"failed_unlogged", suppressed}});
  }
}

TlsContextPtr HttpServer::Impl::CurrentTlsContext() {
  std::lock_guard<std::mutex> lock(tls_mu);
  return tls_context;
}

bool HttpServer::Impl::ReloadTls(std::string* why) {
  if (!options.tls()) {
    *why = "TLS is not configured (--tls-cert, --tls-key)";
    return false;
  }
  TlsCertificateInfo info;
  TlsContextPtr fresh = MakeTlsContext(options.tls_cert_file, options.tls_key_file, &info, why);
  if (!fresh) {
    LogError("TLS reload failed; new connections keep the previous certificate", {{"error", *why}});
    return false;
  }
  {
    std::lock_guard<std::mutex> lock(tls_mu);
    tls_context = std::move(fresh);
  }
  LogInfo("TLS certificate reloaded", info.ToLogFields());
  if (info.expired) LogWarn("the TLS certificate has expired", info.ToLogFields());
  return true;
}

void HttpServer::Impl::WaitForReloadSignal() {
  reload_signals.async_wait([this](beast::error_code ec, int) {
    if (ec || stopping) return;
    if (!options.tls()) {
      LogInfo("SIGHUP received: no TLS certificate to reload");
    } else {
      std::string why;
      ReloadTls(&why);  // logs either way
    }
    WaitForReloadSignal();
  });
}

void HttpServer::Impl::Register(const std::shared_ptr<SessionBase>& s) {
  std::lock_guard<std::mutex> lock(sessions_mu);
  // Drop entries of sessions that have ended, so the list stays as long as the live set.
  sessions.remove_if([](const std::weak_ptr<SessionBase>& w) { return w.expired(); });
  sessions.push_back(s);
}

void HttpServer::Impl::BeginShutdown() {
  if (stopping.exchange(true)) return;
  LogInfo("shutting down: finishing in-flight requests");
  net::post(acceptor.get_executor(), [this] {
    beast::error_code ec;
    acceptor.close(ec);
    retry_timer.cancel();
    reload_signals.cancel(ec);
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
                       api::Metrics& metrics) {
  auto adapter = std::make_unique<ApiRequestHandler>(api);
  RequestHandler& handler = *adapter;
  impl_ = std::make_unique<Impl>(std::move(options), handler, std::move(adapter), pool, metrics);
}

HttpServer::HttpServer(ServerOptions options, RequestHandler& handler, WorkerPool& pool,
                       api::Metrics& metrics)
    : impl_(std::make_unique<Impl>(std::move(options), handler, nullptr, pool, metrics)) {}

HttpServer::~HttpServer() {
  if (impl_->drainer.joinable()) impl_->drainer.join();
}

bool HttpServer::Listen(std::string* why) {
  if (impl_->options.tls()) {
    TlsCertificateInfo info;
    TlsContextPtr ctx =
        MakeTlsContext(impl_->options.tls_cert_file, impl_->options.tls_key_file, &info, why);
    if (!ctx) return false;
    {
      std::lock_guard<std::mutex> lock(impl_->tls_mu);
      impl_->tls_context = std::move(ctx);
    }
    LogInfo("TLS certificate loaded", info.ToLogFields());
    if (info.expired) LogWarn("the TLS certificate has expired", info.ToLogFields());
  }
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
  impl_->WaitForReloadSignal();
  impl_->DoAccept();
  auto guard = net::make_work_guard(impl_->ioc);  // idle servers keep running until stopped
  std::vector<std::thread> threads;
  for (int i = 1; i < impl_->options.io_threads; ++i) {
    threads.emplace_back([this] { RunIoContext(impl_->ioc); });
  }
  RunIoContext(impl_->ioc);
  for (std::thread& t : threads) t.join();
  if (impl_->drainer.joinable()) impl_->drainer.join();
  impl_->pool.Shutdown();
}

void HttpServer::Stop() {
  net::post(impl_->ioc, [this] { impl_->BeginShutdown(); });
}

bool HttpServer::ReloadTls(std::string* why) { return impl_->ReloadTls(why); }

}  // namespace safetune::http
