// fuzz_dataset_csv: the ADMETS dataset CSV reader (models/admets/dataset.h), which reads the
// bodies of POST /v1/replays (text/csv, or the JSON member "csv") and `safetune replay` files.
//
// The input is the CSV text. It is read twice: with the default options (the six-rat format,
// rat_id,amplitude_v,ds) and with a small row bound and other column names (subject,amp,DS), so
// both the too-large path and a clinic's own header are reached.
//
// Invariants (a violation aborts):
//   - a rejection has a status other than kOk and a message; an acceptance has kOk;
//   - an accepted dataset has 1 to max_rows rows, non-empty subjects, amplitudes in
//     [0, max_amplitude] and DS in [-1, 1], all finite.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>

#include "models/admets/dataset.h"

namespace {

using safetune::admets::Dataset;
using safetune::admets::DatasetOptions;
using safetune::admets::DatasetStatus;
using safetune::admets::DatasetSummary;

[[noreturn]] void Fail(const char* what, const DatasetSummary& s) {
  std::fprintf(stderr, "fuzz_dataset_csv invariant violated: %s\n  status %s line %d: %s\n", what,
               safetune::admets::ToString(s.status), s.line, s.message.c_str());
  std::abort();
}

void ReadWith(const std::string& text, const DatasetOptions& options) {
  DatasetSummary summary;
  summary.status = DatasetStatus::kInvalidOptions;  // must be overwritten either way
  summary.message = "unset";
  const std::optional<Dataset> d = safetune::admets::ParseDatasetCsv(text, options, &summary);
  if (!d) {
    if (summary.IsUsable() || summary.message.empty())
      Fail("a rejection without a reason", summary);
    if (summary.status == DatasetStatus::kInvalidOptions) Fail("the options were refused", summary);
    return;
  }
  if (!summary.IsUsable()) Fail("an accepted dataset with a failure status", summary);
  const int rows = d->rows();
  if (rows < 1 || static_cast<std::size_t>(rows) > options.max_rows) {
    Fail("an accepted dataset with no rows or too many", summary);
  }
  for (const auto& [subject, samples] : d->subjects) {
    if (subject.empty() || samples.empty()) Fail("an empty subject", summary);
    for (const auto& s : samples) {
      if (!std::isfinite(s.amplitude) || s.amplitude < 0.0 || s.amplitude > options.max_amplitude ||
          !std::isfinite(s.ds) || s.ds < -1.0 || s.ds > 1.0) {
        Fail("an accepted sample out of range", summary);
      }
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  ReadWith(text, DatasetOptions{});
  DatasetOptions clinic;
  clinic.subject_column = "subject";
  clinic.amplitude_column = "amp";
  clinic.ds_column = "DS";
  clinic.max_rows = 4;
  clinic.max_amplitude = 5.0;
  ReadWith(text, clinic);
  return 0;
}
