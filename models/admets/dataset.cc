#include "models/admets/dataset.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <sstream>

namespace safetune::admets {

namespace {

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  std::string t = s.substr(b, e - b + 1);
  if (t.size() >= 2 && t.front() == '"' && t.back() == '"') t = t.substr(1, t.size() - 2);
  return t;
}

std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  std::stringstream ss(line);
  while (std::getline(ss, cur, ',')) out.push_back(Trim(cur));
  if (!line.empty() && line.back() == ',') out.push_back("");
  return out;
}

bool ParseFinite(const std::string& s, double* out) {
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  const double x = std::strtod(s.c_str(), &end);
  if (errno != 0 || *end != '\0' || !std::isfinite(x)) return false;
  *out = x;
  return true;
}

}  // namespace

int Dataset::rows() const {
  int n = 0;
  for (const auto& [subject, samples] : subjects) n += static_cast<int>(samples.size());
  return n;
}

bool DatasetOptions::IsValid(std::string* why) const {
  if (subject_column.empty() || amplitude_column.empty() || ds_column.empty()) {
    *why = "column names must not be empty";
    return false;
  }
  if (subject_column == amplitude_column || subject_column == ds_column ||
      amplitude_column == ds_column) {
    *why = "the three column names must differ";
    return false;
  }
  if (max_rows == 0 || !(max_amplitude > 0.0)) {
    *why = "max_rows and max_amplitude must be positive";
    return false;
  }
  return true;
}

const char* ToString(DatasetStatus s) {
  switch (s) {
    case DatasetStatus::kOk: return "ok";
    case DatasetStatus::kInvalidOptions: return "invalid_options";
    case DatasetStatus::kMissingColumn: return "missing_column";
    case DatasetStatus::kBadRow: return "bad_row";
    case DatasetStatus::kEmpty: return "empty";
    case DatasetStatus::kTooLarge: return "too_large";
  }
  return "unknown";
}

std::optional<Dataset> ParseDatasetCsv(const std::string& text, const DatasetOptions& options,
                                       DatasetSummary* summary) {
  auto fail = [&](DatasetStatus status, int line, std::string message) {
    *summary = {status, line, std::move(message)};
    return std::nullopt;
  };
  std::string why;
  if (!options.IsValid(&why)) return fail(DatasetStatus::kInvalidOptions, 0, why);

  std::string body = text;
  if (body.rfind("\xEF\xBB\xBF", 0) == 0) body = body.substr(3);
  std::stringstream in(body);
  std::string line;
  int line_no = 0;
  int subject_col = -1;
  int amplitude_col = -1;
  int ds_col = -1;
  std::size_t columns = 0;
  Dataset d;
  std::size_t rows = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (Trim(line).empty()) continue;
    const std::vector<std::string> fields = SplitCsvLine(line);
    if (subject_col < 0) {
      for (std::size_t i = 0; i < fields.size(); ++i) {
        if (fields[i] == options.subject_column) subject_col = static_cast<int>(i);
        if (fields[i] == options.amplitude_column) amplitude_col = static_cast<int>(i);
        if (fields[i] == options.ds_column) ds_col = static_cast<int>(i);
      }
      for (const auto& [col, name] : {std::pair{subject_col, options.subject_column},
                                      std::pair{amplitude_col, options.amplitude_column},
                                      std::pair{ds_col, options.ds_column}}) {
        if (col < 0) {
          return fail(DatasetStatus::kMissingColumn, line_no,
                      "the header has no column '" + name + "'");
        }
      }
      columns = fields.size();
      continue;
    }
    if (fields.size() != columns) {
      return fail(DatasetStatus::kBadRow, line_no,
                  "expected " + std::to_string(columns) + " fields, found " +
                      std::to_string(fields.size()));
    }
    if (++rows > options.max_rows) {
      return fail(DatasetStatus::kTooLarge, line_no,
                  "more than " + std::to_string(options.max_rows) + " rows");
    }
    const std::string& subject = fields[static_cast<std::size_t>(subject_col)];
    Sample s;
    if (subject.empty()) return fail(DatasetStatus::kBadRow, line_no, "empty subject");
    if (!ParseFinite(fields[static_cast<std::size_t>(amplitude_col)], &s.amplitude) ||
        s.amplitude < 0.0 || s.amplitude > options.max_amplitude) {
      return fail(DatasetStatus::kBadRow, line_no,
                  "amplitude must be a number in [0, " + std::to_string(options.max_amplitude) +
                      "] V, got '" + fields[static_cast<std::size_t>(amplitude_col)] + "'");
    }
    if (!ParseFinite(fields[static_cast<std::size_t>(ds_col)], &s.ds) || s.ds < -1.0 ||
        s.ds > 1.0) {
      return fail(
          DatasetStatus::kBadRow, line_no,
          "ds must be a number in [-1, 1], got '" + fields[static_cast<std::size_t>(ds_col)] + "'");
    }
    d.subjects[subject].push_back(s);
  }
  if (subject_col < 0) return fail(DatasetStatus::kEmpty, 0, "no header line");
  if (rows == 0) return fail(DatasetStatus::kEmpty, 0, "no data rows");
  *summary = {DatasetStatus::kOk, 0, ""};
  return d;
}

}  // namespace safetune::admets
