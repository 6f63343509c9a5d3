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

namespace safetune::http {

struct ServerOptions {
  std::string address = "127.0.0.1";
  unsigned short port = 8080;  // 0: any free port (see HttpServer::port())
  int io_threads = 1;
  std::size_t max_body_bytes = 1 << 20;
  std::chrono::milliseconds read_timeout{30000};   // per request, also the keep-alive idle limit
  std::chrono::milliseconds write_timeout{30000};
  std::chrono::milliseconds shutdown_grace{10000};  // then in-flight connections are cut
  bool access_log = true;
  bool IsValid(std::string* why) const;
};

class HttpSession;

class HttpServer {
 public:
  // Does NOT take ownership of api, pool or metrics.
  HttpServer(ServerOptions options, api::Api& api, WorkerPool& pool, api::Metrics& metrics);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  // Opens, binds and listens. False with *why on any failure (address in use, bad address).
  bool Listen(std::string* why);
  unsigned short port() const { return bound_port_; }

  // Serves until Stop() or SIGINT/SIGTERM; returns after the graceful shutdown.
  void Run();
  // Thread-safe; starts the graceful shutdown.
  void Stop();

 private:
  friend class HttpSession;
  struct Impl;
  std::unique_ptr<Impl> impl_;
  unsigned short bound_port_ = 0;
};

}  // namespace safetune::http
