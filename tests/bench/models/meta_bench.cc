// Meta policy benchmarks (docs/performance/meta.md): one decision of the shipped acquisition
// network — encode the history, fold Z into Q, build and solve the MILP with CBC — on the ADMETS
// 81-point grid with 3 to 18 observations; the same objective by exact enumeration (what training
// uses); and one 15-step training episode (GP refits included).
#include <random>
#include <string>

#include <benchmark/benchmark.h>

#include "engine/policy/meta_policy.h"
#include "models/admets/admets_policies.h"
#include "models/admets/admets_surrogate.h"
#include "models/admets/admets_training.h"
#include "models/admets/synthetic_rat.h"

namespace {

using namespace safetune;

struct Fixture {
  std::shared_ptr<const acquisition::AcquisitionNetwork> net;
  admets::ReplayOptions env;
  Fixture() {
    std::string why;
    const std::optional<admets::AdmetsArtifacts> art =
        admets::LoadAdmetsArtifacts(SAFETUNE_SOURCE_DIR "/models/admets", &why);
    if (art) net = art->acquisition;
  }
};

const Fixture& Shared() {
  static const Fixture f;
  return f;
}

// A history of n observations on a synthetic rat (seeds first, then a walk up the safe range).
policy::History MakeHistory(int n, std::mt19937_64* rng, const admets::SyntheticRat& rat) {
  policy::History h;
  const double seeds[3] = {0.0, 0.5, 1.0};
  for (int k = 0; k < n; ++k) {
    const double a = k < 3 ? seeds[k] : 0.05 * static_cast<double>((k * 7) % 50);
    h.push_back({a, rat.Observe(a, *rng)});
  }
  return h;
}

// The decision state both benchmarks time: n observations on one synthetic rat and its GP.
struct Decision {
  policy::History history;
  admets::AdmetsSurrogate surrogate;
  Decision(const Fixture& f, int n) : surrogate(f.env.space, f.env.surrogate) {
    std::mt19937_64 rng(1);
    const admets::SyntheticRat rat = admets::SampleSyntheticRat(admets::SyntheticRatOptions{}, rng);
    history = MakeHistory(n, &rng, rat);
    surrogate.Update(history, nullptr);
  }
};

// One MetaPolicy::Propose on the decision state of n = state.range(0) observations: the CBC MILP
// (the product's path) or, with `enumerate`, exact enumeration of the same objective (training's
// validation path, MetaPolicy::Options::enumerate).
void RunMetaDecision(benchmark::State& state, bool enumerate) {
  const Fixture& f = Shared();
  if (!f.net) {
    state.SkipWithError("models/admets/acquisition.json missing");
    return;
  }
  const Decision d(f, static_cast<int>(state.range(0)));
  policy::MetaPolicy::Options options;
  options.enumerate = enumerate;
  const policy::MetaPolicy meta(f.net, options);
  const policy::SafetyLimits limits = f.env.limits();
  std::optional<policy::MilpDetails> last;
  for (auto _ : state) {
    const policy::Proposal p =
        meta.Propose(d.history, d.surrogate.model(), limits, policy::ProposeOptions{});
    benchmark::DoNotOptimize(p.setting);
    last = p.milp;
  }
  if (last) {
    state.counters["nodes"] = static_cast<double>(last->nodes);
    state.counters["solver_ms"] = 1e3 * last->solver_seconds;
    state.counters["rows"] = last->rows;
    state.counters["cols"] = last->variables;
    state.counters["binaries"] = last->binaries;
  }
}

void BM_MetaDecisionMilp(benchmark::State& state) { RunMetaDecision(state, false); }
BENCHMARK(BM_MetaDecisionMilp)
    ->Arg(3)
    ->Arg(10)
    ->Arg(18)
    ->Arg(30)
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime();

void BM_MetaDecisionEnumeration(benchmark::State& state) { RunMetaDecision(state, true); }
BENCHMARK(BM_MetaDecisionEnumeration)
    ->Arg(3)
    ->Arg(18)
    ->Unit(benchmark::kMicrosecond)
    ->MeasureProcessCPUTime();

void BM_TrainingEpisode(benchmark::State& state) {
  const Fixture& f = Shared();
  if (!f.net) {
    state.SkipWithError("models/admets/acquisition.json missing");
    return;
  }
  admets::AdmetsTrainingOptions o;
  std::mt19937_64 rng(2);
  std::uint64_t seed = 0;
  for (auto _ : state) {
    const admets::SyntheticRat rat = admets::SampleSyntheticRat(o.rats, rng);
    const admets::EpisodeOutcome e = admets::RunTrainingEpisode(*f.net, rat, o, 0.3, ++seed);
    benchmark::DoNotOptimize(e.info_gain);
  }
}
BENCHMARK(BM_TrainingEpisode)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime();

}  // namespace

BENCHMARK_MAIN();
