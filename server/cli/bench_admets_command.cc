// `safetune bench admets --dataset FILE [--json --out DIR --trials 30 --steps 15 --seed 0
// --policies a,b --workers 2 --models DIR ...]`: the paper's ADMETS evaluation
// (models/admets/admets_bench.h) on every subject of the dataset, or with --synthetic N on N
// held-out synthetic rats of the training family. Thin: reads the CSV, fits the
// twins, calls RunAdmetsBench, prints its JSON (plus the machine and the command) on stdout or a
// table without --json, a progress line per finished job on stderr, and with --out writes
// bench.json and the SVG figures (models/admets/svg_figures.h) into DIR.

#include <sys/resource.h>
#include <sys/utsname.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <thread>

#include "models/admets/admets_bench.h"
#include "models/admets/admets_policies.h"
#include "models/admets/dataset.h"
#include "models/admets/rat_twin.h"
#include "models/admets/subject.h"
#include "models/admets/svg_figures.h"
#include "models/admets/synthetic_rat.h"
#include "server/cli/args.h"
#include "server/cli/commands.h"
#include "server/cli/dataset_flags.h"

namespace safetune::cli {

namespace {

std::vector<std::string> SplitCommas(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  for (std::string item; std::getline(ss, item, ',');) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

std::string LoadAverage() {
  std::ifstream in("/proc/loadavg");
  std::string a, b, c;
  if (!(in >> a >> b >> c)) return "";
  return a + " " + b + " " + c;
}

nlohmann::json Machine() {
  nlohmann::json m = {{"hardware_concurrency", std::thread::hardware_concurrency()},
                      {"compiler", __VERSION__},
#ifdef NDEBUG
                      {"build", "release (NDEBUG)"},
#else
                      {"build", "debug (assertions on)"},
#endif
                      {"load_average_start", LoadAverage()}};
  utsname u{};
  if (uname(&u) == 0) {
    m["uname"] = std::string(u.sysname) + " " + u.release + " " + u.machine;
  }
  return m;
}

std::string Quote(const std::string& arg) {
  if (!arg.empty() && arg.find_first_of(" \t'\"\\$") == std::string::npos) return arg;
  std::string out = "'";
  for (char c : arg) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

bool WriteFile(const std::filesystem::path& path, const std::string& text, std::string* why) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  if (!out) {
    *why = "cannot write " + path.string();
    return false;
  }
  return true;
}

std::string Fixed(double v, int digits) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

}  // namespace

int RunBenchAdmets(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = [] {
    std::vector<FlagSpec> flags = {
        {"dataset", "FILE", "", "CSV of subject,amplitude,ds rows (every subject is a twin)"},
        {"synthetic", "N", "",
         "instead of --dataset: N held-out synthetic rats of the training family"},
        {"synthetic-seed", "S", "4242", "seed of the synthetic rats (rat k from DeriveSeed(S, k))"},
        {"out", "DIR", "", "write bench.json and the SVG figures here (created if missing)"},
        {"policies", "NAMES", "", "comma-separated subset (default: every factory policy)"},
        {"subjects", "IDS", "", "comma-separated subset of the dataset's subjects (default: all)"},
        {"models", "DIR", "", "directory of the trained models (default: the shipped ones)"},
        {"trials", "N", "30", "seeded trials per policy and subject"},
        {"steps", "N", "15", "proposals per trial"},
        {"seed", "S", "0", "base seed (the same for every policy and subject)"},
        {"workers", "N", "2", "threads over the (policy, subject) jobs"},
        {"lambda1", "X", "1", "meta's default weight of information against safety"},
        {"lambda-sweep", "LIST", "0,0.1,0.3,1,3,10", "meta's lambda1 values for the trade-off"},
        {"no-unconstrained", "", "", "skip meta without the chance constraint"},
        {"safe-settings", "LIST", "0,0.5,1",
         "declared-safe amplitudes, allowed without the chance constraint ('none': the protocol "
         "before issue 11)"},
        {"safe-below", "V", "", "declare every amplitude up to V safe too"},
        {"json", "", "", "print the JSON result (default: a table)"}};
    AppendDatasetColumnFlags(&flags);
    return flags;
  }();
  admets::AdmetsBenchOptions o;
  CommandLine cl("bench admets",
                 "usage: safetune bench admets --dataset FILE | --synthetic N [--json] [--out DIR] "
                 "[FLAGS]\n\n",
                 kFlags);
  if (const std::optional<int> exit =
          cl.Parse(argv, {BindInt("trials", &o.replay.trials, {.min = 1, .max = 100000}),
                          BindInt("steps", &o.replay.steps, {.min = 1, .max = 1000}),
                          BindInt("seed", &o.replay.seed),
                          BindInt("workers", &o.workers, {.min = 1, .max = 64}),
                          BindDouble("lambda1", &o.policy_options.lambda1),
                          BindDouble("safe-below", &o.replay.safe_below)}))
    return *exit;
  const ParsedArgs* args = &cl.args();
  const auto usage = [&](const std::string& message) { return cl.UsageError(message); };
  std::string why;
  if (args->Has("dataset") == args->Has("synthetic"))
    return usage("give exactly one of --dataset FILE and --synthetic N");
  o.policies = SplitCommas(args->Get("policies"));
  o.run_unconstrained = !args->Has("no-unconstrained");
  o.lambda_sweep.clear();
  for (const std::string& item : SplitCommas(args->Get("lambda-sweep"))) {
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (end == item.c_str() || *end != '\0') return usage("--lambda-sweep: '" + item + "'");
    o.lambda_sweep.push_back(v);
  }
  o.replay.safe_settings.clear();
  if (args->Get("safe-settings") != "none") {
    for (const std::string& item : SplitCommas(args->Get("safe-settings"))) {
      char* end = nullptr;
      const double v = std::strtod(item.c_str(), &end);
      if (end == item.c_str() || *end != '\0') return usage("--safe-settings: '" + item + "'");
      o.replay.safe_settings.push_back(v);
    }
  }
  if (!o.IsValid(&why)) return usage(why);

  const std::filesystem::path models_dir =
      args->Has("models") ? std::filesystem::path(args->Get("models")) : DefaultModelsDir();
  const std::optional<admets::AdmetsArtifacts> artifacts =
      admets::LoadAdmetsArtifacts(models_dir / "admets", &why);
  if (!artifacts) {
    std::cerr << "safetune bench admets: " << why << "\n";
    return 1;
  }

  std::vector<admets::RatTwin> twins;
  std::vector<admets::SyntheticSubject> synthetic;
  std::vector<const admets::Subject*> subjects;
  if (args->Has("synthetic")) {
    // Held-out rats of the training family (algorithm.md §5), drawn like meta-training's
    // validation rats but from their own seed: no network was selected on them.
    const std::optional<long long> n = args->GetInt("synthetic", &why);
    const std::optional<long long> s = n ? args->GetInt("synthetic-seed", &why) : std::nullopt;
    if (!s) return usage(why);
    if (*n < 1 || *n > 100000 || *s < 0)
      return usage("need 1 <= synthetic <= 100000, synthetic-seed >= 0");
    if (args->Has("subjects")) return usage("--subjects needs --dataset");
    const std::vector<admets::SyntheticRat> rats = admets::SampleSyntheticRats(
        admets::SyntheticRatOptions{}, static_cast<int>(*n), static_cast<std::uint64_t>(*s));
    synthetic.reserve(rats.size());
    for (std::size_t k = 0; k < rats.size(); ++k)
      synthetic.emplace_back("synthetic-" + std::to_string(k), rats[k]);
    for (const admets::SyntheticSubject& r : synthetic) subjects.push_back(&r);
    // Many rats with few trials each: independent noise per rat (AdmetsBenchOptions).
    o.seed_per_subject = true;
  } else {
    const std::optional<admets::Dataset> dataset = ReadDatasetFlag(*args, "safetune bench admets");
    if (!dataset) return 1;
    std::vector<std::string> ids = SplitCommas(args->Get("subjects"));
    if (ids.empty()) {
      for (const auto& [id, samples] : dataset->subjects) ids.push_back(id);
    }
    twins.reserve(ids.size());
    for (const std::string& id : ids) {
      admets::RatTwinSummary ts;
      std::optional<admets::RatTwin> twin =
          admets::RatTwin::FromDataset(*dataset, id, admets::RatTwinOptions{}, &ts);
      if (!twin) {
        std::cerr << "safetune bench admets: " << ts.BriefReport() << "\n";
        return 1;
      }
      twins.push_back(std::move(*twin));
    }
    for (const admets::RatTwin& t : twins) subjects.push_back(&t);
  }

  std::filesystem::path out_dir;
  if (args->Has("out")) {
    out_dir = args->Get("out");
    std::error_code ec;
    std::filesystem::create_directories(out_dir, ec);
    if (ec) {
      std::cerr << "safetune bench admets: cannot create " << out_dir.string() << ": "
                << ec.message() << "\n";
      return 1;
    }
  }

  nlohmann::json machine = Machine();
  const admets::BenchProgressFn progress = [](const admets::BenchProgress& p) {
    const double eta = p.done > 0 ? p.elapsed_seconds / p.done * (p.total - p.done) : 0.0;
    std::cerr << "[" << p.done << "/" << p.total << "] " << p.label << " on " << p.subject;
    if (p.ok) {
      std::cerr << ": info_gain " << Fixed(p.info_gain, 3) << " (pooled "
                << Fixed(p.info_gain_pooled, 3) << "), unsafe " << Fixed(p.unsafe_rate, 3)
                << ", decision " << Fixed(p.decision_ms_median, 3) << " ms";
    } else {
      std::cerr << ": FAILED " << p.message;
    }
    std::cerr << "; " << Fixed(p.wall_seconds, 1) << " s, elapsed " << Fixed(p.elapsed_seconds, 0)
              << " s, ETA " << Fixed(eta, 0) << " s\n";
  };
  admets::AdmetsBenchSummary summary;
  const std::optional<admets::AdmetsBenchResult> result =
      admets::RunAdmetsBench(subjects, *artifacts, o, &summary, progress);
  if (!result) {
    std::cerr << "safetune bench admets: " << summary.BriefReport() << "\n";
    return 1;
  }
  machine["load_average_end"] = LoadAverage();
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  machine["process_cpu_seconds"] =
      static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
      1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
  std::string command = "safetune bench admets";
  for (const std::string& a : argv) command += " " + Quote(a);

  nlohmann::json j = admets::ToJson(*result);
  j["machine"] = std::move(machine);
  j["command"] = command;
  j["models_dir"] = (models_dir / "admets").string();
  if (!artifacts->acquisition_sha256.empty())
    j["acquisition_sha256"] = artifacts->acquisition_sha256;

  if (!out_dir.empty()) {
    const std::vector<std::pair<std::string, std::string>> files = {
        {"bench.json", j.dump(1) + "\n"},
        {"fig3a_info_gain_per_step.svg", admets::InfoGainPerStepSvg(*result, false)},
        {"fig3a_info_gain_pooled_per_step.svg", admets::InfoGainPerStepSvg(*result, true)},
        {"fig3b_info_gain_bars.svg", admets::InfoGainBarsSvg(*result)},
        {"fig3c_info_gain_vs_decision_time.svg", admets::AccuracyVsTimeSvg(*result, false)},
        {"fig3c_pooled_gain_vs_decision_time.svg", admets::AccuracyVsTimeSvg(*result, true)},
        {"safety_tradeoff.svg", admets::SafetyTradeoffSvg(*result, false)},
        {"safety_tradeoff_pooled.svg", admets::SafetyTradeoffSvg(*result, true)}};
    for (const auto& [name, content] : files) {
      if (!WriteFile(out_dir / name, content, &why)) {
        std::cerr << "safetune bench admets: " << why << "\n";
        return 1;
      }
    }
  }
  if (args->Has("json")) {
    std::cout << j.dump() << "\n";
    return 0;
  }
  auto row = [](const admets::PolicyBenchResult& p) {
    std::cout << p.label << ": ";
    if (p.status != admets::PolicyBenchResult::Status::kOk) {
      std::cout << admets::ToString(p.status) << " (" << p.reason << ")\n";
      return;
    }
    std::cout << "info_gain " << Fixed(p.info_gain.mean, 3) << " [" << Fixed(p.info_gain.lo, 3)
              << ", " << Fixed(p.info_gain.hi, 3) << "], pooled " << Fixed(p.info_gain_pooled, 3)
              << ", final_error " << Fixed(p.final_error.mean, 3) << ", unsafe_rate "
              << Fixed(p.unsafe_rate, 3) << ", p_no_unsafe " << Fixed(p.p_no_unsafe, 3)
              << ", decision_ms_median " << Fixed(p.decision_ms_median, 4) << "\n";
  };
  for (const admets::PolicyBenchResult& p : result->policies) row(p);
  for (const admets::PolicyBenchResult& p : result->lambda_sweep) row(p);
  if (result->unconstrained) row(*result->unconstrained);
  for (const admets::BenchComparison& c : result->comparisons) {
    std::cout << c.key << ": "
              << (c.value ? Fixed(*c.value, 2) : std::string("n/a (") + c.missing + ")");
    if (c.value_pooled) std::cout << " (pooled " << Fixed(*c.value_pooled, 2) << ")";
    if (c.paper) std::cout << ", paper " << Fixed(*c.paper, 0);
    std::cout << "\n";
  }
  return 0;
}

}  // namespace safetune::cli
