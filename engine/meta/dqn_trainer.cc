#include "engine/meta/dqn_trainer.h"

#include <algorithm>
#include <atomic>
#include <cassert>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <sstream>
#include <string>
#include <thread>

#include "engine/eval/metrics.h"
#include "engine/meta/checkpoint_io.h"
#include "engine/meta/fan_out.h"

namespace safetune::meta {

bool DqnOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* msg) {
    if (why) *why = msg;
    return false;
  };
  if (!(gamma >= 0.0 && gamma < 1.0)) return fail("gamma must be in [0, 1)");
  if (!(tau > 0.0 && tau <= 1.0)) return fail("tau must be in (0, 1]");
  if (batch_size < 1) return fail("batch_size must be >= 1");
  if (replay_capacity < batch_size) return fail("replay_capacity must be >= batch_size");
  if (!(huber_delta >= 0.0 && std::isfinite(huber_delta))) return fail("huber_delta must be >= 0");
  if (!(lambda1 >= 0.0 && std::isfinite(lambda1))) return fail("lambda1 must be >= 0");
  if (gradient_chunks < 1) return fail("gradient_chunks must be >= 1");
  std::string inner;
  if (!adam.IsValid(&inner)) {
    if (why) *why = "adam: " + inner;
    return false;
  }
  return true;
}

void SequentialFor(int n, const std::function<void(int)>& body) {
  for (int i = 0; i < n; ++i) body(i);
}

ParallelFor ThreadedFor(int workers) {
  return [workers](int n, const std::function<void(int)>& body) {
    const int threads = std::max(1, std::min(workers, n));
    if (threads == 1) {
      for (int i = 0; i < n; ++i) body(i);
      return;
    }
    std::atomic<int> next{0};
    auto loop = [&]() {
      for (int i = next.fetch_add(1); i < n; i = next.fetch_add(1)) body(i);
    };
    std::vector<std::thread> pool;
    pool.reserve(static_cast<std::size_t>(threads - 1));
    for (int k = 1; k < threads; ++k) pool.emplace_back(loop);
    loop();
    for (std::thread& t : pool) t.join();
  };
}

Eigen::VectorXd QOfCandidates(const acquisition::AcquisitionNetwork& net,
                              const Eigen::Ref<const Eigen::MatrixXd>& state,
                              const Eigen::Ref<const Eigen::MatrixXd>& candidates) {
  acquisition::HistoryEncoder::Workspace ews;
  const Eigen::VectorXd z = net.Encode(state, &ews);
  const Eigen::Index k = candidates.cols();
  const int qs = net.architecture().query_size;
  Eigen::MatrixXd input(qs + z.size(), k);
  input.topRows(qs) = candidates;
  input.bottomRows(z.size()) = z.replicate(1, k);
  nn::Mlp::Workspace ws;
  return net.q_function().mlp().Forward(input, &ws).row(0).transpose();
}

DqnTrainer::DqnTrainer(const acquisition::AcquisitionNetwork& initial, const DqnOptions& options)
    : options_(options),
      online_(initial),
      target_(initial),
      buffer_(options.replay_capacity),
      adam_(initial.num_parameters(), options.adam) {
  assert(options_.IsValid(nullptr));
}

double DqnTrainer::Target(const Transition& t) const {
  if (t.terminal || t.next_candidates.cols() == 0) return t.reward;
  const Eigen::VectorXd q_target = QOfCandidates(target_, t.next_state, t.next_candidates);
  const Eigen::VectorXd q_select =
      options_.double_q ? QOfCandidates(online_, t.next_state, t.next_candidates) : q_target;
  Eigen::Index best = 0;
  double best_value = options_.lambda1 * q_select(0) + t.next_bonus(0);
  for (Eigen::Index k = 1; k < q_select.size(); ++k) {
    const double v = options_.lambda1 * q_select(k) + t.next_bonus(k);
    if (v > best_value) {
      best_value = v;
      best = k;
    }
  }
  return t.reward + options_.gamma * q_target(best);
}

namespace {

// One gradient chunk's sums (the fan-out's record of a chunk).
struct ChunkSums {
  Eigen::VectorXd grad;
  double loss = 0.0, abs_td = 0.0, target = 0.0;
};

std::string EncodeChunk(const ChunkSums& c) {
  std::ostringstream out(std::ios::binary);
  CheckpointWriter w(&out);
  w.Vector(c.grad);
  w.Pod(c.loss);
  w.Pod(c.abs_td);
  w.Pod(c.target);
  return std::move(out).str();
}

ChunkSums DecodeChunk(const std::string& bytes) {
  std::istringstream in(bytes, std::ios::binary);
  CheckpointReader r(&in);
  ChunkSums c;
  if (!r.Vector(&c.grad) || !r.Pod(&c.loss) || !r.Pod(&c.abs_td) || !r.Pod(&c.target)) {
    // The peers run the same binary: a short message is a transport fault, not a request's.
    std::fprintf(stderr, "DqnTrainer: a fanned-out gradient chunk arrived corrupt\n");
    std::abort();
  }
  return c;
}

}  // namespace

double DqnTrainer::BatchLoss(const std::vector<int>& batch, const ParallelFor& parallel_for,
                             Eigen::VectorXd* grad, DqnUpdateReport* report,
                             const FanOut* fan_out) const {
  const int b = static_cast<int>(batch.size());
  const int n = online_.num_parameters();
  grad->setZero(n);
  if (b == 0) return 0.0;
  const int chunks = std::min(options_.gradient_chunks, b);
  const double delta = options_.huber_delta;
  const std::vector<ChunkSums> sums = MapIndexed<ChunkSums>(
      fan_out, parallel_for, chunks,
      [&](int c) {
        const int lo = c * b / chunks;
        const int hi = (c + 1) * b / chunks;
        ChunkSums s;
        s.grad.setZero(n);
        acquisition::AcquisitionNetwork::Workspace ws;
        for (int i = lo; i < hi; ++i) {
          const Transition& t = buffer_.at(batch[static_cast<std::size_t>(i)]);
          const double y = Target(t);
          const double q = online_.Evaluate(t.state, t.action, &ws);
          const double r = q - y;
          double dq = 0.0;
          if (delta > 0.0) {
            const double a = std::abs(r);
            s.loss += a <= delta ? 0.5 * r * r : delta * (a - 0.5 * delta);
            dq = std::clamp(r, -delta, delta);
          } else {
            s.loss += r * r;
            dq = 2.0 * r;
          }
          s.abs_td += std::abs(r);
          s.target += y;
          online_.Backward(ws, dq / static_cast<double>(b), s.grad);
        }
        return s;
      },
      EncodeChunk, DecodeChunk);
  double total = 0.0, td = 0.0, y = 0.0;
  for (const ChunkSums& c : sums) {
    *grad += c.grad;
    total += c.loss;
    td += c.abs_td;
    y += c.target;
  }
  if (report != nullptr) {
    report->loss = total / b;
    report->mean_abs_td = td / b;
    report->mean_target = y / b;
  }
  return total / b;
}

DqnUpdateReport DqnTrainer::Update(const ParallelFor& parallel_for, const FanOut* fan_out) {
  DqnUpdateReport report;
  const std::int64_t k = updates_++;
  if (buffer_.size() == 0) return report;
  std::mt19937_64 rng(eval::DeriveSeed(options_.seed, static_cast<std::uint64_t>(k)));
  const std::vector<int> batch = buffer_.SampleIndices(options_.batch_size, &rng);
  Eigen::VectorXd grad;
  BatchLoss(batch, parallel_for, &grad, &report, fan_out);
  Eigen::VectorXd params = online_.GetParameters();
  const nn::Adam::StepReport step = adam_.Step(grad, &params);
  report.gradient_norm = step.gradient_norm;
  if (step.status != nn::AdamStepStatus::kApplied) return report;
  online_.SetParameters(params);
  target_.SoftUpdateFrom(online_, options_.tau);
  report.applied = true;
  return report;
}

DqnState DqnTrainer::State() const {
  DqnState s;
  s.online = online_.GetParameters();
  s.target = target_.GetParameters();
  s.adam_m = adam_.first_moment();
  s.adam_v = adam_.second_moment();
  s.adam_steps = adam_.step_count();
  s.updates = updates_;
  s.buffer = buffer_.InInsertionOrder();
  s.buffer_added = buffer_.added();
  return s;
}

void DqnTrainer::Restore(const DqnState& s) {
  assert(s.online.size() == online_.num_parameters() &&
         s.target.size() == target_.num_parameters());
  online_.SetParameters(s.online);
  target_.SetParameters(s.target);
  adam_.RestoreState(s.adam_m, s.adam_v, s.adam_steps);
  updates_ = s.updates;
  buffer_.Restore(s.buffer, s.buffer_added);
}

}  // namespace safetune::meta
