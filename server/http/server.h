// HttpServer: the Boost.Beast (1.74) front end of the API.
//
// Shape of Beast's advanced_server / CppCon2018: a listener that accepts on its own strand, one
// HttpSession per connection on its own strand, keep-alive, a timeout on every read and write,
// a fresh parser per request with an explicit body limit (413 beyond it), `Expect:
// 100-continue` answered, pipelined requests answered strictly in order one at a time (so the
// pipelining queue is bounded by construction and two writes are never in flight). Handlers
// that touch the database or do numerics run on the WorkerPool; the response is posted back to
// the session's strand. A full pool answers 503 with Retry-After.
//
// TLS (ServerOptions::tls_cert_file / tls_key_file): every connection is Beast's ssl_stream over
// OpenSSL, TLS 1.2 (ECDHE with AEAD ciphers only) or 1.3, no compression, no renegotiation, a
// handshake timeout. The same session template serves plain and TLS streams. SIGHUP (or
// ReloadTls()) reads the certificate and key again into a new context used for new
// connections; existing connections keep theirs, and a bad new pair keeps the old one.
//
// Hardening: every accepted socket passes the ConnectionLimiter (a total and a per-address cap;
// a refused socket is closed at once), headers whose repetition is ambiguous (Authorization,
// Content-Type, Host, Idempotency-Key, X-Request-Id) are 400 `duplicate_header` when repeated,
// HTTP/1.1 without Host is 400 `missing_host`, a Content-Encoding other than identity is 415
// `unsupported_encoding`, and every response carries X-Request-Id (the client's valid one, also
// on 413/431), `X-Content-Type-Options: nosniff` and a `Content-Security-Policy` that lets
// nothing run or frame (the console's pages replace it with their own: server/ui). An
// exception from a handler, of any type, becomes a 500 `internal` and an error log line; one
// escaping an I/O handler is logged and the I/O thread keeps running.
//
// Shutdown (SIGINT/SIGTERM or Stop()): stop accepting, let in-flight requests finish and be
// answered with `Connection: close`, close idle connections, drain the worker pool, then return
// from Run(); the caller then destroys the Database, which closes SQLite cleanly.
//
//   HttpServer server(options, api, pool, metrics);
//   std::string why;
//   if (!server.Listen(&why)) { fatal(why); }   // bind errors are fatal, never retried
//   server.Run();                              // blocks until shut down
#pragma once

#include <atomic>
#include <chrono>
#include <cstddef>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "server/api/api.h"
#include "server/api/metrics.h"
#include "server/http/worker_pool.h"

namespace boost::asio {
class io_context;
}  // namespace boost::asio

namespace safetune::http {

struct ServerOptions {
  std::string address = "127.0.0.1";
  unsigned short port = 8080;  // 0: any free port (see HttpServer::port())
  int io_threads = 1;
  std::size_t max_body_bytes = 1 << 20;
  std::chrono::milliseconds read_timeout{30000};  // per request, also the keep-alive idle limit
  std::chrono::milliseconds write_timeout{30000};
  std::chrono::milliseconds shutdown_grace{10000};  // then in-flight connections are cut
  bool access_log = true;
  // Connections beyond either cap are closed as soon as they are accepted.
  int max_connections = 512;
  int max_connections_per_client = 64;
  // Both set: HTTPS only (PEM files; the certificate file may hold the chain). Both empty: plain
  // HTTP. The key must not be encrypted.
  std::string tls_cert_file;
  std::string tls_key_file;
  std::chrono::milliseconds tls_handshake_timeout{10000};
  bool tls() const { return !tls_cert_file.empty(); }
  bool IsValid(std::string* why) const;
};

// What the server calls for each request: api::Api in production, a stand-in in tests.
// Handle() may throw anything; the server answers 500 then.
class RequestHandler {
 public:
  virtual ~RequestHandler() = default;
  // True: Handle() runs on the worker pool; false: inline on the I/O thread.
  virtual bool NeedsWorker(const api::ApiRequest& request) const = 0;
  virtual api::ApiResponse Handle(const api::ApiRequest& request) = 0;
};

// Reads the TLS certificate and key of `options` (true without TLS): a start-up check, so that a
// bad pair stops `serve` before it touches the database.
bool CheckTlsFiles(const ServerOptions& options, std::string* why);

// Runs `ioc` until it is stopped. An exception escaping one of its handlers (a bug) is logged at
// error level and run() resumes: a bug costs a connection, never the process.
void RunIoContext(boost::asio::io_context& ioc);

template <class Stream>
class HttpSession;

class HttpServer {
 public:
  // Does NOT take ownership of api (or handler), pool or metrics.
  HttpServer(ServerOptions options, api::Api& api, WorkerPool& pool, api::Metrics& metrics);
  HttpServer(ServerOptions options, RequestHandler& handler, WorkerPool& pool,
             api::Metrics& metrics);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  // Loads the TLS certificate (when configured), opens, binds and listens. False with *why on any
  // failure (unreadable certificate or key, a key that does not match, address in use, bad
  // address).
  bool Listen(std::string* why);
  unsigned short port() const { return bound_port_; }

  // Serves until Stop() or SIGINT/SIGTERM; returns after the graceful shutdown.
  void Run();
  // Thread-safe; starts the graceful shutdown.
  void Stop();
  // Thread-safe; what SIGHUP does. Reads the certificate and key files again; on success new
  // connections use them, on failure (*why) the old ones stay. False without TLS.
  bool ReloadTls(std::string* why);

 private:
  template <class Stream>
  friend class HttpSession;
  struct Impl;
  std::unique_ptr<Impl> impl_;
  unsigned short bound_port_ = 0;
};

}  // namespace safetune::http
