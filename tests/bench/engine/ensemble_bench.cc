// Bootstrapped-ensemble benchmarks (docs/performance/ensemble.md).
//
// The target: an ensemble of 5 small MLPs on 200 transitions of a 12-d state and a 4-d
// action fits in <= 200 ms (single thread). The data are a smooth nonlinear system shaped like a
// discretized flight model, Δx = Ts (A x + B u + 0.5 tanh(C x)) + noise, with unit-variance
// states and actions; held-out error is measured on 1000 fresh transitions and reported as the
// normalized RMSE of the ensemble mean (RMSE / std of each output, averaged over outputs), so the
// trainers (Levenberg–Marquardt vs Adam) can be compared on speed AND accuracy.
//
// Run: build/<dir>/tests/bench/engine/engine_ensemble_bench --benchmark_min_time=1
#include <cmath>
#include <random>
#include <string>

#include <benchmark/benchmark.h>
#include <Eigen/Core>

#include "engine/ensemble/ensemble.h"
#include "engine/ensemble/linearized_dynamics.h"

namespace safetune::ensemble {
namespace {

constexpr int kState = 12;
constexpr int kAction = 4;

struct Plant {
  Eigen::MatrixXd a, b, c;
};

Plant MakePlant() {
  std::mt19937_64 rng(2024);
  std::normal_distribution<double> normal(0.0, 1.0);
  Plant p;
  p.a = Eigen::MatrixXd::Zero(kState, kState);
  p.b = Eigen::MatrixXd::Zero(kState, kAction);
  p.c = Eigen::MatrixXd::Zero(kState, kState);
  for (int r = 0; r < kState; ++r) {
    for (int c = 0; c < kState; ++c) {
      p.a(r, c) = (r == c ? -1.0 : 0.0) + 0.3 * normal(rng);
      p.c(r, c) = 0.5 * normal(rng);
    }
    for (int c = 0; c < kAction; ++c) p.b(r, c) = normal(rng);
  }
  return p;
}

TransitionData Simulate(const Plant& p, int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::MatrixXd x(n, kState), u(n, kAction), next(n, kState);
  const double ts = 0.05;
  for (int i = 0; i < n; ++i) {
    for (int d = 0; d < kState; ++d) x(i, d) = normal(rng);
    for (int d = 0; d < kAction; ++d) u(i, d) = normal(rng);
    const Eigen::VectorXd xi = x.row(i).transpose();
    const Eigen::VectorXd ui = u.row(i).transpose();
    const Eigen::VectorXd nonlinear = (p.c * xi).array().tanh().matrix();
    Eigen::VectorXd dx = ts * (p.a * xi + p.b * ui + 0.5 * nonlinear);
    for (int d = 0; d < kState; ++d) dx(d) += 1e-3 * normal(rng);
    next.row(i) = (xi + dx).transpose();
  }
  TransitionData data;
  std::string why;
  MakeTransitionData(x, u, next, &data, &why);
  return data;
}

const TransitionData& Train() {
  static const TransitionData data = Simulate(MakePlant(), 200, 1);
  return data;
}
const TransitionData& HeldOut() {
  static const TransitionData data = Simulate(MakePlant(), 1000, 2);
  return data;
}

double HeldOutNrmse(const Ensemble& ensemble) {
  const TransitionData& test = HeldOut();
  const Ensemble::BatchPrediction p = ensemble.PredictBatch(test.inputs);
  double total = 0.0;
  for (int d = 0; d < kState; ++d) {
    const Eigen::ArrayXd y = test.outputs.col(d).array();
    const double sd = std::sqrt((y - y.mean()).square().mean());
    const double rmse = std::sqrt((p.mean.col(d).array() - y).square().mean());
    total += rmse / sd;
  }
  return total / kState;
}

void RunFit(benchmark::State& state, const Ensemble::Options& options) {
  const TransitionData& data = Train();
  Ensemble ensemble;
  FitSummary summary;
  for (auto _ : state) {
    summary = Ensemble::Fit(data.inputs, data.outputs, options, &ensemble);
    benchmark::DoNotOptimize(summary.status);
  }
  if (!summary.IsUsable()) {
    state.SkipWithError(summary.BriefReport().c_str());
    return;
  }
  double loss = 0.0;
  double iterations = 0.0;
  for (const MemberTrainingReport& m : summary.members) {
    loss += m.final_loss;
    iterations += m.iterations;
  }
  state.counters["heldout_nrmse"] = HeldOutNrmse(ensemble);
  state.counters["train_loss"] = loss / static_cast<double>(summary.members.size());
  state.counters["iters_per_member"] = iterations / static_cast<double>(summary.members.size());
  state.counters["converged"] = summary.status == FitStatus::kConverged ? 1.0 : 0.0;
}

// The target: Ensemble::Options() unchanged (5 tanh-MLP members, hidden {32}, linear
// skip, Adam). Must be <= 200 ms.
void BM_FitDefaultOptions(benchmark::State& state) { RunFit(state, Ensemble::Options()); }
BENCHMARK(BM_FitDefaultOptions)->Unit(benchmark::kMillisecond);

void BM_FitLinear(benchmark::State& state) {
  Ensemble::Options options;
  options.member_kind = MemberKind::kLinear;
  RunFit(state, options);
}
BENCHMARK(BM_FitLinear)->Unit(benchmark::kMillisecond);

// Adam: arg0 = max_epochs, arg1 = batch_size.
void BM_FitMlpAdam(benchmark::State& state) {
  Ensemble::Options options;
  options.trainer = MlpTrainer::kAdam;
  options.adam.max_epochs = static_cast<int>(state.range(0));
  options.adam.batch_size = static_cast<int>(state.range(1));
  RunFit(state, options);
}
BENCHMARK(BM_FitMlpAdam)
    ->Args({200, 32})
    ->Args({100, 32})
    ->Args({400, 32})
    ->Args({200, 200})
    ->Unit(benchmark::kMillisecond);

// Levenberg–Marquardt: arg0 = linear solver (ceres::LinearSolverType), arg1 = max_iterations.
void BM_FitMlpLevenbergMarquardt(benchmark::State& state) {
  Ensemble::Options options;
  options.trainer = MlpTrainer::kLevenbergMarquardt;
  options.levenberg_marquardt.linear_solver = static_cast<ceres::LinearSolverType>(state.range(0));
  options.levenberg_marquardt.max_iterations = static_cast<int>(state.range(1));
  state.SetLabel(ceres::LinearSolverTypeToString(options.levenberg_marquardt.linear_solver));
  RunFit(state, options);
}
BENCHMARK(BM_FitMlpLevenbergMarquardt)
    ->Args({ceres::DENSE_NORMAL_CHOLESKY, 10})
    ->Args({ceres::DENSE_QR, 10})
    ->Args({ceres::SPARSE_NORMAL_CHOLESKY, 10})
    ->Args({ceres::CGNR, 10})
    ->Args({ceres::CGNR, 30})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

// Without the linear skip (plain tanh MLP members), for the record of that decision.
void BM_FitMlpAdamNoSkip(benchmark::State& state) {
  Ensemble::Options options;
  options.linear_skip = false;
  RunFit(state, options);
}
BENCHMARK(BM_FitMlpAdamNoSkip)->Unit(benchmark::kMillisecond);

// One hidden layer of 16 instead of 32.
void BM_FitMlpAdamHidden16(benchmark::State& state) {
  Ensemble::Options options;
  options.hidden_sizes = {16};
  RunFit(state, options);
}
BENCHMARK(BM_FitMlpAdamHidden16)->Unit(benchmark::kMillisecond);

const Ensemble& FittedMlp() {
  static const Ensemble ensemble = [] {
    Ensemble e;
    Ensemble::Fit(Train().inputs, Train().outputs, Ensemble::Options(), &e);
    return e;
  }();
  return ensemble;
}

void BM_PredictAndJacobian(benchmark::State& state) {
  const Ensemble& ensemble = FittedMlp();
  const Eigen::VectorXd z = HeldOut().inputs.row(0).transpose();
  for (auto _ : state) {
    Ensemble::Prediction p = ensemble.Predict(z);
    JacobianStatistics j = ensemble.Jacobian(z);
    benchmark::DoNotOptimize(p.mean.data());
    benchmark::DoNotOptimize(j.std.data());
  }
}
BENCHMARK(BM_PredictAndJacobian)->Unit(benchmark::kMicrosecond);

void BM_LinearizeAndPropagateTwoSteps(benchmark::State& state) {
  const Ensemble& ensemble = FittedMlp();
  const Eigen::VectorXd x = HeldOut().inputs.row(0).head(kState).transpose();
  const Eigen::VectorXd u = HeldOut().inputs.row(0).tail(kAction).transpose();
  std::string why;
  for (auto _ : state) {
    LinearizedDynamics one, two;
    Linearize(ensemble, x, u, &one, &why);
    Propagate(one, 2, &two, &why);
    benchmark::DoNotOptimize(two.b_std.data());
  }
}
BENCHMARK(BM_LinearizeAndPropagateTwoSteps)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace safetune::ensemble

BENCHMARK_MAIN();
