#include "server/cli/dataset_flags.h"

#include <fstream>
#include <iostream>
#include <sstream>

namespace safetune::cli {

void AppendDatasetColumnFlags(std::vector<FlagSpec>* flags) {
  const admets::DatasetOptions defaults;
  flags->push_back(
      {"subject-column", "NAME", defaults.subject_column, "CSV header of the subject column"});
  flags->push_back({"amplitude-column", "NAME", defaults.amplitude_column,
                    "CSV header of the amplitude column"});
  flags->push_back({"ds-column", "NAME", defaults.ds_column, "CSV header of the DS column"});
}

std::optional<admets::Dataset> ReadDatasetFlag(const ParsedArgs& args, std::string_view command) {
  const std::string path = args.Get("dataset");
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    std::cerr << command << ": cannot read " << path << "\n";
    return std::nullopt;
  }
  std::stringstream text;
  text << in.rdbuf();
  admets::DatasetOptions options;
  options.subject_column = args.Get("subject-column");
  options.amplitude_column = args.Get("amplitude-column");
  options.ds_column = args.Get("ds-column");
  admets::DatasetSummary summary;
  std::optional<admets::Dataset> dataset = admets::ParseDatasetCsv(text.str(), options, &summary);
  if (!dataset) {
    std::cerr << command << ": " << path << ":" << summary.line << ": " << summary.message << "\n";
  }
  return dataset;
}

}  // namespace safetune::cli
