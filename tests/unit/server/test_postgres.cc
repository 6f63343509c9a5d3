#include "tests/unit/server/test_postgres.h"

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <mutex>
#include <sstream>

#include "server/store/sql.h"

namespace safetune::testing {
namespace {

const std::string kScript = std::string(SAFETUNE_SOURCE_DIR) + "/tests/test_postgres.sh";

struct Server {
  std::mutex mu;
  bool tried = false;
  bool missing = false;
  std::string why;
  std::string dir;
  std::string url;  // of database "postgres"
  int databases = 0;
};
Server& TheServer() {
  static Server s;
  return s;
}

// Stops the server when the test program ends (the watchdog covers a crash).
class StopAtExit : public ::testing::Environment {
 public:
  void TearDown() override {
    Server& s = TheServer();
    std::lock_guard<std::mutex> lock(s.mu);
    if (s.dir.empty()) return;
    const std::string cmd = "bash '" + kScript + "' stop '" + s.dir + "'";
    if (std::system(cmd.c_str()) != 0) std::fprintf(stderr, "test postgres: stop failed\n");
    s.dir.clear();
  }
};
[[maybe_unused]] ::testing::Environment* const kStopAtExit =
    ::testing::AddGlobalTestEnvironment(new StopAtExit);

void Start(Server& s) {
  s.tried = true;
  if (!store::PostgresCompiledIn()) {
    s.missing = true;
    s.why =
        "PostgreSQL tests skipped: this build has no PostgreSQL backend (libpq-dev was not "
        "found at configure time; docker/install-deps.sh installs it)";
    return;
  }
  char dir_template[] = "/tmp/safetune-pg.XXXXXX";
  if (::mkdtemp(dir_template) == nullptr) {
    s.why = "mkdtemp failed";
    return;
  }
  const std::string dir = dir_template;
  const std::string err = dir + ".err";
  const std::string cmd = "bash '" + kScript + "' start '" + dir + "' " +
                          std::to_string(::getpid()) + " 2>'" + err + "'";
  FILE* out = ::popen(cmd.c_str(), "r");
  std::string url;
  if (out != nullptr) {
    char line[512];
    while (std::fgets(line, sizeof line, out) != nullptr) url += line;
  }
  const int status = out != nullptr ? ::pclose(out) : -1;
  while (!url.empty() && (url.back() == '\n' || url.back() == '\r')) url.pop_back();
  std::ifstream errors(err);
  std::stringstream why;
  why << errors.rdbuf();
  std::remove(err.c_str());
  if (std::getenv("SAFETUNE_PG_KEEP") != nullptr)
    std::fprintf(stderr, "test postgres in %s\n", dir.c_str());
  const int code = status >= 0 && WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (code == 77) {
    s.missing = true;
    s.why = "PostgreSQL tests skipped: " + why.str();
    return;
  }
  if (code != 0 || url.empty()) {
    s.why = "the test PostgreSQL did not start (" + kScript + " exit " + std::to_string(code) +
            "): " + why.str();
    return;
  }
  s.dir = dir;
  s.url = url;
}

}  // namespace

std::string NewTestPostgresDatabase(std::string* why, bool* missing) {
  Server& s = TheServer();
  std::lock_guard<std::mutex> lock(s.mu);
  if (!s.tried) Start(s);
  if (s.url.empty()) {
    *why = s.why;
    // .ci/run sets SAFETUNE_REQUIRE_POSTGRES: there a missing PostgreSQL fails, never skips.
    *missing = s.missing && std::getenv("SAFETUNE_REQUIRE_POSTGRES") == nullptr;
    return "";
  }
  const std::string name = "t" + std::to_string(++s.databases);
  try {
    store::Connection admin = store::Connection::Open(s.url);
    admin.Exec("CREATE DATABASE " + name);
  } catch (const store::StoreError& e) {
    *why = std::string("CREATE DATABASE on the test PostgreSQL failed: ") + e.what();
    *missing = false;
    return "";
  }
  // postgresql://safetune@/postgres?host=DIR -> .../tN?host=DIR
  std::string url = s.url;
  url.replace(url.find("/postgres?"), 10, "/" + name + "?");
  return url;
}

}  // namespace safetune::testing
