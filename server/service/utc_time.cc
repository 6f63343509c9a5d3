#include "server/service/utc_time.h"

#include <chrono>
#include <cstdio>
#include <ctime>

namespace safetune::service {

namespace {
std::string FormatUtc(std::chrono::system_clock::time_point now) {
  const std::time_t t = std::chrono::system_clock::to_time_t(now);
  const auto ms =
      std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000;
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900,
                tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, static_cast<int>(ms));
  return buf;
}
}  // namespace

std::string NowUtc() { return FormatUtc(std::chrono::system_clock::now()); }

std::string UtcAfter(int seconds) {
  return FormatUtc(std::chrono::system_clock::now() + std::chrono::seconds(seconds));
}

}  // namespace safetune::service
