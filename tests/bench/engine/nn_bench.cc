// engine/nn + engine/acquisition timings (docs/performance/nn.md).
//
// The budget from issue 3: encoding a 30-step history and evaluating Q once takes <= 50 µs with
// the default sizes (LSTM hidden 32, Z 16, Q 32-32, ADMETS steps of 4 entries).
#include <random>

#include <benchmark/benchmark.h>

#include "engine/acquisition/acquisition_network.h"
#include "engine/nn/adam.h"
#include "engine/nn/dense.h"
#include "engine/nn/lstm.h"
#include "engine/nn/random.h"

namespace {

using safetune::acquisition::AcquisitionNetwork;
using safetune::acquisition::HistoryEncoder;
using safetune::acquisition::QFunction;

Eigen::MatrixXd RandomMatrix(int rows, int cols, std::mt19937_64* rng) {
  Eigen::MatrixXd m(rows, cols);
  for (Eigen::Index j = 0; j < cols; ++j)
    for (Eigen::Index i = 0; i < rows; ++i) m(i, j) = safetune::nn::StandardNormal(rng);
  return m;
}

AcquisitionNetwork MakeNetwork(int hidden, int z, int steps_rows_action, int query) {
  AcquisitionNetwork::Architecture arch;
  arch.encoder.action_size = steps_rows_action;
  arch.encoder.outcome_size = 1;
  arch.encoder.hidden_size = hidden;
  arch.encoder.embedding_size = z;
  arch.query_size = query;
  AcquisitionNetwork net(arch);
  std::mt19937_64 rng(1);
  net.Initialize(&rng);
  return net;
}

// Encoder over a T-step history + one Q evaluation (the decision-time forward path).
// Args: T, LSTM hidden, Z.
void BM_EncodeAndQ(benchmark::State& state) {
  const int steps = static_cast<int>(state.range(0));
  const AcquisitionNetwork net =
      MakeNetwork(static_cast<int>(state.range(1)), static_cast<int>(state.range(2)), 1, 1);
  std::mt19937_64 rng(2);
  const Eigen::MatrixXd history = RandomMatrix(net.architecture().encoder.step_size(), steps, &rng);
  const Eigen::VectorXd u = Eigen::VectorXd::Constant(1, 0.7);
  HistoryEncoder::Workspace ews;
  QFunction::Workspace qws;
  for (auto _ : state) {
    const Eigen::VectorXd& z = net.Encode(history, &ews);
    benchmark::DoNotOptimize(net.Q(u, z, &qws));
  }
}
BENCHMARK(BM_EncodeAndQ)
    ->Args({30, 32, 16})
    ->Args({30, 64, 32})
    ->Args({15, 32, 16})
    ->Args({0, 32, 16})
    ->Unit(benchmark::kMicrosecond);

// One Q evaluation for a fixed Z (what a brute-force scan over an 81-point grid repeats).
void BM_QOnly(benchmark::State& state) {
  const AcquisitionNetwork net = MakeNetwork(32, 16, 1, 1);
  const Eigen::VectorXd z = Eigen::VectorXd::Constant(16, 0.1);
  const Eigen::VectorXd u = Eigen::VectorXd::Constant(1, 0.7);
  QFunction::Workspace qws;
  for (auto _ : state) benchmark::DoNotOptimize(net.Q(u, z, &qws));
}
BENCHMARK(BM_QOnly)->Unit(benchmark::kMicrosecond);

// Forward + full backward (Q → Z → projection → LSTM BPTT) for one transition: the per-sample
// cost of a DQN minibatch. Args: T.
void BM_ForwardBackward(benchmark::State& state) {
  const int steps = static_cast<int>(state.range(0));
  const AcquisitionNetwork net = MakeNetwork(32, 16, 1, 1);
  std::mt19937_64 rng(3);
  const Eigen::MatrixXd history = RandomMatrix(net.architecture().encoder.step_size(), steps, &rng);
  const Eigen::VectorXd u = Eigen::VectorXd::Constant(1, 0.7);
  AcquisitionNetwork::Workspace ws;
  Eigen::VectorXd grad = Eigen::VectorXd::Zero(net.num_parameters());
  for (auto _ : state) {
    const double q = net.Evaluate(history, u, &ws);
    net.Backward(ws, q - 1.0, grad);
    benchmark::DoNotOptimize(grad.data());
  }
}
BENCHMARK(BM_ForwardBackward)->Arg(15)->Arg(30)->Unit(benchmark::kMicrosecond);

// Z for all 31 prefixes of a 30-step history in one pass (meta-training episodes).
void BM_EncodeEveryPrefix(benchmark::State& state) {
  const AcquisitionNetwork net = MakeNetwork(32, 16, 1, 1);
  std::mt19937_64 rng(4);
  const Eigen::MatrixXd history = RandomMatrix(net.architecture().encoder.step_size(), 30, &rng);
  HistoryEncoder::Workspace ws;
  Eigen::MatrixXd all;
  for (auto _ : state) {
    net.encoder().EncodeEveryPrefix(history, &ws, &all);
    benchmark::DoNotOptimize(all.data());
  }
}
BENCHMARK(BM_EncodeEveryPrefix)->Unit(benchmark::kMicrosecond);

// Adam step over the default acquisition network's parameter vector.
void BM_AdamStep(benchmark::State& state) {
  const AcquisitionNetwork net = MakeNetwork(32, 16, 1, 1);
  Eigen::VectorXd params = net.GetParameters();
  std::mt19937_64 rng(5);
  const Eigen::VectorXd grad = RandomMatrix(static_cast<int>(params.size()), 1, &rng);
  safetune::nn::Adam adam(static_cast<int>(params.size()), safetune::nn::Adam::Options{});
  for (auto _ : state) {
    adam.Step(grad, &params);
    benchmark::DoNotOptimize(params.data());
  }
  state.counters["params"] = static_cast<double>(params.size());
}
BENCHMARK(BM_AdamStep)->Unit(benchmark::kMicrosecond);

// Batched MLP forward + backward, ensemble-member sized: 16 → 64 → 64 → 12 on 200 samples.
void BM_MlpBatchForwardBackward(benchmark::State& state) {
  safetune::nn::Mlp net({.input_size = 16, .hidden_sizes = {64, 64}, .output_size = 12});
  std::mt19937_64 rng(6);
  net.Initialize(safetune::nn::InitScheme::kHe, &rng);
  const Eigen::MatrixXd x = RandomMatrix(16, 200, &rng);
  const Eigen::MatrixXd y = RandomMatrix(12, 200, &rng);
  safetune::nn::Mlp::Workspace ws;
  Eigen::MatrixXd dy;
  Eigen::VectorXd grad = Eigen::VectorXd::Zero(net.num_parameters());
  for (auto _ : state) {
    safetune::nn::MeanSquaredError(net.Forward(x, &ws), y, &dy);
    grad.setZero();
    net.Backward(ws, dy, grad, nullptr);
    benchmark::DoNotOptimize(grad.data());
  }
}
BENCHMARK(BM_MlpBatchForwardBackward)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
