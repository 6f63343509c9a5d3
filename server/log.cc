#include "server/log.h"

#include <atomic>
#include <cstdio>
#include <mutex>

#include "server/api/api.h"

namespace safetune {

namespace {
std::mutex g_log_mu;
std::atomic<bool> g_quiet{false};
}  // namespace

void SetQuietLogging(bool quiet) { g_quiet = quiet; }

void LogLine(const std::string& level, const std::string& message, nlohmann::json fields) {
  if (g_quiet && level == "info") return;
  nlohmann::json line = {{"ts", api::NowUtc()}, {"level", level}, {"msg", message}};
  if (fields.is_object()) {
    for (auto it = fields.begin(); it != fields.end(); ++it) line[it.key()] = it.value();
  }
  const std::string text =
      line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
  std::lock_guard<std::mutex> lock(g_log_mu);
  std::fwrite(text.data(), 1, text.size(), stderr);
  std::fflush(stderr);
}

}  // namespace safetune
