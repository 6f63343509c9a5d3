// Structured logging: one JSON object per line on stderr, with a timestamp and a level.
//   LogInfo("listening", {{"address", "127.0.0.1:8080"}});
#pragma once

#include <string>

#include <nlohmann/json.hpp>

namespace safetune {

void LogLine(const std::string& level, const std::string& message, nlohmann::json fields = {});
inline void LogInfo(const std::string& m, nlohmann::json f = {}) {
  LogLine("info", m, std::move(f));
}
inline void LogWarn(const std::string& m, nlohmann::json f = {}) {
  LogLine("warn", m, std::move(f));
}
inline void LogError(const std::string& m, nlohmann::json f = {}) {
  LogLine("error", m, std::move(f));
}
// Silences info lines (tests, benchmarks); warnings and errors are always written.
void SetQuietLogging(bool quiet);

}  // namespace safetune
