// `safetune train --model-type admets --out models/admets/acquisition.json [--episodes N --seed S
// --workers W --checkpoint-dir D --resume]`: meta-trains the ADMETS acquisition network by deep
// Q-learning on synthetic rats (models/admets/admets_training.h) and writes the versioned artifact.
// `safetune train --model-type aircraft --out models/aircraft/acquisition.json [...]` does the same
// for the damaged GTM (models/aircraft/aircraft_training.h; its own flags, see --help).
// stderr shows a progress bar with the ETA, the recent training information gain and the running
// validation score; checkpoints go to D/admets_acquisition.ckpt at round boundaries, and --resume
// continues from there bit-identically. Thin: parsing, I/O and printing only.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "engine/common/write_file_atomically.h"
#include "engine/milp/cbc_solver.h"
#include "engine/policy/meta_policy.h"
#include "models/admets/admets_policies.h"
#include "models/admets/admets_training.h"
#include "models/aircraft/aircraft_training.h"
#include "server/cli/args.h"
#include "server/cli/commands.h"

namespace safetune::cli {

namespace {

std::string Clock(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "--:--";
  const long s = std::lround(seconds);
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%ld:%02ld", s / 60, s % 60);
  return buf;
}

bool WriteJsonAtomically(const std::filesystem::path& out_path, const nlohmann::json& doc) {
  return WriteFileAtomically(out_path, doc.dump() + "\n", nullptr);
}

std::string ProgressBar(int done, int total, double seconds, int resumed_at) {
  const double frac = static_cast<double>(done) / total;
  const int width = 30;
  const int filled = static_cast<int>(frac * width);
  const double done_here = done - resumed_at;
  const double eta = done_here > 0 ? seconds / done * (total - done) : NAN;
  char line[160];
  std::snprintf(line, sizeof(line), "\r[%s%s] %d/%d  %s elapsed, ETA %s",
                std::string(static_cast<std::size_t>(filled), '#').c_str(),
                std::string(static_cast<std::size_t>(width - filled), '.').c_str(), done, total,
                Clock(seconds).c_str(), Clock(eta).c_str());
  return line;
}

// --checkpoint-dir for either model type: created when absent; false (said on stderr) when it
// cannot be.
bool CreateCheckpointDir(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    std::cerr << "safetune train: cannot create " << dir << ": " << ec.message() << "\n";
    return false;
  }
  return true;
}

bool IsAircraft(const std::vector<std::string>& argv) {
  for (std::size_t i = 0; i < argv.size(); ++i) {
    if (argv[i] == "--model-type=aircraft") return true;
    if (argv[i] == "--model-type" && i + 1 < argv.size() && argv[i + 1] == "aircraft") return true;
  }
  return false;
}

int RunTrainAircraft(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = {
      {"model-type", "NAME", "aircraft", "model type (aircraft)"},
      {"out", "FILE", "", "where to write the artifact (e.g. models/aircraft/acquisition.json)"},
      {"episodes", "N", "400", "training episodes (damaged flights)"},
      {"seed", "S", "0", "training seed (same seed, same artifact)"},
      {"workers", "W", "2", "threads (the result does not depend on it)"},
      {"checkpoint-dir", "DIR", "", "write checkpoints there"},
      {"checkpoint-every", "N", "40", "episodes between checkpoints"},
      {"resume", "", "", "continue from DIR/aircraft_acquisition.ckpt"},
      {"validate-every", "N", "40", "episodes between validations (real MILP policy)"},
      {"validation-damages", "N", "4", "held-out validation damages (own seed stream)"},
      {"decisions", "M", "10", "decisions per episode"},
      {"held-out", "N", "300", "held-out transitions of the reward's error per damage"},
      {"candidates", "N", "32", "feasible draws per decision (plus as many around the anchor)"},
      {"members", "KIND", "mlp", "ensemble members: mlp or linear (fast, for smoke tests)"},
      {"lambda1", "X", "3",
       "weight of Q against the level reward in training (baked into the shipped Q)"},
      {"gamma", "X", "0.5", "discount"},
      {"learning-rate", "X", "0.001", "Adam learning rate"},
      {"updates-per-episode", "X", "8", "DQN minibatch updates per episode"},
      {"reward-clip", "X", "1", "clip each reward to [-X, X] (0: off)"},
      {"q-hidden", "W,W", "8,8", "Q's ReLU widths (the meta MILP's size)"},
      {"explore-start", "P", "0.5", "probability of a uniform candidate at the start"},
      {"explore-end", "P", "0.05", "... at the end of the decay"},
      {"quiet", "", "", "no progress bar"}};
  std::string why;
  std::optional<ParsedArgs> args = ParsedArgs::Parse(argv, kFlags, &why);
  auto usage = [&](const std::string& msg) {
    std::cerr << "safetune train: " << msg << "\n";
    return 2;
  };
  if (!args) return usage(why);
  if (args->help_requested()) {
    std::cout << "usage: safetune train --model-type aircraft --out FILE [FLAGS]\n\n"
              << FlagHelp(kFlags);
    return 0;
  }
  if (!args->Has("out")) return usage("--out is required");
  aircraft::AircraftTrainingOptions o;
  const std::pair<const char*, long long> ints[] = {
      {"episodes", 1},           {"seed", 0},      {"workers", 1},  {"validate-every", 1},
      {"validation-damages", 1}, {"decisions", 1}, {"held-out", 2}, {"candidates", 0},
      {"checkpoint-every", 1}};
  long long v[9];
  for (int i = 0; i < 9; ++i) {
    const std::optional<long long> x = args->GetInt(ints[i].first, &why);
    if (!x || *x < ints[i].second)
      return usage(std::string("--") + ints[i].first +
                   " must be an integer >= " + std::to_string(ints[i].second));
    v[i] = *x;
  }
  o.episodes = static_cast<int>(v[0]);
  o.seed = static_cast<std::uint64_t>(v[1]);
  o.workers = static_cast<int>(v[2]);
  o.validate_every = static_cast<int>(v[3]);
  o.validation_damages = static_cast<int>(v[4]);
  o.decisions = static_cast<int>(v[5]);
  o.held_out_transitions = static_cast<int>(v[6]);
  o.candidate_draws = o.candidates_around_anchor = static_cast<int>(v[7]);
  const std::pair<const char*, double*> doubles[] = {
      {"lambda1", &o.dqn.lambda1},
      {"gamma", &o.dqn.gamma},
      {"learning-rate", &o.dqn.adam.learning_rate},
      {"updates-per-episode", &o.updates_per_episode},
      {"explore-start", &o.explore_start},
      {"explore-end", &o.explore_end},
      {"reward-clip", &o.reward_clip}};
  for (const auto& [name, target] : doubles) {
    const std::optional<double> x = args->GetDouble(name, &why);
    if (!x) return usage(why);
    *target = *x;
  }
  if (!ensemble::FromString(args->Get("members"), &o.decision.ensemble.member_kind))
    return usage("--members must be mlp or linear");
  {
    o.architecture.q_hidden_sizes.clear();
    std::stringstream list(args->Get("q-hidden"));
    for (std::string w; std::getline(list, w, ',');) {
      char* end = nullptr;
      const long width = std::strtol(w.c_str(), &end, 10);
      if (w.empty() || *end != '\0' || width < 1 || width > 256)
        return usage("--q-hidden must be comma-separated widths in [1, 256]");
      o.architecture.q_hidden_sizes.push_back(static_cast<int>(width));
    }
  }
  if (!o.IsValid(&why)) return usage(why);
  const bool have_dir = args->Has("checkpoint-dir");
  const std::filesystem::path ckpt_file =
      have_dir ? std::filesystem::path(args->Get("checkpoint-dir")) / "aircraft_acquisition.ckpt"
               : std::filesystem::path();
  if (args->Has("resume") && !have_dir) return usage("--resume needs --checkpoint-dir");
  std::optional<aircraft::AircraftTrainingCheckpoint> resume;
  if (args->Has("resume")) {
    const acquisition::AcquisitionNetwork probe(o.architecture);
    resume = aircraft::ReadAircraftCheckpoint(ckpt_file, probe.num_parameters(),
                                              o.architecture.encoder.step_size(), &why);
    if (!resume) {
      std::cerr << "safetune train: --resume: " << why << "\n";
      return 1;
    }
    std::cerr << "resuming after episode " << resume->episodes_done << "\n";
  }
  if (have_dir && !CreateCheckpointDir(args->Get("checkpoint-dir"))) return 1;
  const bool quiet = args->Has("quiet");
  const int resumed_at = resume ? resume->episodes_done : 0;
  aircraft::AircraftTrainingHooks hooks;
  hooks.progress = [&](const aircraft::AircraftTrainingProgress& p) {
    if (quiet) return;
    char tail[200] = "val -";
    if (p.last_validation) {
      const nlohmann::json& s = p.last_validation->summary;
      std::snprintf(tail, sizeof(tail), "val gain %+.3f L1 %.2f gap %.3g @%d",
                    p.last_validation->gain_pooled, s.value("return_l1_per_decision", 0.0),
                    s.value("sampled_gap_median", 0.0), p.last_validation->episodes);
    }
    std::cerr << ProgressBar(p.episodes_done, p.episodes_total, p.seconds, resumed_at)
              << "  train gain " << std::showpos << std::fixed << std::setprecision(3)
              << p.recent_info_gain << std::noshowpos << "  loss " << std::setprecision(4)
              << p.recent_loss << "  " << tail << std::defaultfloat << std::flush;
  };
  bool checkpoint_failed = false;
  if (have_dir) {
    hooks.checkpoint_every = static_cast<int>(v[8]);
    hooks.checkpoint = [&](const aircraft::AircraftTrainingCheckpoint& c) {
      std::string err;
      if (!aircraft::WriteAircraftCheckpoint(ckpt_file, c, &err)) {
        checkpoint_failed = true;
        std::cerr << "\nsafetune train: checkpoint: " << err << "\n";
      }
    };
  }
  CbcMilpSolver cbc;
  aircraft::AircraftTrainingSummary summary;
  const std::optional<aircraft::AircraftTrainingResult> result =
      aircraft::TrainAircraftAcquisition(o, hooks, resume ? &*resume : nullptr, cbc, &summary);
  if (!quiet) std::cerr << "\n";
  if (!result) {
    std::cerr << "safetune train: " << summary.BriefReport() << "\n";
    return 1;
  }
  const nlohmann::json doc =
      aircraft::AircraftArtifactToJson(aircraft::MakeAircraftArtifact(*result, o));
  if (!WriteJsonAtomically(args->Get("out"), doc)) {
    std::cerr << "safetune train: cannot write " << args->Get("out") << "\n";
    return 1;
  }
  double best = NAN;
  for (const aircraft::AircraftValidation& val : result->validation)
    if (val.episodes == result->selected_episodes) best = val.gain_pooled;
  std::cerr << "wrote " << args->Get("out") << ": " << result->episodes << " episodes, "
            << result->updates << " updates, " << Clock(result->seconds)
            << " wall; selected the network of episode " << result->selected_episodes
            << " (validation pooled gain " << best << ")\n";
  return checkpoint_failed ? 1 : 0;
}

}  // namespace

int RunTrain(const std::vector<std::string>& argv) {
  if (IsAircraft(argv)) return RunTrainAircraft(argv);
  static const std::vector<FlagSpec> kFlags = {
      {"model-type", "NAME", "admets",
       "model type (admets | aircraft: see --model-type aircraft --help)"},
      {"out", "FILE", "", "where to write the artifact (e.g. models/admets/acquisition.json)"},
      {"episodes", "N", "8000", "training episodes"},
      {"seed", "S", "0", "training seed (same seed, same artifact)"},
      {"workers", "W", "2", "threads (the result does not depend on it)"},
      {"checkpoint-dir", "DIR", "", "write checkpoints there"},
      {"checkpoint-every", "N", "200", "episodes between checkpoints"},
      {"resume", "", "", "continue from DIR/admets_acquisition.ckpt"},
      {"validate-every", "N", "100", "episodes between validations"},
      {"validation-rats", "N", "192", "held-out synthetic rats for validation"},
      {"lambda1", "X", "3",
       "the policy's weight of Q against the probability term in training (baked into the shipped "
       "Q)"},
      {"gamma", "X", "0.5", "discount"},
      {"tau", "X", "0.01", "target soft-update rate"},
      {"learning-rate", "X", "0.001", "Adam learning rate"},
      {"updates-per-episode", "X", "4", "DQN minibatch updates per episode"},
      {"reward-floor", "X", "0.25", "reward denominator floor (0: one grid step)"},
      {"huber-delta", "X", "1", "Huber threshold of the Bellman loss (0: squared error)"},
      {"batch-size", "N", "32", "DQN minibatch size"},
      {"double-q", "", "", "double DQN: select the next action with the online network"},
      {"explore-start", "V", "0.8", "exploration std at the start (volts)"},
      {"explore-end", "V", "0.15", "exploration std at the end of the decay (volts)"},
      {"reward-samples", "K", "16",
       "0: realised reward; K: its mean over K simulated observations"},
      {"query-inputs", "N", "5",
       "Q's candidate inputs: 1 = [a], 3 = [a, mu, sigma], 5 = also [a*mu, a*sigma]"},
      {"quiet", "", "", "no progress bar"}};
  std::string why;
  std::optional<ParsedArgs> args = ParsedArgs::Parse(argv, kFlags, &why);
  if (!args) {
    std::cerr << "safetune train: " << why << "\n";
    return 2;
  }
  if (args->help_requested()) {
    std::cout << "usage: safetune train --model-type admets --out FILE [FLAGS]\n\n"
              << FlagHelp(kFlags);
    return 0;
  }
  if (args->Get("model-type") != "admets") {
    std::cerr << "safetune train: unknown --model-type '" << args->Get("model-type")
              << "' (train supports: admets, aircraft)\n";
    return 2;
  }
  if (!args->Has("out")) {
    std::cerr << "safetune train: --out is required\n";
    return 2;
  }
  admets::AdmetsTrainingOptions o;
  struct IntFlag {
    const char* name;
    long long min;
  };
  long long values[5] = {0, 0, 0, 0, 0};
  const IntFlag ints[5] = {
      {"episodes", 1}, {"seed", 0}, {"workers", 1}, {"validate-every", 1}, {"validation-rats", 1}};
  for (int i = 0; i < 5; ++i) {
    const std::optional<long long> v = args->GetInt(ints[i].name, &why);
    if (!v || *v < ints[i].min) {
      std::cerr << "safetune train: --" << ints[i].name << " must be an integer >= " << ints[i].min
                << "\n";
      return 2;
    }
    values[i] = *v;
  }
  o.episodes = static_cast<int>(values[0]);
  o.seed = static_cast<std::uint64_t>(values[1]);
  o.workers = static_cast<int>(values[2]);
  o.validate_every = static_cast<int>(values[3]);
  o.validation_rats = static_cast<int>(values[4]);
  const std::pair<const char*, double*> doubles[] = {
      {"lambda1", &o.dqn.lambda1},
      {"gamma", &o.dqn.gamma},
      {"tau", &o.dqn.tau},
      {"learning-rate", &o.dqn.adam.learning_rate},
      {"updates-per-episode", &o.updates_per_episode},
      {"reward-floor", &o.reward_floor},
      {"huber-delta", &o.dqn.huber_delta},
      {"explore-start", &o.explore_std_start},
      {"explore-end", &o.explore_std_end}};
  for (const auto& [name, target] : doubles) {
    const std::optional<double> v = args->GetDouble(name, &why);
    if (!v) {
      std::cerr << "safetune train: " << why << "\n";
      return 2;
    }
    *target = *v;
  }
  const std::optional<long long> batch = args->GetInt("batch-size", &why);
  if (!batch || *batch < 1 || *batch > 4096) {
    std::cerr << "safetune train: --batch-size must be an integer in [1, 4096]\n";
    return 2;
  }
  o.dqn.batch_size = static_cast<int>(*batch);
  o.dqn.double_q = args->Has("double-q");
  const std::optional<long long> query = args->GetInt("query-inputs", &why);
  if (!query || !policy::IsMetaQuerySize(static_cast<int>(*query))) {
    std::cerr << "safetune train: --query-inputs must be 1, 3 or 5\n";
    return 2;
  }
  o.architecture.query_size = static_cast<int>(*query);
  const std::optional<long long> samples = args->GetInt("reward-samples", &why);
  if (!samples || *samples < 0 || *samples > 1024) {
    std::cerr << "safetune train: --reward-samples must be an integer in [0, 1024]\n";
    return 2;
  }
  o.reward_samples = static_cast<int>(*samples);
  if (!o.IsValid(&why)) {
    std::cerr << "safetune train: " << why << "\n";
    return 2;
  }
  const std::optional<long long> every = args->GetInt("checkpoint-every", &why);
  if (!every || *every < 1) {
    std::cerr << "safetune train: --checkpoint-every must be an integer >= 1\n";
    return 2;
  }
  const bool have_dir = args->Has("checkpoint-dir");
  const std::filesystem::path ckpt_file =
      have_dir ? std::filesystem::path(args->Get("checkpoint-dir")) / "admets_acquisition.ckpt"
               : std::filesystem::path();
  if (args->Has("resume") && !have_dir) {
    std::cerr << "safetune train: --resume needs --checkpoint-dir\n";
    return 2;
  }
  std::optional<admets::TrainingCheckpoint> resume;
  if (args->Has("resume")) {
    const acquisition::AcquisitionNetwork probe(o.architecture);
    resume = admets::ReadTrainingCheckpoint(ckpt_file, probe.num_parameters(), &why);
    if (!resume) {
      std::cerr << "safetune train: --resume: " << why << "\n";
      return 1;
    }
    std::cerr << "resuming after episode " << resume->episodes_done << "\n";
  }
  if (have_dir && !CreateCheckpointDir(args->Get("checkpoint-dir"))) return 1;

  const bool quiet = args->Has("quiet");
  admets::TrainingHooks hooks;
  int resumed_at = resume ? resume->episodes_done : 0;
  hooks.progress = [&](const admets::TrainingProgress& p) {
    if (quiet) return;
    const double frac = static_cast<double>(p.episodes_done) / p.episodes_total;
    const int width = 30;
    const int filled = static_cast<int>(frac * width);
    const double done_here = p.episodes_done - resumed_at;
    const double eta =
        done_here > 0 ? p.seconds / (p.episodes_done) * (p.episodes_total - p.episodes_done) : NAN;
    char line[256];
    std::snprintf(line, sizeof(line),
                  "\r[%s%s] %d/%d  %s elapsed, ETA %s  train gain %+.3f  loss %.4f  val %s",
                  std::string(static_cast<std::size_t>(filled), '#').c_str(),
                  std::string(static_cast<std::size_t>(width - filled), '.').c_str(),
                  p.episodes_done, p.episodes_total, Clock(p.seconds).c_str(), Clock(eta).c_str(),
                  p.recent_info_gain, p.recent_loss,
                  p.last_validation
                      ? (std::to_string(p.last_validation->info_gain_pooled).substr(0, 6) + " @" +
                         std::to_string(p.last_validation->episodes))
                            .c_str()
                      : "-");
    std::cerr << line << std::flush;
  };
  bool checkpoint_failed = false;
  if (have_dir) {
    hooks.checkpoint_every = static_cast<int>(*every);
    hooks.checkpoint = [&](const admets::TrainingCheckpoint& c) {
      std::string err;
      if (!admets::WriteTrainingCheckpoint(ckpt_file, c, &err)) {
        checkpoint_failed = true;
        std::cerr << "\nsafetune train: checkpoint: " << err << "\n";
      }
    };
  }
  admets::TrainingSummary summary;
  const std::optional<admets::TrainingResult> result =
      admets::TrainAdmetsAcquisition(o, hooks, resume ? &*resume : nullptr, &summary);
  if (!quiet) std::cerr << "\n";
  if (!result) {
    std::cerr << "safetune train: " << summary.BriefReport() << "\n";
    return 1;
  }
  const nlohmann::json doc = admets::AcquisitionArtifactToJson(admets::MakeArtifact(*result, o));
  if (!WriteJsonAtomically(args->Get("out"), doc)) {
    std::cerr << "safetune train: cannot write " << args->Get("out") << "\n";
    return 1;
  }
  const admets::ValidationPoint* best = nullptr;
  for (const admets::ValidationPoint& v : result->validation) {
    if (v.episodes == result->selected_episodes) best = &v;
  }
  std::cerr << "wrote " << args->Get("out") << ": " << result->episodes << " episodes, "
            << result->updates << " updates, " << Clock(result->seconds) << " wall; selected the "
            << "network of episode " << result->selected_episodes << " (validation pooled gain "
            << (best ? best->info_gain_pooled : NAN) << ", mean "
            << (best ? best->info_gain_mean : NAN) << "; bao on the same rats: pooled "
            << result->bao_validation.info_gain_pooled << ", mean "
            << result->bao_validation.info_gain_mean << ")\n";
  return checkpoint_failed ? 1 : 0;
}

}  // namespace safetune::cli
