// `safetune serve`: the HTTP service on an embedded SQLite file.
#include <sys/resource.h>

#include <algorithm>
#include <iostream>

#include "server/api/api.h"
#include "server/cli/args.h"
#include "server/cli/commands.h"
#include "server/cli/token_issuer.h"
#include "server/http/server.h"
#include "server/log.h"
#include "server/service/advisor_registry.h"
#include "server/store/database.h"
#include "server/store/health_probe.h"

namespace safetune::cli {

namespace {

const std::vector<FlagSpec> kServeFlags = {
    {"db", "PATH|URL", "./safetune.db",
     "SQLite database file (created and migrated if needed), or a postgresql:// URL (the "
     "database must exist; migrated if needed)"},
    {"listen", "HOST:PORT", "127.0.0.1:8080", "address to listen on ([::1]:8080 for IPv6)"},
    {"io-threads", "N", "1", "network threads"},
    {"workers", "N", "8",
     "worker threads for database and numerical work (writers mostly wait on a shared commit)"},
    {"queue-limit", "N", "64", "requests waiting or running on the workers before 503"},
    {"max-body", "BYTES", "1048576", "request body limit (413 beyond it)"},
    {"read-timeout-ms", "MS", "30000", "per-request read timeout and keep-alive idle limit"},
    {"max-connections", "N", "512", "open connections in total; more are closed at once"},
    {"max-connections-per-client", "N", "64", "open connections per client address"},
    {"tls-cert", "PEM", "", "serve HTTPS with this certificate (chain) file; SIGHUP reloads it"},
    {"tls-key", "PEM", "", "the certificate's private key (unencrypted PEM)"},
    {"auth", "token|none", "token", "bearer tokens, or none (local development only)"},
    {"models", "DIR", "", "directory of the trained models (default: the shipped ones)"},
    {"quiet", "", "", "no access log lines (warnings and errors are still logged)"},
    {"first-token-file", "PATH", "",
     "where the first admin token of an empty database is written, mode 0600 (default: "
     "<db>.admin-token; with a postgresql:// --db, ./safetune.admin-token)"},
    {"print-first-token", "", "",
     "print the first admin token on stdout instead (it ends up in logs)"},
    {"rate-limit", "RPS", "200", "requests per second per principal, 429 beyond (0: no limit)"},
    {"rate-burst", "N", "400", "requests a principal may send at once"},
};

bool ParseListen(const std::string& s, std::string* host, unsigned short* port, std::string* why) {
  std::string h;
  std::string p;
  if (!s.empty() && s[0] == '[') {
    const auto close = s.find(']');
    if (close == std::string::npos || close + 1 >= s.size() || s[close + 1] != ':') {
      *why = "--listen must look like HOST:PORT or [IPv6]:PORT, got '" + s + "'";
      return false;
    }
    h = s.substr(1, close - 1);
    p = s.substr(close + 2);
  } else {
    const auto colon = s.rfind(':');
    if (colon == std::string::npos) {
      *why = "--listen must look like HOST:PORT, got '" + s + "'";
      return false;
    }
    h = s.substr(0, colon);
    p = s.substr(colon + 1);
  }
  if (h == "localhost") h = "127.0.0.1";
  char* end = nullptr;
  const long v = std::strtol(p.c_str(), &end, 10);
  if (p.empty() || *end != '\0' || v < 0 || v > 65535) {
    *why = "--listen port must be in [0, 65535], got '" + p + "'";
    return false;
  }
  *host = h;
  *port = static_cast<unsigned short>(v);
  return true;
}

// Descriptors kept apart from connections: the database files, the log, the event loop.
constexpr rlim_t kReservedDescriptors = 64;

// Raises the soft open-file limit to the hard one (idle sockets are cheap, running out of
// descriptors is not) and lowers *max_connections, with a warning, when the limit cannot hold
// that many connections next to the reserved descriptors.
void FitConnectionsToFileLimit(int* max_connections) {
  rlimit lim{};
  if (getrlimit(RLIMIT_NOFILE, &lim) != 0) return;
  if (lim.rlim_cur < lim.rlim_max) {
    rlimit raised = lim;
    raised.rlim_cur = lim.rlim_max;
    if (setrlimit(RLIMIT_NOFILE, &raised) == 0) lim = raised;
  }
  if (lim.rlim_cur == RLIM_INFINITY) return;
  const rlim_t usable = lim.rlim_cur > 2 * kReservedDescriptors
                            ? lim.rlim_cur - kReservedDescriptors
                            : lim.rlim_cur / 2;
  if (static_cast<rlim_t>(*max_connections) > usable) {
    LogWarn("--max-connections lowered to fit the open-file limit",
            {{"requested", *max_connections},
             {"max_connections", static_cast<int>(usable)},
             {"nofile", static_cast<std::uint64_t>(lim.rlim_cur)}});
    *max_connections = static_cast<int>(usable);
  }
}

}  // namespace

int RunServe(const std::vector<std::string>& argv) {
  long long io_threads = 0, workers = 0, queue_limit = 0, max_body = 0, read_timeout = 0;
  long long max_connections = 0, max_per_client = 0, rate_burst = 0;
  double rate_limit = 0;
  CommandLine cl("serve", "usage: safetune serve [FLAGS]\n\n", kServeFlags);
  if (const std::optional<int> exit = cl.Parse(
          argv,
          {BindInt("io-threads", &io_threads), BindInt("workers", &workers),
           BindInt("queue-limit", &queue_limit), BindInt("max-body", &max_body),
           BindInt("read-timeout-ms", &read_timeout), BindInt("max-connections", &max_connections),
           BindInt("max-connections-per-client", &max_per_client),
           BindDouble("rate-limit", &rate_limit), BindInt("rate-burst", &rate_burst)}))
    return *exit;
  const ParsedArgs* args = &cl.args();
  std::string why;
  http::ServerOptions server_options;
  if (!ParseListen(args->Get("listen"), &server_options.address, &server_options.port, &why)) {
    std::cerr << "safetune serve: " << why << "\n";
    return 2;
  }
  const std::string auth = args->Get("auth");
  if (auth != "token" && auth != "none") {
    std::cerr << "safetune serve: --auth must be 'token' or 'none', got '" << auth << "'\n";
    return 2;
  }
  server_options.io_threads = static_cast<int>(io_threads);
  server_options.max_body_bytes = static_cast<std::size_t>(std::max<long long>(0, max_body));
  server_options.read_timeout = std::chrono::milliseconds(read_timeout);
  server_options.access_log = !args->Has("quiet");
  server_options.max_connections =
      static_cast<int>(std::clamp<long long>(max_connections, 0, 1 << 30));
  server_options.max_connections_per_client =
      static_cast<int>(std::clamp<long long>(max_per_client, 0, 1 << 30));
  server_options.tls_cert_file = args->Get("tls-cert");
  server_options.tls_key_file = args->Get("tls-key");
  http::WorkerPool::Options pool_options{static_cast<int>(workers), static_cast<int>(queue_limit)};
  api::ApiOptions api_options;
  api_options.auth = auth == "none" ? api::AuthMode::kNone : api::AuthMode::kToken;
  api_options.rate_limit.requests_per_second = rate_limit;
  api_options.rate_limit.burst = static_cast<int>(std::clamp<long long>(rate_burst, 0, 1 << 30));
  if (args->Has("print-first-token") && args->Has("first-token-file")) {
    std::cerr << "safetune serve: give --first-token-file or --print-first-token, not both\n";
    return 2;
  }
  if (!server_options.IsValid(&why) || !pool_options.IsValid(&why) || !api_options.IsValid(&why)) {
    std::cerr << "safetune serve: " << why << "\n";
    return 2;
  }
  if (!http::CheckTlsFiles(server_options, &why)) {
    LogError("cannot use the TLS certificate", {{"error", why}});
    std::cerr << "safetune serve: " << why << "\n";
    return 1;
  }
  FitConnectionsToFileLimit(&server_options.max_connections);
  server_options.max_connections_per_client =
      std::min(server_options.max_connections_per_client, server_options.max_connections);

  store::Database::Options db_options;
  db_options.path = args->Get("db");
  db_options.connections = pool_options.threads + 1;
  // Bounded: a request that finds no free connection for this long is a 503 with Retry-After.
  db_options.acquire_timeout_ms = db_options.busy_timeout_ms;
  store::MigrationSummary migrations;
  std::unique_ptr<store::Database> db = store::Database::Open(db_options, &why, &migrations);
  if (!db) {
    LogError("cannot open the database",
             {{"db", store::RedactedTarget(db_options.path)}, {"error", why}});
    std::cerr << "safetune serve: " << why << "\n";
    return 1;
  }
  LogInfo("database ready", {{"db", store::RedactedTarget(db_options.path)},
                             {"backend", store::ToString(db->dialect())},
                             {"schema", migrations.BriefReport()}});

  if (auth == "token") {
    // The first token never goes to stdout unless asked: stdout ends up in container logs.
    const bool print = args->Has("print-first-token");
    const std::string token_file = args->Has("first-token-file") ? args->Get("first-token-file")
                                   : db->dialect() == store::Dialect::kPostgres
                                       ? std::string("./safetune.admin-token")
                                       : db_options.path + ".admin-token";
    const FirstTokenSummary first = IssueFirstTokenIfNone(
        *db, "admin", [&](const std::string& token, std::string* deliver_why) {
          if (print) {
            std::cout << "First access token for principal 'admin' (shown once, store it now):\n"
                      << token << "\n"
                      << std::flush;
            return true;
          }
          return WriteSecretFile(token_file, token + "\n", deliver_why);
        });
    if (first.status == FirstTokenStatus::kFailed) {
      LogError("cannot issue the first access token", {{"error", first.message}});
      std::cerr << "safetune serve: " << first.message << "\n";
      return 1;
    }
    if (first.status == FirstTokenStatus::kIssued && !print) {
      LogInfo("first access token written",
              {{"path", token_file},
               {"principal", "admin"},
               {"scope", "admin"},
               {"hint", "read it, store it elsewhere, delete the file"}});
    }
  } else {
    LogWarn(
        "AUTHENTICATION IS DISABLED (--auth none): every request acts as principal "
        "'local-dev'. Use this only for local development, never with real patients.");
  }

  // The trained artifacts of every model type, read once from <models>/<type>. A missing or
  // unreadable directory does not stop the server (sessions and observations still work); the
  // routes that need a missing artifact answer 503, and the log says why.
  const std::filesystem::path models_dir =
      args->Has("models") ? std::filesystem::path(args->Get("models")) : DefaultModelsDir();
  const ModelTypeRegistry registry = ModelTypeRegistry::BuiltIn();
  std::vector<service::AdvisorRegistry::LoadNote> notes;
  service::AdvisorRegistry advisors = service::AdvisorRegistry::Load(registry, models_dir, &notes);
  for (service::AdvisorRegistry::LoadNote& note : notes) {
    note.fields["model_type"] = note.model_type;
    if (note.warning) {
      LogWarn(note.message, note.fields);
    } else {
      LogInfo(note.message, note.fields);
    }
  }

  api::Metrics metrics;
  api::Api api(*db, registry, metrics, api_options, std::move(advisors));
  // Readiness and the database gauges, probed off the request path (store/health_probe.h).
  store::HealthProbe probe(*db, {});
  probe.Start();
  api.AttachHealthProbe(&probe);
  http::WorkerPool pool(pool_options);
  http::HttpServer server(server_options, api, pool, metrics);
  if (!server.Listen(&why)) {
    LogError("cannot listen", {{"error", why}});
    std::cerr << "safetune serve: " << why << "\n";
    return 1;
  }
  // The clinician's console (server/ui), for the operator to open.
  const bool ipv6 = server_options.address.find(':') != std::string::npos;
  const std::string console_url =
      std::string(server_options.tls() ? "https://" : "http://") +
      (ipv6 ? "[" + server_options.address + "]" : server_options.address) + ":" +
      std::to_string(server.port()) + "/ui/";
  LogInfo("listening", {{"address", server_options.address},
                        {"port", server.port()},
                        {"console", console_url},
                        {"workers", pool_options.threads},
                        {"io_threads", server_options.io_threads},
                        {"tls", server_options.tls()},
                        {"max_connections", server_options.max_connections},
                        {"max_connections_per_client", server_options.max_connections_per_client},
                        {"auth", auth},
                        {"rate_limit", rate_limit},
                        {"rate_burst", rate_burst}});
  server.Run();
  probe.Stop();
  api.Shutdown();  // writes the queued read audits before the database closes
  db.reset();      // closes every SQLite connection (checkpointing the WAL)
  LogInfo("stopped cleanly");
  return 0;
}

}  // namespace safetune::cli
