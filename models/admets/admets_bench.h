// The paper's ADMETS evaluation (§5, Fig. 3 a–c): every policy on every subject, many seeded
// trials, aggregated the way the paper states its headline numbers.
//
// A bench is a list of *configurations* (a factory policy name plus AdmetsPolicyOptions): every
// name of AdmetsPolicyNames() (or a chosen subset) with the default options, a λ1 sweep of the
// meta policy, and meta without the chance constraint ("unconstrained"). Each configuration is
// replayed (admets::RunReplay) on every subject with the same ReplayOptions — in particular the
// same base seed, so the trials of different policies on one subject see the same seed
// observations and noise streams (common random numbers), and every cell equals
// `safetune replay --subject S --policy P --seed <seed>`. The (configuration, subject) jobs run on
// `workers` threads; results are stored by job index, so everything except the wall-clock
// timings is identical for any worker count.
//
// A configuration whose policy the factory refuses (artifact absent, unknown name) is reported
// as skipped with the factory's reason; one whose replay fails is reported as failed with the
// replay's message. Neither stops the others.
//
// Aggregates per configuration, over all trials of all subjects (each subject weighs the same,
// as every subject runs the same number of trials):
//   info_gain          mean of the per-trial gains (e_0 − e_M)/max(e_0, floor), 95% Student-t CI
//   info_gain_pooled   1 − mean(e_M)/max(mean(e_0), floor): the gain of the pooled errors
//   final_error, da_regret   means with 95% CI
//   unsafe_rate        unsafe proposals / proposals (true mean DS < threshold)
//   p_no_unsafe        share of trials without any unsafe proposal, Wilson 95% interval (the
//                      paper's "97% likelihood that seizures will not occur" is per trial)
//   decision_ms_median over every proposal (steady_clock around Policy::Propose)
//   info_gain_per_step mean per-trial gain after step t (a stopped trial carries its last value)
//
//   std::vector<const Subject*> rats = {&twin052, &twin055};
//   AdmetsBenchOptions o;          // 30 trials x 15 steps, seed 0, every factory policy
//   AdmetsBenchSummary s;
//   std::optional<AdmetsBenchResult> r = RunAdmetsBench(rats, artifacts, o, &s, nullptr);
//   std::cout << ToJson(*r).dump() << "\n";
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/eval/metrics.h"
#include "engine/meta/fan_out.h"
#include "models/admets/admets_policies.h"
#include "models/admets/admets_replay.h"
#include "models/admets/subject.h"

namespace safetune::admets {

struct AdmetsBenchOptions {
  ReplayOptions replay;  // trials, steps, seed, limits: the same for every job
  // false: every subject replays with replay.seed, so trial i of every subject and policy sees
  // the same noise stream (common random numbers; each cell equals `safetune replay --seed S`).
  // true: subject k replays with DeriveSeed(replay.seed, k) — still common across policies, but
  // independent across subjects. Needed for a population of many subjects with few trials each:
  // with shared streams the population's noise has only `trials` independent draws (on 512
  // synthetic rats × 4 trials, BaO's unsafe share was 4.5 % on trial 0's stream and 9.4 % over the
  // four, docs/results.md).
  bool seed_per_subject = false;
  std::vector<std::string> policies;   // factory names; empty: every AdmetsPolicyNames()
  AdmetsPolicyOptions policy_options;  // for every policy of `policies` (meta's default λ1)
  // The λ1 values the sweep policy is replayed with (empty: no sweep). The sweep and the
  // unconstrained variant run only when sweep_policy is among the selected policies and its
  // factory accepts it. A value equal to policy_options.lambda1 reuses the main run.
  std::vector<double> lambda_sweep = {0.0, 0.1, 0.3, 1.0, 3.0, 10.0};
  std::string sweep_policy = "meta";  // whose λ1 is swept, and whose unconstrained variant runs
  bool run_unconstrained = true;      // sweep_policy with AdmetsPolicyOptions::unconstrained
  int workers = 2;                    // threads, in [1, 64]
  bool keep_trajectories = false;     // keep every step in per_subject (large)
  bool IsValid(std::string* why) const;
};

// One configuration's outcome. Aggregates are meaningful only when status == kOk.
struct PolicyBenchResult {
  enum class Status { kOk = 0, kSkipped = 1, kFailed = 2 };
  std::string label;   // "bao", "meta", "meta lambda1=0.3", "meta unconstrained"
  std::string policy;  // the factory name
  AdmetsPolicyOptions options;
  Status status = Status::kOk;
  std::string reason;  // why skipped or failed

  std::vector<ReplayResult> per_subject;  // in subject order
  int trials = 0;                         // over all subjects
  eval::MeanInterval info_gain;
  double info_gain_pooled = 0.0;
  eval::MeanInterval initial_error;
  eval::MeanInterval final_error;
  eval::MeanInterval da_regret;
  int proposals = 0;
  int unsafe_proposals = 0;
  double unsafe_rate = 0.0;
  int trials_without_unsafe = 0;
  double p_no_unsafe = 0.0, p_no_unsafe_lo = 0.0, p_no_unsafe_hi = 0.0;  // Wilson 95%
  int stopped_trials = 0;
  std::map<std::string, int> stop_reasons;  // reason code of the stopping proposal -> trials
  int declared_proposals = 0;               // proposals at a declared-safe setting
  int trials_without_anchor = 0;            // trials with a proposal made without a safe anchor
  double decision_ms_median = 0.0;
  double decision_ms_mean = 0.0;
  std::vector<double> info_gain_per_step;         // steps entries, mean per-trial gain
  std::vector<double> info_gain_pooled_per_step;  // steps entries, 1 − mean(e_t)/mean(e_0)
  double wall_seconds = 0.0;                      // sum over its jobs (loaded-machine wall clock)
  double cpu_seconds = 0.0;                       // sum over its jobs, thread CPU time
};
std::string_view ToString(PolicyBenchResult::Status s);

// A derived headline number next to the paper's.
struct BenchComparison {
  std::string key;                     // e.g. "meta_vs_bao_info_gain_pct"
  std::string definition;              // one sentence
  std::optional<double> value;         // on the mean per-trial gain (or the quantity itself)
  std::optional<double> value_pooled;  // on the pooled gain, where that applies
  std::optional<double> paper;         // the paper's number, same units (absent: none stated)
  std::string missing;                 // why value is absent (a configuration skipped, zero base)
  std::string caveat;                  // set when a base gain is not positive: the percentage is
                                       // then relative to |base| and not a ratio of two gains
};

struct AdmetsBenchResult {
  AdmetsBenchOptions options;
  std::vector<std::string> subjects;
  std::vector<PolicyBenchResult> policies;      // in the order of options.policies
  std::vector<PolicyBenchResult> lambda_sweep;  // in options.lambda_sweep order
  std::optional<PolicyBenchResult> unconstrained;
  std::vector<BenchComparison> comparisons;
  double wall_seconds = 0.0;
  int jobs = 0;
  // The configuration named `label` among policies (nullptr if none).
  const PolicyBenchResult* Find(std::string_view label) const;
};

enum class AdmetsBenchStatus { kOk = 0, kInvalidOptions = 1, kNoSubjects = 2 };
std::string_view ToString(AdmetsBenchStatus s);

struct AdmetsBenchSummary {
  AdmetsBenchStatus status = AdmetsBenchStatus::kOk;
  std::string message;
  bool IsUsable() const { return status == AdmetsBenchStatus::kOk; }
  std::string BriefReport() const;
};

// Reported once per finished job, serialized (never two calls at once), from a worker thread.
struct BenchProgress {
  int done = 0;
  int total = 0;
  std::string label;
  std::string subject;
  bool ok = true;
  std::string message;  // the replay's failure, when !ok
  double info_gain = 0.0, info_gain_pooled = 0.0, unsafe_rate = 0.0, decision_ms_median = 0.0;
  double wall_seconds = 0.0;     // this job
  double elapsed_seconds = 0.0;  // since the bench started
};
using BenchProgressFn = std::function<void(const BenchProgress&)>;

// Runs the bench. nullopt (and *summary) for invalid options or no subjects; skipped or failed
// configurations are part of a usable result. Subjects are borrowed for the call. With a
// fan_out, the (configuration, subject) jobs are spread over its processes (job j on part
// j mod parts, engine/meta/fan_out.h); every process returns the same result, bit-identical to
// the one-process run but for the timings, and `progress` sees this process's jobs only.
std::optional<AdmetsBenchResult> RunAdmetsBench(const std::vector<const Subject*>& subjects,
                                                const AdmetsArtifacts& artifacts,
                                                const AdmetsBenchOptions& options,
                                                AdmetsBenchSummary* summary,
                                                const BenchProgressFn& progress,
                                                const meta::FanOut* fan_out = nullptr);

// ---- the aggregation, exposed for tests ----

// Fills the aggregates of `r` from r.per_subject (trajectories required). `floor` is the
// information-gain denominator floor (one grid step over the range).
void AggregatePolicy(double floor, PolicyBenchResult* r);
// Wilson score 95% interval for k successes of n (n > 0).
void WilsonInterval95(int k, int n, double* lo, double* hi);
// 100 · (a − b) / |b|; nullopt when |b| < 1e-12 or either is not finite.
std::optional<double> RelativePercent(double a, double b);
// The paper's headline comparisons from result.policies and result.unconstrained.
std::vector<BenchComparison> PaperComparisons(const AdmetsBenchResult& result);

// {"policies": {label: {...}}, "policy_order": [...], "lambda_sweep": [...], "unconstrained":
//  {...} | null, "comparisons": {key: {...}}, "subjects", "options", "wall_seconds", "jobs"}.
// Every number is finite (a skipped configuration carries only status and reason).
nlohmann::json ToJson(const AdmetsBenchResult& r);
nlohmann::json ToJson(const PolicyBenchResult& r);

}  // namespace safetune::admets
