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
  std::string model_type;
  std::string policy_name;
  std::filesystem::path models_dir = DefaultModelsDir();
  admets::AdmetsPolicyOptions policy_options;
  admets::ReplayOptions options;
  bool json = false;
  CommandLine cl("replay",
                 "usage: safetune replay --dataset FILE --subject ID --policy P [FLAGS]\n\n",
                 kFlags);
  if (const std::optional<int> exit = cl.Parse(
          argv, {BindString("model-type", &model_type), BindString("policy", &policy_name),
                 BindPath("models", &models_dir), BindDouble("lambda1", &policy_options.lambda1),
                 BindInt("steps", &options.steps, {.min = 1, .max = 1000}),
                 BindInt("trials", &options.trials, {.min = 1, .max = 100000}),
                 BindInt("seed", &options.seed), BindBool("json", &json)}))
    return *exit;
  const ParsedArgs& args = cl.args();
  if (model_type != "admets") {
    return cl.UsageError("unknown --model-type '" + model_type + "' (replay supports: admets)");
  }
  for (const char* required : {"dataset", "subject", "policy"}) {
    if (!args.Has(required)) return cl.UsageError(std::string("--") + required + " is required");
  }
  std::string why;
  const std::optional<admets::AdmetsArtifacts> artifacts =
      admets::LoadAdmetsArtifacts(models_dir / "admets", &why);
  if (!artifacts) return cl.Failure(why);
  const std::unique_ptr<policy::Policy> policy =
      admets::MakeAdmetsPolicy(policy_name, *artifacts, policy_options, &why);
  if (!policy) return cl.UsageError("--policy: " + why);

  const std::optional<admets::Dataset> dataset = ReadDatasetFlag(args, "safetune replay");
  if (!dataset) return 1;
  admets::RatTwinSummary ts;
  const std::optional<admets::RatTwin> twin =
      admets::RatTwin::FromDataset(*dataset, args.Get("subject"), admets::RatTwinOptions{}, &ts);
  if (!twin) {
    return cl.Failure(ts.BriefReport());
  }
  admets::ReplaySummary rs;
  const std::optional<admets::ReplayResult> result =
      admets::RunReplay(*twin, *policy, options, &rs);
  if (!result) {
    return cl.Failure(rs.BriefReport());
  }
  if (json) {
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
