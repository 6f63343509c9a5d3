// `safetune bench aircraft [--held-out synthetic N|nasa --plant gtm --trials 2 --decisions 30
// --policies passive,uncertainty,diversity,random --epsilon 0.05 --lambda1 1 --hold-steps 4
// --seed 9001 --compare-targets --models DIR --json --out DIR]`: the paper's aircraft evaluation
// (models/aircraft/aircraft_bench.h). Thin: parses flags, loads the aircraft acquisition network
// when models/aircraft/acquisition.json exists (meta is absent otherwise, never faked), calls
// RunAircraftBench, prints the JSON or one line per policy, and with --out writes
// DIR/aircraft_bench.json.

#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>

#include "engine/acquisition/acquisition_network.h"
#include "engine/milp/cbc_solver.h"
#include "models/aircraft/aircraft_bench.h"
#include "models/aircraft/aircraft_training.h"
#include "server/cli/args.h"
#include "server/cli/commands.h"

namespace safetune::cli {

int RunBenchAircraft(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = {
      {"held-out", "synthetic|nasa", "nasa",
       "held-out damage: fresh sampler draws or NASA's cases"},
      {"plant", "gtm|747", "gtm", "plant (the 747 row is not implemented yet)"},
      {"trials", "N", "2", "trials per damage case"},
      {"decisions", "M", "30", "decisions per trial (each applies T = 2 held actions)"},
      {"policies", "LIST", "",
       "comma-separated subset of meta,passive,uncertainty,diversity,random"},
      {"epsilon", "E", "0.05", "joint risk of not returning to the L1 sphere per decision"},
      {"lambda1", "L", "1", "weight of Q - Qbar (meta)"},
      {"hold-steps", "K", "4", "plant steps (0.05 s) each action is held"},
      {"initial", "N", "6", "excitation actions before the first decision"},
      {"held-out-transitions", "N", "1000", "size of each damage case's held-out set"},
      {"seed", "S", "9001", "held-out damage and trial streams (never used in training)"},
      {"compare-targets", "", "", "also compare the residual and plain delta-x ensembles"},
      {"members", "mlp|linear", "mlp", "ensemble member kind"},
      {"target", "residual|delta", "residual", "what the ensemble regresses on"},
      {"weight-decay", "L", "0.001", "ensemble ridge / weight decay (standardized units)"},
      {"models", "DIR", "", "models directory (default: the build's)"},
      {"json", "", "", "print the JSON object (default: one line per policy)"},
      {"out", "DIR", "", "write DIR/aircraft_bench.json"}};
  aircraft::AircraftBenchOptions o;
  CommandLine cl("bench aircraft", "usage: safetune bench aircraft [FLAGS]\n\n", kFlags, "",
                 /*max_positional=*/1);
  if (const std::optional<int> exit = cl.Parse(
          argv, {BindString("plant", &o.plant), BindInt("trials", &o.trials),
                 BindInt("decisions", &o.decisions), BindDouble("epsilon", &o.decision.epsilon),
                 BindDouble("lambda1", &o.decision.lambda1),
                 BindInt("hold-steps", &o.frame.hold_steps), BindInt("initial", &o.initial_actions),
                 BindInt("held-out-transitions", &o.held_out_transitions), BindInt("seed", &o.seed),
                 BindDouble("weight-decay", &o.decision.ensemble.weight_decay),
                 BindBool("compare-targets", &o.compare_targets),
                 BindWith("members",
                          [&](const std::string& v, std::string* why) {
                            if (ensemble::FromString(v, &o.decision.ensemble.member_kind))
                              return true;
                            *why = "must be mlp or linear";
                            return false;
                          }),
                 BindWith("target", [&](const std::string& v, std::string* why) {
                   if (aircraft::FromString(v, &o.decision.target)) return true;
                   *why = "must be residual or delta";
                   return false;
                 })}))
    return *exit;
  const ParsedArgs* args = &cl.args();
  const auto usage = [&](const std::string& msg) { return cl.UsageError(msg); };
  std::string why;
  const std::string held = args->Get("held-out");
  if (held == "nasa") {
    o.held_out = aircraft::HeldOutKind::kNasa;
    if (!args->positional().empty()) return usage("--held-out nasa takes no count");
  } else if (held == "synthetic") {
    o.held_out = aircraft::HeldOutKind::kSynthetic;
    if (args->positional().size() != 1) return usage("--held-out synthetic needs a count N");
    const long long n = std::atoll(args->positional()[0].c_str());
    if (n < 1 || n > 10000) return usage("--held-out synthetic N: need 1 <= N <= 10000");
    o.synthetic_cases = static_cast<int>(n);
  } else {
    return usage("--held-out must be synthetic N or nasa");
  }

  // meta only with a trained artifact.
  const std::filesystem::path models_dir =
      args->Has("models") ? std::filesystem::path(args->Get("models")) : DefaultModelsDir();
  const std::filesystem::path artifact = models_dir / "aircraft" / "acquisition.json";
  std::optional<aircraft::AircraftArtifact> meta;
  if (std::filesystem::exists(artifact)) {
    std::ifstream in(artifact);
    const nlohmann::json j = nlohmann::json::parse(in, nullptr, false);
    if (j.is_discarded()) return usage(artifact.string() + ": not JSON");
    meta = aircraft::AircraftArtifactFromJson(j, &why);
    if (!meta) return usage(artifact.string() + ": " + why);
    o.meta = &meta->network;
  }
  if (args->Has("policies")) {
    o.policies.clear();
    std::stringstream list(args->Get("policies"));
    for (std::string p; std::getline(list, p, ',');) {
      if (p.empty()) continue;
      aircraft::AircraftPolicy policy;
      if (!aircraft::FromString(p, &policy)) return usage("--policies: unknown policy '" + p + "'");
      o.policies.push_back(policy);
    }
  } else if (o.meta != nullptr) {
    o.policies.insert(o.policies.begin(), aircraft::AircraftPolicy::kMeta);
  }
  if (!o.IsValid(&why)) return usage(why);

  CbcMilpSolver cbc;
  const nlohmann::json result = aircraft::RunAircraftBench(o, cbc, &why);
  if (result.is_null()) {
    std::cerr << "safetune bench aircraft: " << why << "\n";
    return 1;
  }
  if (args->Has("out")) {
    const std::filesystem::path dir(args->Get("out"));
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    std::ofstream f(dir / "aircraft_bench.json");
    f << result.dump(1) << "\n";
    if (!f) {
      std::cerr << "safetune bench aircraft: cannot write " << (dir / "aircraft_bench.json")
                << "\n";
      return 1;
    }
  }
  if (args->Has("json")) {
    std::cout << result.dump() << "\n";
    return 0;
  }
  for (const auto& [name, s] : result.at("policies").items()) {
    std::cout << name << ": gain pooled " << s.at("gain_pooled") << ", mean " << s.at("gain_mean")
              << " +- " << s.at("gain_ci95") << "; return L1 " << s.at("return_l1_per_decision")
              << " (L2 " << s.at("return_l2_per_decision") << ") per decision, "
              << s.at("return_l1_per_trial") << " per trial; decision median "
              << s.at("decision_ms_median") << " ms, p95 " << s.at("decision_ms_p95") << " ms (CPU "
              << s.at("decision_cpu_ms_median") << " / " << s.at("decision_cpu_ms_p95")
              << " ms); refit median " << s.at("refit_ms_median") << " ms\n";
  }
  if (result.contains("stress")) {
    for (const auto& [name, s] : result.at("stress").items())
      std::cout << "stress " << name << ": gain pooled " << s.at("gain_pooled") << ", return L1 "
                << s.at("return_l1_per_decision") << "\n";
  }
  std::cout << "meta: " << result.at("meta").get<std::string>() << "\n";
  return 0;
}

}  // namespace safetune::cli
