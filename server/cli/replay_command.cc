// `safetune replay --model-type admets --dataset FILE --subject ID --policy P [--steps 15
// --trials 30 --seed 0 --json]`: batch replay of one policy on one dataset subject's GP twin.
// Thin: reads the file, then calls models/admets (RatTwin, RunReplay) like the HTTP route will.
#include <fstream>
#include <iostream>
#include <sstream>

#include "engine/policy/policy.h"
#include "models/admets/admets_policies.h"
#include "models/admets/admets_replay.h"
#include "models/admets/dataset.h"
#include "models/admets/rat_twin.h"
#include "server/cli/args.h"
#include "server/cli/commands.h"
#include "server/cli/dataset_flags.h"

namespace safetune::cli {

int RunReplay(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = [] {
    std::vector<FlagSpec> flags = {
        {"model-type", "NAME", "admets", "model type (only admets has a replay)"},
        {"dataset", "FILE", "", "CSV of subject,amplitude,ds rows"},
        {"subject", "ID", "", "the subject of the dataset to replay on"},
        {"policy", "NAME", "", "an ADMETS policy (safetune replay --help lists them)"},
        {"models", "DIR", "", "directory of the trained models (default: the shipped ones)"},
        {"lambda1", "X", "1", "meta: weight of information against safety"},
        {"steps", "N", "15", "proposals per trial"},
        {"trials", "N", "30", "independent seeded trials"},
        {"seed", "S", "0", "base seed of the trials"},
        {"json", "", "", "print the full JSON result (default: a one-line summary)"}};
    AppendDatasetColumnFlags(&flags);
    return flags;
  }();
  std::string why;
  std::optional<ParsedArgs> args = ParsedArgs::Parse(argv, kFlags, &why);
  if (!args) {
    std::cerr << "safetune replay: " << why << "\n";
    return 2;
  }
  if (args->help_requested()) {
    std::cout << "usage: safetune replay --dataset FILE --subject ID --policy P [FLAGS]\n\n"
              << FlagHelp(kFlags);
    return 0;
  }
  if (args->Get("model-type") != "admets") {
    std::cerr << "safetune replay: unknown --model-type '" << args->Get("model-type")
              << "' (replay supports: admets)\n";
    return 2;
  }
  for (const char* required : {"dataset", "subject", "policy"}) {
    if (!args->Has(required)) {
      std::cerr << "safetune replay: --" << required << " is required\n";
      return 2;
    }
  }
  const std::filesystem::path models_dir =
      args->Has("models") ? std::filesystem::path(args->Get("models")) : DefaultModelsDir();
  const std::optional<admets::AdmetsArtifacts> artifacts =
      admets::LoadAdmetsArtifacts(models_dir / "admets", &why);
  if (!artifacts) {
    std::cerr << "safetune replay: " << why << "\n";
    return 1;
  }
  admets::AdmetsPolicyOptions policy_options;
  const std::optional<double> lambda1 = args->GetDouble("lambda1", &why);
  if (!lambda1) {
    std::cerr << "safetune replay: " << why << "\n";
    return 2;
  }
  policy_options.lambda1 = *lambda1;
  const std::unique_ptr<policy::Policy> policy =
      admets::MakeAdmetsPolicy(args->Get("policy"), *artifacts, policy_options, &why);
  if (!policy) {
    std::cerr << "safetune replay: --policy: " << why << "\n";
    return 2;
  }
  admets::ReplayOptions options;
  const std::optional<long long> steps = args->GetInt("steps", &why);
  const std::optional<long long> trials = steps ? args->GetInt("trials", &why) : std::nullopt;
  const std::optional<long long> seed = trials ? args->GetInt("seed", &why) : std::nullopt;
  if (!seed) {
    std::cerr << "safetune replay: " << why << "\n";
    return 2;
  }
  if (*steps < 1 || *steps > 1000 || *trials < 1 || *trials > 100000 || *seed < 0) {
    std::cerr << "safetune replay: need 1 <= steps <= 1000, 1 <= trials <= 100000, seed >= 0\n";
    return 2;
  }
  options.steps = static_cast<int>(*steps);
  options.trials = static_cast<int>(*trials);
  options.seed = static_cast<std::uint64_t>(*seed);

  const std::optional<admets::Dataset> dataset = ReadDatasetFlag(*args, "safetune replay");
  if (!dataset) return 1;
  admets::RatTwinSummary ts;
  const std::optional<admets::RatTwin> twin =
      admets::RatTwin::FromDataset(*dataset, args->Get("subject"), admets::RatTwinOptions{}, &ts);
  if (!twin) {
    std::cerr << "safetune replay: " << ts.BriefReport() << "\n";
    return 1;
  }
  admets::ReplaySummary rs;
  const std::optional<admets::ReplayResult> result =
      admets::RunReplay(*twin, *policy, options, &rs);
  if (!result) {
    std::cerr << "safetune replay: " << rs.BriefReport() << "\n";
    return 1;
  }
  if (args->Has("json")) {
    std::cout << admets::ToJson(*result).dump() << "\n";
  } else {
    std::cout << result->subject << " " << result->policy << ": info_gain "
              << result->info_gain.mean << " [" << result->info_gain.lo << ", "
              << result->info_gain.hi << "], pooled " << result->info_gain_pooled
              << ", final_error " << result->final_error.mean << ", unsafe_rate "
              << result->unsafe_rate << ", decision_ms_median " << result->decision_ms_median
              << " (" << result->trials << " trials x " << result->steps << " steps)\n";
  }
  return 0;
}

}  // namespace safetune::cli
