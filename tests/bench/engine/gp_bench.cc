// GP speed on the ADMETS decision path (issue 3 targets):
//   MAP fit + posterior on an 81-point grid, n = 30:   ≤ 1 ms
//   rank-one update + posterior on 81 points, n = 30:  ≤ 20 µs
// Each iteration starts from a copy of a GP holding 29 observations (fitted, as the previous
// decision left it) and adds the 30th, so the fit is a genuine warm start rather than a refit of
// already-optimal hyperparameters. BM_GpCopyBaseline measures the copy alone.
#include <algorithm>
#include <cmath>
#include <random>

#include <benchmark/benchmark.h>

#include "engine/gp/gaussian_process.h"
#include "engine/gp/grid_predictor.h"
#include "engine/gp/marginal_likelihood.h"

namespace safetune::gp {
namespace {

// A synthetic rat (algorithm.md §5): DS(a) = d0 − (d0 − d∞)·sigmoid((a − a_thr)/w) + N(0, 0.3²),
// clipped to [−1, 1]; amplitudes uniform on [0, 4] V.
struct AdmetsData {
  Eigen::MatrixXd x;
  Eigen::VectorXd y;
};

AdmetsData MakeData(int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> amp(0.0, 4.0);
  std::normal_distribution<double> noise(0.0, 0.3);
  const double d0 = 0.6, dinf = -0.3, a_thr = 2.4, w = 0.5;
  AdmetsData data{Eigen::MatrixXd(n, 1), Eigen::VectorXd(n)};
  for (int i = 0; i < n; ++i) {
    const double a = amp(rng);
    const double ds = d0 - (d0 - dinf) / (1.0 + std::exp(-(a - a_thr) / w)) + noise(rng);
    data.x(i, 0) = a;
    data.y[i] = std::clamp(ds, -1.0, 1.0);
  }
  return data;
}

const Eigen::MatrixXd& Grid() {
  static const Eigen::MatrixXd grid = Eigen::VectorXd::LinSpaced(81, 0.0, 4.0);
  return grid;
}

// The state the previous decision left: 29 observations, fitted hyperparameters.
GaussianProcess PreviousDecision(const AdmetsData& data, bool fitted) {
  GaussianProcess gp(AdmetsGpOptions());
  gp.SetData(data.x.topRows(29), data.y.head(29));
  if (fitted) gp.Fit(FitOptions{});
  return gp;
}

void BM_GpFitWarmAndPredict81(benchmark::State& state) {
  const AdmetsData data = MakeData(30, 1);
  const GaussianProcess previous = PreviousDecision(data, /*fitted=*/true);
  FitOptions options;
  options.num_starts = static_cast<int>(state.range(0));
  int iterations = 0, evaluations = 0, converged = 0;
  for (auto _ : state) {
    GaussianProcess gp = previous;
    gp.AddObservation(data.x.row(29).transpose(), data.y[29]);
    const FitSummary fit = gp.Fit(options);
    const Posterior p = gp.Predict(Grid());
    benchmark::DoNotOptimize(p.mean.data());
    iterations += fit.iterations;
    evaluations += fit.function_evaluations;
    converged += fit.status == FitStatus::kConverged ? 1 : 0;
  }
  const double runs = static_cast<double>(state.iterations());
  state.counters["lbfgs_iters"] = iterations / runs;
  state.counters["evals"] = evaluations / runs;
  state.counters["converged"] = converged / runs;
}
BENCHMARK(BM_GpFitWarmAndPredict81)->Arg(1)->Arg(3)->Unit(benchmark::kMicrosecond);

// Cold start: 30 observations, hyperparameters at the prior means (a new session's first fit).
void BM_GpFitColdAndPredict81(benchmark::State& state) {
  const AdmetsData data = MakeData(30, 1);
  GaussianProcess fresh(AdmetsGpOptions());
  fresh.SetData(data.x, data.y);
  FitOptions options;
  options.num_starts = static_cast<int>(state.range(0));
  int iterations = 0;
  for (auto _ : state) {
    GaussianProcess gp = fresh;
    const FitSummary fit = gp.Fit(options);
    const Posterior p = gp.Predict(Grid());
    benchmark::DoNotOptimize(p.mean.data());
    iterations += fit.iterations;
  }
  state.counters["lbfgs_iters"] = iterations / static_cast<double>(state.iterations());
}
BENCHMARK(BM_GpFitColdAndPredict81)->Arg(1)->Arg(3)->Unit(benchmark::kMicrosecond);

void BM_GpRankOneAndPredict81(benchmark::State& state) {
  const AdmetsData data = MakeData(30, 1);
  const GaussianProcess previous = PreviousDecision(data, /*fitted=*/true);
  for (auto _ : state) {
    GaussianProcess gp = previous;
    gp.AddObservation(data.x.row(29).transpose(), data.y[29]);
    const Posterior p = gp.Predict(Grid());
    benchmark::DoNotOptimize(p.mean.data());
  }
}
BENCHMARK(BM_GpRankOneAndPredict81)->Unit(benchmark::kMicrosecond);

// The incremental step alone: a GP and a predictor both synced at 29 observations are copied
// (outside the timed region via a pool), then one observation is appended and the predictor
// updated.
void BM_GpRankOneAndGridUpdate81(benchmark::State& state) {
  const AdmetsData data = MakeData(30, 1);
  const GaussianProcess previous = PreviousDecision(data, /*fitted=*/true);
  constexpr int kPool = 256;
  std::vector<GaussianProcess> gps;
  std::vector<GridPredictor> predictors;
  auto refill = [&] {
    gps.assign(kPool, previous);
    predictors.assign(kPool, GridPredictor(Grid()));
    for (int i = 0; i < kPool; ++i) predictors[i].Update(gps[i]);
  };
  refill();
  int used = 0;
  for (auto _ : state) {
    if (used == kPool) {
      state.PauseTiming();
      refill();
      used = 0;
      state.ResumeTiming();
    }
    gps[used].AddObservation(data.x.row(29).transpose(), data.y[29]);
    const Posterior& p = predictors[used].Update(gps[used]);
    benchmark::DoNotOptimize(p.mean.data());
    ++used;
  }
}
BENCHMARK(BM_GpRankOneAndGridUpdate81)->Unit(benchmark::kMicrosecond);

// Same pool trick for the plain path, so the two are comparable without the copy.
void BM_GpRankOneAndPredict81NoCopy(benchmark::State& state) {
  const AdmetsData data = MakeData(30, 1);
  const GaussianProcess previous = PreviousDecision(data, /*fitted=*/true);
  constexpr int kPool = 256;
  std::vector<GaussianProcess> gps(kPool, previous);
  int used = 0;
  for (auto _ : state) {
    if (used == kPool) {
      state.PauseTiming();
      gps.assign(kPool, previous);
      used = 0;
      state.ResumeTiming();
    }
    gps[used].AddObservation(data.x.row(29).transpose(), data.y[29]);
    const Posterior p = gps[used].Predict(Grid());
    benchmark::DoNotOptimize(p.mean.data());
    ++used;
  }
}
BENCHMARK(BM_GpRankOneAndPredict81NoCopy)->Unit(benchmark::kMicrosecond);

void BM_GpCopyBaseline(benchmark::State& state) {
  const AdmetsData data = MakeData(30, 1);
  const GaussianProcess previous = PreviousDecision(data, /*fitted=*/true);
  for (auto _ : state) {
    GaussianProcess gp = previous;
    benchmark::DoNotOptimize(&gp);
  }
}
BENCHMARK(BM_GpCopyBaseline)->Unit(benchmark::kMicrosecond);

void BM_GpPredict81(benchmark::State& state) {
  const AdmetsData data = MakeData(30, 1);
  GaussianProcess gp(AdmetsGpOptions());
  gp.SetData(data.x, data.y);
  for (auto _ : state) {
    const Posterior p = gp.Predict(Grid());
    benchmark::DoNotOptimize(p.mean.data());
  }
}
BENCHMARK(BM_GpPredict81)->Unit(benchmark::kMicrosecond);

void BM_GpLogMarginalLikelihoodAndGradient(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const AdmetsData data = MakeData(n, 2);
  MarginalLikelihood lml(KernelType::kSquaredExponential, data.x.transpose(), data.y,
                         JitterOptions{});
  Eigen::Vector4d theta(0.157, 0.585, -1.123, -1.109);
  Eigen::Vector4d grad;
  double value = 0.0;
  for (auto _ : state) {
    lml.Evaluate(theta.data(), &value, grad.data());
    benchmark::DoNotOptimize(grad.data());
  }
}
BENCHMARK(BM_GpLogMarginalLikelihoodAndGradient)->Arg(30)->Arg(100)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace safetune::gp

BENCHMARK_MAIN();
