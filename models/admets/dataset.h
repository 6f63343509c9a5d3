// ADMETS datasets: rows of (subject, amplitude, DS) read from CSV text.
//
// The format is the one of the six-rat dataset (`rat_id,amplitude_v,ds`), with configurable
// column names so that a clinic's own export can be read as it is. Parsing never asserts: any
// problem is a DatasetSummary with the line number and what is wrong.
//
//   DatasetOptions options;                       // subject/amplitude/ds column names
//   DatasetSummary summary;
//   std::optional<Dataset> d = ParseDatasetCsv(text, options, &summary);
//   if (!d) { report(summary.message); }
//   const std::vector<Sample>& rat = d->subjects.at("ARN052");
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

namespace safetune::admets {

struct Sample {
  double amplitude = 0.0;  // volts
  double ds = 0.0;         // discrimination score in [-1, 1]
};

struct Dataset {
  // Samples per subject, in file order.
  std::map<std::string, std::vector<Sample>> subjects;
  int rows() const;
};

struct DatasetOptions {
  std::string subject_column = "rat_id";
  std::string amplitude_column = "amplitude_v";
  std::string ds_column = "ds";
  std::size_t max_rows = 100000;
  double max_amplitude = 20.0;  // volts; larger values are rejected as implausible
  bool IsValid(std::string* why) const;
};

enum class DatasetStatus { kOk, kInvalidOptions, kMissingColumn, kBadRow, kEmpty, kTooLarge };
const char* ToString(DatasetStatus s);

struct DatasetSummary {
  DatasetStatus status = DatasetStatus::kOk;
  int line = 0;  // 1-based line of the problem, 0 when not about one line
  std::string message;
  bool IsUsable() const { return status == DatasetStatus::kOk; }
};

// Accepts LF or CRLF line ends, an optional UTF-8 BOM, blank lines, and quoted fields without
// embedded separators. DS must lie in [-1, 1] and amplitudes in [0, max_amplitude].
std::optional<Dataset> ParseDatasetCsv(const std::string& text, const DatasetOptions& options,
                                       DatasetSummary* summary);

}  // namespace safetune::admets
