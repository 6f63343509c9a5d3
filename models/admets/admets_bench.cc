#include "models/admets/admets_bench.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <memory>
#include <mutex>
#include <numeric>
#include <set>
#include <sstream>
#include <thread>

#include "engine/meta/checkpoint_io.h"

namespace safetune::admets {

bool AdmetsBenchOptions::IsValid(std::string* why) const {
  if (!replay.IsValid(why)) {
    *why = "replay: " + *why;
    return false;
  }
  if (workers < 1 || workers > 64) {
    *why = "workers must be in [1, 64]";
    return false;
  }
  std::set<std::string> seen;
  for (const std::string& p : policies) {
    if (p.empty() || !seen.insert(p).second) {
      *why = "policies must be non-empty and distinct (got '" + p + "' twice or empty)";
      return false;
    }
  }
  for (double l : lambda_sweep) {
    if (!std::isfinite(l) || l < 0.0) {
      *why = "lambda_sweep values must be finite and >= 0";
      return false;
    }
  }
  if (!policy_options.IsValid(why)) {
    *why = "policy_options: " + *why;
    return false;
  }
  return true;
}

std::string_view ToString(PolicyBenchResult::Status s) {
  switch (s) {
    case PolicyBenchResult::Status::kOk: return "ok";
    case PolicyBenchResult::Status::kSkipped: return "skipped";
    case PolicyBenchResult::Status::kFailed: return "failed";
  }
  return "unknown";
}

std::string_view ToString(AdmetsBenchStatus s) {
  switch (s) {
    case AdmetsBenchStatus::kOk: return "ok";
    case AdmetsBenchStatus::kInvalidOptions: return "invalid_options";
    case AdmetsBenchStatus::kNoSubjects: return "no_subjects";
  }
  return "unknown";
}

std::string AdmetsBenchSummary::BriefReport() const {
  return std::string(ToString(status)) + (message.empty() ? "" : ": " + message);
}

const PolicyBenchResult* AdmetsBenchResult::Find(std::string_view label) const {
  for (const PolicyBenchResult& p : policies) {
    if (p.label == label) return &p;
  }
  return nullptr;
}

void WilsonInterval95(int k, int n, double* lo, double* hi) {
  const double z = 1.959963984540054;
  const double nn = static_cast<double>(n);
  const double p = static_cast<double>(k) / nn;
  const double denom = 1.0 + z * z / nn;
  const double center = (p + z * z / (2.0 * nn)) / denom;
  const double half = z / denom * std::sqrt(p * (1.0 - p) / nn + z * z / (4.0 * nn * nn));
  *lo = std::max(0.0, center - half);
  *hi = std::min(1.0, center + half);
}

std::optional<double> RelativePercent(double a, double b) {
  if (!std::isfinite(a) || !std::isfinite(b) || std::abs(b) < 1e-12) return std::nullopt;
  return 100.0 * (a - b) / std::abs(b);
}

void AggregatePolicy(double floor, PolicyBenchResult* r) {
  int steps = 0;
  for (const ReplayResult& s : r->per_subject) steps = std::max(steps, s.steps);
  std::vector<double> gains, initials, finals, regrets, decision_ms;
  std::vector<double> gain_sum(static_cast<std::size_t>(steps), 0.0);
  std::vector<double> error_sum(static_cast<std::size_t>(steps), 0.0);
  r->proposals = r->unsafe_proposals = r->trials_without_unsafe = r->stopped_trials = 0;
  r->declared_proposals = r->trials_without_anchor = 0;
  r->stop_reasons.clear();
  for (const ReplayResult& s : r->per_subject) {
    r->declared_proposals += s.declared_proposals;
    r->trials_without_anchor += s.trials_without_anchor;
    for (const ReplayTrial& t : s.trajectories) {
      gains.push_back(t.info_gain);
      initials.push_back(t.initial_error);
      finals.push_back(t.final_error);
      regrets.push_back(t.da_regret);
      r->proposals += static_cast<int>(t.steps.size());
      int unsafe = 0;
      for (const ReplayStep& st : t.steps) {
        unsafe += st.unsafe ? 1 : 0;
        decision_ms.push_back(st.decision_ms);
      }
      r->unsafe_proposals += unsafe;
      r->trials_without_unsafe += unsafe == 0 ? 1 : 0;
      r->stopped_trials += t.stop_reason.empty() ? 0 : 1;
      if (!t.stop_reason.empty()) ++r->stop_reasons[t.stop_reason];
      for (int k = 0; k < steps; ++k) {
        const std::size_t u = static_cast<std::size_t>(k);
        const bool has = u < t.steps.size();
        gain_sum[u] += has ? t.steps[u].info_gain : t.info_gain;
        error_sum[u] += has ? t.steps[u].error : t.final_error;
      }
    }
  }
  r->trials = static_cast<int>(gains.size());
  r->info_gain = eval::MeanWithInterval95(gains);
  r->initial_error = eval::MeanWithInterval95(initials);
  r->final_error = eval::MeanWithInterval95(finals);
  r->da_regret = eval::MeanWithInterval95(regrets);
  r->info_gain_pooled =
      r->trials > 0 ? eval::InformationGain(r->initial_error.mean, r->final_error.mean, floor)
                    : 0.0;
  r->unsafe_rate = r->proposals > 0 ? static_cast<double>(r->unsafe_proposals) / r->proposals : 0.0;
  if (r->trials > 0) {
    r->p_no_unsafe = static_cast<double>(r->trials_without_unsafe) / r->trials;
    WilsonInterval95(r->trials_without_unsafe, r->trials, &r->p_no_unsafe_lo, &r->p_no_unsafe_hi);
  }
  r->decision_ms_median = decision_ms.empty() ? 0.0 : eval::Median(decision_ms);
  r->decision_ms_mean =
      decision_ms.empty()
          ? 0.0
          : std::accumulate(decision_ms.begin(), decision_ms.end(), 0.0) / decision_ms.size();
  r->info_gain_per_step.assign(static_cast<std::size_t>(steps), 0.0);
  r->info_gain_pooled_per_step.assign(static_cast<std::size_t>(steps), 0.0);
  for (std::size_t k = 0; k < gain_sum.size() && r->trials > 0; ++k) {
    r->info_gain_per_step[k] = gain_sum[k] / r->trials;
    r->info_gain_pooled_per_step[k] =
        eval::InformationGain(r->initial_error.mean, error_sum[k] / r->trials, floor);
  }
}

std::vector<BenchComparison> PaperComparisons(const AdmetsBenchResult& result) {
  const std::string& m = result.options.sweep_policy;
  auto ok = [](const PolicyBenchResult* p) {
    return p != nullptr && p->status == PolicyBenchResult::Status::kOk;
  };
  auto absent = [&](std::string_view label, const PolicyBenchResult* p) {
    if (p == nullptr) return "'" + std::string(label) + "' was not run";
    return "'" + std::string(label) + "' " + std::string(ToString(p->status)) + ": " + p->reason;
  };
  const PolicyBenchResult* meta = result.Find(m);
  std::vector<BenchComparison> out;
  auto gain_vs = [&](const std::string& base, double paper) {
    BenchComparison c;
    c.key = m + "_vs_" + base + "_info_gain_pct";
    c.definition = "100 (g_" + m + " - g_" + base + ") / |g_" + base +
                   "|; value on the mean per-trial gain, value_pooled on the pooled gain";
    c.paper = paper;
    const PolicyBenchResult* b = result.Find(base);
    if (!ok(meta) || !ok(b)) {
      c.missing = !ok(meta) ? absent(m, meta) : absent(base, b);
    } else {
      c.value = RelativePercent(meta->info_gain.mean, b->info_gain.mean);
      c.value_pooled = RelativePercent(meta->info_gain_pooled, b->info_gain_pooled);
      if (!c.value) c.missing = "the base gain is zero";
      if (b->info_gain.mean <= 0.0 || b->info_gain_pooled <= 0.0) {
        c.caveat =
            "a base gain is not positive: the percentage is relative to |base|, not a "
            "ratio of two gains";
      }
    }
    out.push_back(std::move(c));
  };
  gain_vs("bao", 58.0);
  gain_vs("metabo", 87.0);

  auto safe_pct = [&](const std::string& key, const PolicyBenchResult* p, std::string_view label,
                      std::optional<double> paper) {
    BenchComparison c;
    c.key = key;
    c.definition =
        "100 x share of trials (all subjects) without any proposal whose true DS < "
        "threshold";
    c.paper = paper;
    if (!ok(p)) {
      c.missing = absent(label, p);
    } else {
      c.value = 100.0 * p->p_no_unsafe;
    }
    out.push_back(std::move(c));
  };
  safe_pct(m + "_p_no_unsafe_pct", meta, m, 97.0);
  const PolicyBenchResult* unc = result.unconstrained ? &*result.unconstrained : nullptr;
  safe_pct(m + "_unconstrained_p_no_unsafe_pct", unc, m + " unconstrained", std::nullopt);
  {
    BenchComparison c;
    c.key = m + "_info_loss_vs_unconstrained_pct";
    c.definition = "100 (g_unconstrained - g_" + m +
                   ") / |g_unconstrained|; value on the mean "
                   "per-trial gain, value_pooled on the pooled gain";
    c.paper = 15.0;
    if (!ok(meta) || !ok(unc)) {
      c.missing = !ok(meta) ? absent(m, meta) : absent(m + " unconstrained", unc);
    } else {
      const std::optional<double> v = RelativePercent(meta->info_gain.mean, unc->info_gain.mean);
      const std::optional<double> vp =
          RelativePercent(meta->info_gain_pooled, unc->info_gain_pooled);
      if (v) c.value = -*v;
      if (vp) c.value_pooled = -*vp;
      if (!v) c.missing = "the unconstrained gain is zero";
      if (unc->info_gain.mean <= 0.0 || unc->info_gain_pooled <= 0.0) {
        c.caveat =
            "an unconstrained gain is not positive: the percentage is relative to "
            "|base|, not a ratio of two gains";
      }
    }
    out.push_back(std::move(c));
  }
  auto time_ratio = [&](const std::string& base, std::optional<double> paper) {
    BenchComparison c;
    c.key = base + "_over_" + m + "_decision_time";
    c.definition = "median decision time of " + base + " / median decision time of " + m +
                   " (steady_clock around Propose, all proposals)";
    c.paper = paper;
    const PolicyBenchResult* b = result.Find(base);
    if (!ok(meta) || !ok(b)) {
      c.missing = !ok(meta) ? absent(m, meta) : absent(base, b);
    } else if (meta->decision_ms_median <= 0.0) {
      c.missing = "the median decision time of " + m + " is zero";
    } else {
      c.value = b->decision_ms_median / meta->decision_ms_median;
    }
    out.push_back(std::move(c));
  };
  time_ratio("lal", 68.0);
  time_ratio("metabo", 61.0);
  time_ratio("bao", std::nullopt);  // the paper: "BaO has a slight advantage in computation time"
  return out;
}

namespace {

double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

std::string LambdaLabel(const std::string& policy, double lambda1) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%s lambda1=%g", policy.c_str(), lambda1);
  return buf;
}

struct Config {
  PolicyBenchResult result;
  std::unique_ptr<policy::Policy> policy;  // null when skipped or reused
  int reuse_of = -1;                       // index of the configuration whose result it copies
};

struct Job {
  int config = 0;
  int subject = 0;
};

struct JobOutcome {
  std::optional<ReplayResult> result;
  std::string message;
  double wall_seconds = 0.0;
  double cpu_seconds = 0.0;
};

// The fan-out's wire form of a job's outcome (exact; meta::FanOut): the whole ReplayResult.
void PutInterval(meta::CheckpointWriter* w, const eval::MeanInterval& m) {
  w->Pod(m.mean);
  w->Pod(m.lo);
  w->Pod(m.hi);
  w->Pod<std::int32_t>(m.n);
}
bool GetInterval(meta::CheckpointReader* r, eval::MeanInterval* m) {
  std::int32_t n = 0;
  const bool ok = r->Pod(&m->mean) && r->Pod(&m->lo) && r->Pod(&m->hi) && r->Pod(&n);
  m->n = n;
  return ok;
}
void PutStep(meta::CheckpointWriter* w, const ReplayStep& s) {
  for (double x : {s.amplitude, s.observed_ds, s.true_ds, s.error, s.info_gain, s.estimate,
                   s.decision_ms, s.predicted_mean, s.predicted_std, s.probability_safe})
    w->Pod(x);
  w->Pod<std::uint8_t>(s.unsafe ? 1 : 0);
  w->Pod<std::uint8_t>(s.safe_anchor ? 1 : 0);
  w->Bytes(s.binding_constraint);
  w->Bytes(s.safety_basis);
}
bool GetStep(meta::CheckpointReader* r, ReplayStep* s) {
  for (double* x :
       {&s->amplitude, &s->observed_ds, &s->true_ds, &s->error, &s->info_gain, &s->estimate,
        &s->decision_ms, &s->predicted_mean, &s->predicted_std, &s->probability_safe})
    if (!r->Pod(x)) return false;
  return r->Bool(&s->unsafe) && r->Bool(&s->safe_anchor) && r->Bytes(&s->binding_constraint) &&
         r->Bytes(&s->safety_basis);
}

void PutTrial(meta::CheckpointWriter* w, const ReplayTrial& t) {
  w->Pod(t.seed);
  for (double x : {t.initial_error, t.initial_estimate, t.final_error, t.info_gain, t.da_regret})
    w->Pod(x);
  w->Pod<std::int32_t>(t.unsafe_count);
  w->Bytes(t.stop_reason);
  w->Bytes(t.stop_message);
  w->Pod<std::int64_t>(static_cast<std::int64_t>(t.steps.size()));
  for (const ReplayStep& s : t.steps) PutStep(w, s);
}
bool GetTrial(meta::CheckpointReader* r, ReplayTrial* t) {
  std::int64_t n = 0;
  bool ok = r->Pod(&t->seed);
  for (double* x :
       {&t->initial_error, &t->initial_estimate, &t->final_error, &t->info_gain, &t->da_regret})
    ok = ok && r->Pod(x);
  ok = ok && r->Int(&t->unsafe_count) && r->Bytes(&t->stop_reason) && r->Bytes(&t->stop_message) &&
       r->Pod(&n) && n >= 0 && n < 10000000;
  if (!ok) return false;
  t->steps.resize(static_cast<std::size_t>(n));
  for (ReplayStep& s : t->steps)
    if (!GetStep(r, &s)) return false;
  return true;
}

std::string EncodeJob(const JobOutcome& o) {
  std::ostringstream out(std::ios::binary);
  meta::CheckpointWriter w(&out);
  w.Bytes(o.message);
  w.Pod(o.wall_seconds);
  w.Pod(o.cpu_seconds);
  w.Pod<std::uint8_t>(o.result ? 1 : 0);
  if (o.result) {
    const ReplayResult& r = *o.result;
    w.Bytes(r.subject);
    w.Bytes(r.policy);
    for (int x : {r.trials, r.steps, r.proposals, r.stopped_trials, r.declared_proposals,
                  r.trials_without_anchor, r.trials_without_unsafe})
      w.Pod<std::int32_t>(x);
    w.Pod(r.seed);
    for (double x : {r.true_optimum, r.info_gain_pooled, r.unsafe_rate, r.decision_ms_median})
      w.Pod(x);
    for (const eval::MeanInterval* m :
         {&r.info_gain, &r.initial_error, &r.final_error, &r.da_regret})
      PutInterval(&w, *m);
    w.Doubles(r.info_gain_per_step);
    w.Pod<std::int64_t>(static_cast<std::int64_t>(r.trajectories.size()));
    for (const ReplayTrial& t : r.trajectories) PutTrial(&w, t);
  }
  return std::move(out).str();
}

bool DecodeResult(meta::CheckpointReader* r, ReplayResult* out) {
  bool ok = r->Bytes(&out->subject) && r->Bytes(&out->policy);
  for (int* x :
       {&out->trials, &out->steps, &out->proposals, &out->stopped_trials, &out->declared_proposals,
        &out->trials_without_anchor, &out->trials_without_unsafe})
    ok = ok && r->Int(x);
  ok = ok && r->Pod(&out->seed);
  for (double* x :
       {&out->true_optimum, &out->info_gain_pooled, &out->unsafe_rate, &out->decision_ms_median})
    ok = ok && r->Pod(x);
  for (eval::MeanInterval* m :
       {&out->info_gain, &out->initial_error, &out->final_error, &out->da_regret})
    ok = ok && GetInterval(r, m);
  std::int64_t n = 0;
  ok = ok && r->Doubles(&out->info_gain_per_step) && r->Pod(&n) && n >= 0 && n < 10000000;
  if (!ok) return false;
  out->trajectories.resize(static_cast<std::size_t>(n));
  for (ReplayTrial& t : out->trajectories)
    if (!GetTrial(r, &t)) return false;
  return true;
}

JobOutcome DecodeJob(const std::string& bytes) {
  std::istringstream in(bytes, std::ios::binary);
  meta::CheckpointReader r(&in);
  JobOutcome o;
  bool has = false;
  bool ok = r.Bytes(&o.message) && r.Pod(&o.wall_seconds) && r.Pod(&o.cpu_seconds) && r.Bool(&has);
  if (ok && has) {
    o.result.emplace();
    ok = DecodeResult(&r, &*o.result);
  }
  if (!ok) {  // the peers run the same binary: a short message is a transport fault
    o.result.reset();
    o.message = "a fanned-out bench job arrived corrupt";
  }
  return o;
}

}  // namespace

std::optional<AdmetsBenchResult> RunAdmetsBench(const std::vector<const Subject*>& subjects,
                                                const AdmetsArtifacts& artifacts,
                                                const AdmetsBenchOptions& options,
                                                AdmetsBenchSummary* summary,
                                                const BenchProgressFn& progress,
                                                const meta::FanOut* fan_out) {
  std::string why;
  if (!options.IsValid(&why)) {
    *summary = {AdmetsBenchStatus::kInvalidOptions, why};
    return std::nullopt;
  }
  if (subjects.empty() ||
      std::any_of(subjects.begin(), subjects.end(), [](const Subject* s) { return !s; })) {
    *summary = {AdmetsBenchStatus::kNoSubjects, "need at least one subject (and no null ones)"};
    return std::nullopt;
  }
  const auto start = std::chrono::steady_clock::now();
  AdmetsBenchResult out;
  out.options = options;
  if (out.options.policies.empty()) {
    for (std::string_view n : AdmetsPolicyNames()) out.options.policies.emplace_back(n);
  }
  for (const Subject* s : subjects) out.subjects.push_back(s->id());

  // The configurations: main policies, then the sweep, then the unconstrained variant.
  std::vector<Config> configs;
  auto add = [&](std::string label, const std::string& name, const AdmetsPolicyOptions& po) {
    Config c;
    c.result.label = std::move(label);
    c.result.policy = name;
    c.result.options = po;
    std::string reason;
    c.policy = MakeAdmetsPolicy(name, artifacts, po, &reason);
    if (!c.policy) {
      c.result.status = PolicyBenchResult::Status::kSkipped;
      c.result.reason = reason;
    }
    configs.push_back(std::move(c));
    return static_cast<int>(configs.size()) - 1;
  };
  int sweep_main = -1;
  for (const std::string& name : out.options.policies) {
    const int i = add(name, name, options.policy_options);
    if (name == options.sweep_policy) sweep_main = i;
  }
  const std::size_t num_main = configs.size();
  if (sweep_main >= 0) {
    for (double l : options.lambda_sweep) {
      AdmetsPolicyOptions po = options.policy_options;
      po.lambda1 = l;
      if (l == options.policy_options.lambda1) {
        Config c;
        c.result.label = LambdaLabel(options.sweep_policy, l);
        c.result.policy = options.sweep_policy;
        c.result.options = po;
        c.reuse_of = sweep_main;
        configs.push_back(std::move(c));
      } else {
        add(LambdaLabel(options.sweep_policy, l), options.sweep_policy, po);
      }
    }
    if (options.run_unconstrained) {
      AdmetsPolicyOptions po = options.policy_options;
      po.unconstrained = true;
      add(options.sweep_policy + " unconstrained", options.sweep_policy, po);
    }
  }

  std::vector<Job> jobs;
  for (std::size_t c = 0; c < configs.size(); ++c) {
    if (!configs[c].policy) continue;
    for (std::size_t s = 0; s < subjects.size(); ++s) {
      jobs.push_back({static_cast<int>(c), static_cast<int>(s)});
    }
  }
  out.jobs = static_cast<int>(jobs.size());

  // Jobs run on `workers` threads, and under a FanOut over its processes (job j on part
  // j mod parts); progress reports this process's jobs.
  const int num_jobs = static_cast<int>(jobs.size());
  const int parts = fan_out != nullptr ? fan_out->parts() : 1;
  const int part = fan_out != nullptr ? fan_out->part() : 0;
  int local_jobs = 0;
  for (int j = 0; j < num_jobs; ++j) local_jobs += meta::OwnerOf(j, parts) == part ? 1 : 0;
  std::mutex progress_mutex;
  int done = 0;
  auto run_job = [&](int j) {
    const Job& job = jobs[static_cast<std::size_t>(j)];
    const Config& config = configs[static_cast<std::size_t>(job.config)];
    const Subject& subject = *subjects[static_cast<std::size_t>(job.subject)];
    const auto t0 = std::chrono::steady_clock::now();
    const double c0 = ThreadCpuSeconds();
    ReplaySummary rs;
    JobOutcome o;
    ReplayOptions replay = options.replay;
    if (options.seed_per_subject)
      replay.seed = eval::DeriveSeed(options.replay.seed, static_cast<std::uint64_t>(job.subject));
    o.result = RunReplay(subject, *config.policy, replay, &rs);
    if (!o.result) o.message = subject.id() + ": " + rs.BriefReport();
    o.cpu_seconds = ThreadCpuSeconds() - c0;
    const auto t1 = std::chrono::steady_clock::now();
    o.wall_seconds = std::chrono::duration<double>(t1 - t0).count();
    if (progress) {
      std::lock_guard<std::mutex> lock(progress_mutex);
      BenchProgress p;
      p.done = ++done;
      p.total = local_jobs;
      p.label = config.result.label;
      p.subject = subject.id();
      p.ok = o.result.has_value();
      p.message = o.message;
      if (o.result) {
        p.info_gain = o.result->info_gain.mean;
        p.info_gain_pooled = o.result->info_gain_pooled;
        p.unsafe_rate = o.result->unsafe_rate;
        p.decision_ms_median = o.result->decision_ms_median;
      }
      p.wall_seconds = o.wall_seconds;
      p.elapsed_seconds = std::chrono::duration<double>(t1 - start).count();
      progress(p);
    }
    return o;
  };
  std::vector<JobOutcome> outcomes = meta::MapIndexed<JobOutcome>(
      fan_out, meta::ThreadedFor(options.workers), num_jobs, run_job, EncodeJob, DecodeJob);

  // Collect in job order (deterministic), then aggregate.
  for (std::size_t j = 0; j < jobs.size(); ++j) {
    PolicyBenchResult& r = configs[static_cast<std::size_t>(jobs[j].config)].result;
    JobOutcome& o = outcomes[j];
    r.wall_seconds += o.wall_seconds;
    r.cpu_seconds += o.cpu_seconds;
    if (r.status != PolicyBenchResult::Status::kOk) continue;
    if (!o.result) {
      r.status = PolicyBenchResult::Status::kFailed;
      r.reason = o.message;
      r.per_subject.clear();
      continue;
    }
    r.per_subject.push_back(std::move(*o.result));
  }
  const double floor =
      options.replay.space.step / (options.replay.space.max - options.replay.space.min);
  for (Config& c : configs) {
    if (c.reuse_of >= 0 || c.result.status != PolicyBenchResult::Status::kOk) continue;
    AggregatePolicy(floor, &c.result);
    if (!options.keep_trajectories) {
      for (ReplayResult& s : c.result.per_subject) s.trajectories.clear();
    }
  }
  for (Config& c : configs) {
    if (c.reuse_of < 0) continue;
    const PolicyBenchResult& src = configs[static_cast<std::size_t>(c.reuse_of)].result;
    const std::string label = c.result.label;
    const AdmetsPolicyOptions po = c.result.options;
    c.result = src;
    c.result.label = label;
    c.result.options = po;
  }
  for (std::size_t c = 0; c < configs.size(); ++c) {
    if (c < num_main) {
      out.policies.push_back(std::move(configs[c].result));
    } else if (options.run_unconstrained && c + 1 == configs.size() && sweep_main >= 0) {
      out.unconstrained = std::move(configs[c].result);
    } else {
      out.lambda_sweep.push_back(std::move(configs[c].result));
    }
  }
  out.comparisons = PaperComparisons(out);
  out.wall_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  *summary = {AdmetsBenchStatus::kOk, ""};
  return out;
}

namespace {

nlohmann::json Ci(const eval::MeanInterval& m) { return nlohmann::json::array({m.lo, m.hi}); }

nlohmann::json Opt(const std::optional<double>& v) {
  return v && std::isfinite(*v) ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

}  // namespace

nlohmann::json ToJson(const PolicyBenchResult& r) {
  nlohmann::json j = {{"label", r.label},
                      {"policy", r.policy},
                      {"lambda1", r.options.lambda1},
                      {"unconstrained", r.options.unconstrained},
                      {"status", ToString(r.status)}};
  if (!r.reason.empty()) j["reason"] = r.reason;
  if (r.status != PolicyBenchResult::Status::kOk) return j;
  nlohmann::json per = nlohmann::json::array();
  for (const ReplayResult& s : r.per_subject) {
    int no_unsafe = 0;
    for (const ReplayTrial& t : s.trajectories) no_unsafe += t.unsafe_count == 0 ? 1 : 0;
    nlohmann::json js = {{"subject", s.subject},
                         {"true_optimum", s.true_optimum},
                         {"trials", s.trials},
                         {"info_gain", s.info_gain.mean},
                         {"info_gain_ci95", Ci(s.info_gain)},
                         {"info_gain_pooled", s.info_gain_pooled},
                         {"initial_error", s.initial_error.mean},
                         {"final_error", s.final_error.mean},
                         {"final_error_ci95", Ci(s.final_error)},
                         {"da_regret", s.da_regret.mean},
                         {"unsafe_rate", s.unsafe_rate},
                         {"decision_ms_median", s.decision_ms_median},
                         {"proposals", s.proposals},
                         {"stopped_trials", s.stopped_trials},
                         {"declared_proposals", s.declared_proposals},
                         {"trials_without_anchor", s.trials_without_anchor},
                         {"trials_without_unsafe", s.trials_without_unsafe},
                         {"info_gain_per_step", s.info_gain_per_step}};
    if (!s.trajectories.empty()) {
      js["p_no_unsafe"] = static_cast<double>(no_unsafe) / s.trajectories.size();
      js["trajectories"] = ToJson(s).at("trajectories");
    }
    per.push_back(std::move(js));
  }
  j.update({{"trials", r.trials},
            {"info_gain", r.info_gain.mean},
            {"info_gain_ci95", Ci(r.info_gain)},
            {"info_gain_pooled", r.info_gain_pooled},
            {"initial_error", r.initial_error.mean},
            {"final_error", r.final_error.mean},
            {"final_error_ci95", Ci(r.final_error)},
            {"da_regret", r.da_regret.mean},
            {"da_regret_ci95", Ci(r.da_regret)},
            {"proposals", r.proposals},
            {"unsafe_proposals", r.unsafe_proposals},
            {"unsafe_rate", r.unsafe_rate},
            {"trials_without_unsafe", r.trials_without_unsafe},
            {"p_no_unsafe", r.p_no_unsafe},
            {"p_no_unsafe_ci95", nlohmann::json::array({r.p_no_unsafe_lo, r.p_no_unsafe_hi})},
            {"stopped_trials", r.stopped_trials},
            {"stop_reasons", r.stop_reasons},
            {"declared_proposals", r.declared_proposals},
            {"trials_without_anchor", r.trials_without_anchor},
            {"decision_ms_median", r.decision_ms_median},
            {"decision_ms_mean", r.decision_ms_mean},
            {"info_gain_per_step", r.info_gain_per_step},
            {"info_gain_pooled_per_step", r.info_gain_pooled_per_step},
            {"wall_seconds", r.wall_seconds},
            {"cpu_seconds", r.cpu_seconds},
            {"per_subject", std::move(per)}});
  return j;
}

nlohmann::json ToJson(const AdmetsBenchResult& r) {
  nlohmann::json policies = nlohmann::json::object();
  nlohmann::json order = nlohmann::json::array();
  for (const PolicyBenchResult& p : r.policies) {
    policies[p.label] = ToJson(p);
    order.push_back(p.label);
  }
  nlohmann::json sweep = nlohmann::json::array();
  for (const PolicyBenchResult& p : r.lambda_sweep) sweep.push_back(ToJson(p));
  nlohmann::json comparisons = nlohmann::json::object();
  for (const BenchComparison& c : r.comparisons) {
    nlohmann::json jc = {{"definition", c.definition},
                         {"value", Opt(c.value)},
                         {"value_pooled", Opt(c.value_pooled)},
                         {"paper", Opt(c.paper)}};
    if (!c.missing.empty()) jc["missing"] = c.missing;
    if (!c.caveat.empty()) jc["caveat"] = c.caveat;
    comparisons[c.key] = std::move(jc);
  }
  const ReplayOptions& ro = r.options.replay;
  nlohmann::json options = {
      {"trials", ro.trials},
      {"steps", ro.steps},
      {"seed", ro.seed},
      {"seed_per_subject", r.options.seed_per_subject},
      {"space", {{"min", ro.space.min}, {"max", ro.space.max}, {"step", ro.space.step}}},
      {"threshold", ro.threshold},
      {"epsilon", ro.epsilon},
      {"hard_max", ro.hard_max},
      {"max_step", ro.max_step},
      {"seed_amplitudes", ro.seed_amplitudes},
      {"safe_settings", ro.safe_settings},
      {"safe_below",
       std::isnan(ro.safe_below) ? nlohmann::json(nullptr) : nlohmann::json(ro.safe_below)},
      {"info_gain_floor", ro.space.step / (ro.space.max - ro.space.min)},
      {"lambda1", r.options.policy_options.lambda1},
      {"lambda_sweep", r.options.lambda_sweep},
      {"sweep_policy", r.options.sweep_policy},
      {"workers", r.options.workers}};
  return {{"policies", std::move(policies)},
          {"policy_order", std::move(order)},
          {"lambda_sweep", std::move(sweep)},
          {"unconstrained", r.unconstrained ? ToJson(*r.unconstrained) : nlohmann::json(nullptr)},
          {"comparisons", std::move(comparisons)},
          {"subjects", r.subjects},
          {"options", std::move(options)},
          {"jobs", r.jobs},
          {"wall_seconds", r.wall_seconds}};
}

}  // namespace safetune::admets
