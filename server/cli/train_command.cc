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
#include <functional>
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
#include "server/cli/mpi_runtime.h"

namespace safetune::cli {

namespace {

std::string Clock(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "--:--";
  const long s = std::lround(seconds);
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%ld:%02ld", s / 60, s % 60);
  return buf;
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

// --checkpoint-dir DIR and --resume for either model type: reads DIR/`name` when resuming,
// creates DIR, and sets the hooks' checkpoint writer (the leader's only: one writer per file).
// False (said on stderr) when the checkpoint cannot be read or DIR created.
template <typename Checkpoint, typename Hooks>
struct CheckpointFiles {
  std::filesystem::path file;  // empty without --checkpoint-dir
  std::optional<Checkpoint> resume;
  bool write_failed = false;

  using Read = std::function<std::optional<Checkpoint>(const std::filesystem::path&, std::string*)>;
  using Write = std::function<bool(const std::filesystem::path&, const Checkpoint&, std::string*)>;
  bool SetUp(const ParsedArgs& args, const char* name, int every, const Read& read,
             const Write& write, Hooks* hooks) {
    if (!args.Has("checkpoint-dir")) return true;
    file = std::filesystem::path(args.Get("checkpoint-dir")) / name;
    if (args.Has("resume")) {
      std::string why;
      resume = read(file, &why);
      if (!resume) {
        std::cerr << "safetune train: --resume: " << why << "\n";
        return false;
      }
      if (IsLeader()) std::cerr << "resuming after episode " << resume->episodes_done << "\n";
    }
    if (!CreateCheckpointDir(args.Get("checkpoint-dir"))) return false;
    hooks->checkpoint_every = every;
    if (IsLeader())
      hooks->checkpoint = [this, write](const Checkpoint& c) {
        std::string err;
        if (!write(file, c, &err)) {
          write_failed = true;
          std::cerr << "\nsafetune train: checkpoint: " << err << "\n";
        }
      };
    return true;
  }
};

// Under mpirun: the ranks' fan-out, and each rank's threads (ThreadsPerRank).
template <typename Hooks>
int FanOutTraining(int workers, Hooks* hooks) {
  hooks->fan_out = ProcessFanOut();
  std::string note;
  const int threads = ThreadsPerRank(workers, &note);
  if (IsLeader() && Ranks() > 1)
    std::cerr << "training on " << Ranks() << " MPI ranks x " << threads << " worker thread(s)"
              << (note.empty() ? "" : "; " + note) << "\n";
  return threads;
}

// The flags both model types' `train` shares, and their binder rows (then the model's own).
struct CommonTrainFlags {
  std::string out;
  int checkpoint_every = 0;
  bool resume = false;
  bool quiet = false;
};
template <typename Options>
std::vector<FlagBinding> WithCommonTrainFlags(Options* o, CommonTrainFlags* flags,
                                              std::vector<FlagBinding> own) {
  std::vector<FlagBinding> rows = {
      BindString("out", &flags->out),
      BindInt("episodes", &o->episodes, {.min = 1}),
      BindInt("seed", &o->seed),
      BindInt("workers", &o->workers, {.min = 1}),
      BindInt("checkpoint-every", &flags->checkpoint_every, {.min = 1}),
      BindBool("resume", &flags->resume),
      BindInt("validate-every", &o->validate_every, {.min = 1}),
      BindBool("quiet", &flags->quiet)};
  rows.insert(rows.end(), std::make_move_iterator(own.begin()), std::make_move_iterator(own.end()));
  return rows;
}

// --q-hidden W,W,...: Q's ReLU widths, each in [1, 256].
bool ParseWidths(const std::string& text, std::vector<int>* widths, std::string* why) {
  widths->clear();
  std::stringstream list(text);
  for (std::string w; std::getline(list, w, ',');) {
    char* end = nullptr;
    const long width = std::strtol(w.c_str(), &end, 10);
    if (w.empty() || *end != '\0' || width < 1 || width > 256) {
      *why = "must be comma-separated widths in [1, 256]";
      return false;
    }
    widths->push_back(static_cast<int>(width));
  }
  if (widths->empty()) {
    *why = "must be comma-separated widths in [1, 256]";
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
  aircraft::AircraftTrainingOptions o;
  CommonTrainFlags flags;
  CommandLine cl("train", "usage: safetune train --model-type aircraft --out FILE [FLAGS]\n\n",
                 kFlags);
  const auto members = [&](const std::string& v, std::string* why) {
    if (ensemble::FromString(v, &o.decision.ensemble.member_kind)) return true;
    *why = "must be mlp or linear";
    return false;
  };
  const auto q_hidden = [&](const std::string& v, std::string* why) {
    return ParseWidths(v, &o.architecture.q_hidden_sizes, why);
  };
  const std::vector<FlagBinding> rows = WithCommonTrainFlags(
      &o, &flags,
      {BindInt("validation-damages", &o.validation_damages, {.min = 1}),
       BindInt("decisions", &o.decisions, {.min = 1}),
       BindInt("held-out", &o.held_out_transitions, {.min = 2}),
       BindInt("candidates", &o.candidate_draws, {.min = 0}), BindWith("members", members),
       BindDouble("lambda1", &o.dqn.lambda1), BindDouble("gamma", &o.dqn.gamma),
       BindDouble("learning-rate", &o.dqn.adam.learning_rate),
       BindDouble("updates-per-episode", &o.updates_per_episode),
       BindDouble("reward-clip", &o.reward_clip), BindWith("q-hidden", q_hidden),
       BindDouble("explore-start", &o.explore_start), BindDouble("explore-end", &o.explore_end)});
  if (const std::optional<int> exit = cl.Parse(argv, rows)) return *exit;
  const ParsedArgs& args = cl.args();
  if (flags.out.empty()) return cl.UsageError("--out is required");
  o.candidates_around_anchor = o.candidate_draws;
  if (std::string why; !o.IsValid(&why)) return cl.UsageError(why);
  if (flags.resume && !args.Has("checkpoint-dir"))
    return cl.UsageError("--resume needs --checkpoint-dir");
  aircraft::AircraftTrainingHooks hooks;
  o.workers = FanOutTraining(o.workers, &hooks);
  const acquisition::AcquisitionNetwork probe(o.architecture);
  CheckpointFiles<aircraft::AircraftTrainingCheckpoint, aircraft::AircraftTrainingHooks> ckpt;
  if (!ckpt.SetUp(
          args, "aircraft_acquisition.ckpt", flags.checkpoint_every,
          [&](const std::filesystem::path& f, std::string* err) {
            return aircraft::ReadAircraftCheckpoint(f, probe.num_parameters(),
                                                    o.architecture.encoder.step_size(), err);
          },
          aircraft::WriteAircraftCheckpoint, &hooks))
    return 1;
  const std::optional<aircraft::AircraftTrainingCheckpoint>& resume = ckpt.resume;
  const bool quiet = flags.quiet || !IsLeader();
  const int resumed_at = resume ? resume->episodes_done : 0;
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
  CbcMilpSolver cbc;
  aircraft::AircraftTrainingSummary summary;
  const std::optional<aircraft::AircraftTrainingResult> result =
      aircraft::TrainAircraftAcquisition(o, hooks, resume ? &*resume : nullptr, cbc, &summary);
  if (!quiet) std::cerr << "\n";
  if (!result) {
    std::cerr << "safetune train: " << summary.BriefReport() << "\n";
    return 1;
  }
  if (!IsLeader()) return 0;
  const nlohmann::json doc =
      aircraft::AircraftArtifactToJson(aircraft::MakeAircraftArtifact(*result, o));
  if (std::string why; !WriteFileAtomically(flags.out, doc.dump() + "\n", &why)) {
    std::cerr << "safetune train: " << why << "\n";
    return 1;
  }
  double best = NAN;
  for (const aircraft::AircraftValidation& val : result->validation)
    if (val.episodes == result->selected_episodes) best = val.gain_pooled;
  std::cerr << "wrote " << flags.out << ": " << result->episodes << " episodes, " << result->updates
            << " updates, " << Clock(result->seconds) << " wall; selected the network of episode "
            << result->selected_episodes << " (validation pooled gain " << best << ")\n";
  return ckpt.write_failed ? 1 : 0;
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
  admets::AdmetsTrainingOptions o;
  std::string model_type;
  CommonTrainFlags flags;
  CommandLine cl("train", "usage: safetune train --model-type admets --out FILE [FLAGS]\n\n",
                 kFlags);
  const auto query_inputs = [&](const std::string& v, std::string* why) {
    const int n = std::atoi(v.c_str());
    if (v == std::to_string(n) && policy::IsMetaQuerySize(n)) {
      o.architecture.query_size = n;
      return true;
    }
    *why = "must be 1, 3 or 5";
    return false;
  };
  const std::vector<FlagBinding> rows = WithCommonTrainFlags(
      &o, &flags,
      {BindString("model-type", &model_type),
       BindInt("validation-rats", &o.validation_rats, {.min = 1}),
       BindDouble("lambda1", &o.dqn.lambda1), BindDouble("gamma", &o.dqn.gamma),
       BindDouble("tau", &o.dqn.tau), BindDouble("learning-rate", &o.dqn.adam.learning_rate),
       BindDouble("updates-per-episode", &o.updates_per_episode),
       BindDouble("reward-floor", &o.reward_floor), BindDouble("huber-delta", &o.dqn.huber_delta),
       BindInt("batch-size", &o.dqn.batch_size, {.min = 1, .max = 4096}),
       BindBool("double-q", &o.dqn.double_q), BindDouble("explore-start", &o.explore_std_start),
       BindDouble("explore-end", &o.explore_std_end),
       BindInt("reward-samples", &o.reward_samples, {.min = 0, .max = 1024}),
       BindWith("query-inputs", query_inputs)});
  if (const std::optional<int> exit = cl.Parse(argv, rows)) return *exit;
  const ParsedArgs& args = cl.args();
  if (model_type != "admets")
    return cl.UsageError("unknown --model-type '" + model_type +
                         "' (train supports: admets, aircraft)");
  if (flags.out.empty()) return cl.UsageError("--out is required");
  if (std::string why; !o.IsValid(&why)) return cl.UsageError(why);
  if (flags.resume && !args.Has("checkpoint-dir"))
    return cl.UsageError("--resume needs --checkpoint-dir");
  admets::TrainingHooks hooks;
  o.workers = FanOutTraining(o.workers, &hooks);
  const acquisition::AcquisitionNetwork probe(o.architecture);
  CheckpointFiles<admets::TrainingCheckpoint, admets::TrainingHooks> ckpt;
  if (!ckpt.SetUp(
          args, "admets_acquisition.ckpt", flags.checkpoint_every,
          [&](const std::filesystem::path& f, std::string* err) {
            return admets::ReadTrainingCheckpoint(f, probe.num_parameters(), err);
          },
          admets::WriteTrainingCheckpoint, &hooks))
    return 1;
  const std::optional<admets::TrainingCheckpoint>& resume = ckpt.resume;
  const bool quiet = flags.quiet || !IsLeader();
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
  admets::TrainingSummary summary;
  const std::optional<admets::TrainingResult> result =
      admets::TrainAdmetsAcquisition(o, hooks, resume ? &*resume : nullptr, &summary);
  if (!quiet) std::cerr << "\n";
  if (!result) {
    std::cerr << "safetune train: " << summary.BriefReport() << "\n";
    return 1;
  }
  if (!IsLeader()) return 0;
  const nlohmann::json doc = admets::AcquisitionArtifactToJson(admets::MakeArtifact(*result, o));
  if (std::string why; !WriteFileAtomically(flags.out, doc.dump() + "\n", &why)) {
    std::cerr << "safetune train: " << why << "\n";
    return 1;
  }
  const admets::ValidationPoint* best = nullptr;
  for (const admets::ValidationPoint& v : result->validation) {
    if (v.episodes == result->selected_episodes) best = &v;
  }
  std::cerr << "wrote " << flags.out << ": " << result->episodes << " episodes, " << result->updates
            << " updates, " << Clock(result->seconds) << " wall; selected the "
            << "network of episode " << result->selected_episodes << " (validation pooled gain "
            << (best ? best->info_gain_pooled : NAN) << ", mean "
            << (best ? best->info_gain_mean : NAN) << "; bao on the same rats: pooled "
            << result->bao_validation.info_gain_pooled << ", mean "
            << result->bao_validation.info_gain_mean << ")\n";
  return ckpt.write_failed ? 1 : 0;
}

}  // namespace safetune::cli
