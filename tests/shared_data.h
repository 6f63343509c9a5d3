// The read-only shared data (the six-rat dataset) for tests and studies: one place that knows
// where it lives. The folder is $SAFETUNE_SHARED_DIR when that is set (CI and the hermetic check
// set it), else the configure-time default (the CMake cache variable SAFETUNE_SHARED_DIR,
// ../shared beside the checkout). The data is never copied into the repository, so a fresh
// clone has none: a test that needs it skips, naming the path, and never fails or crashes.
//
//   const std::optional<std::string> csv = shared_data::SixRatsCsv();
//   if (!csv) GTEST_SKIP() << shared_data::Absent(shared_data::SixRatsCsvPath());
#pragma once

#include <cstdlib>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>

#ifndef SAFETUNE_SHARED_DIR
#error "SAFETUNE_SHARED_DIR (the configure-time default) must be defined by the build"
#endif

namespace safetune::shared_data {

// The shared folder (no trailing slash): the environment's SAFETUNE_SHARED_DIR, else the default.
inline std::string Dir() {
  const char* env = std::getenv("SAFETUNE_SHARED_DIR");
  return env != nullptr && *env != '\0' ? std::string(env) : std::string(SAFETUNE_SHARED_DIR);
}

// data/rats/amplitude_ds_6rats.csv: 163 rows of rat_id,amplitude_v,ds over six rats.
inline std::string SixRatsCsvPath() { return Dir() + "/data/rats/amplitude_ds_6rats.csv"; }

// The whole file, or nullopt when it is absent, unreadable or empty.
inline std::optional<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::stringstream ss;
  ss << in.rdbuf();
  std::string text = ss.str();
  if (text.empty()) return std::nullopt;
  return text;
}

inline std::optional<std::string> SixRatsCsv() { return ReadFile(SixRatsCsvPath()); }

// The skip message: names the missing path and how to point the tests at the data.
inline std::string Absent(const std::string& path) {
  return "shared data absent: " + path + " (set SAFETUNE_SHARED_DIR to the folder holding data/)";
}

}  // namespace safetune::shared_data
