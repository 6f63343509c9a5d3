// DqnTrainer: deep Q-learning of the acquisition network (paper Algorithm 1, algorithm.md §4).
//
// The trainer owns the online network θ, the target network φ, the replay buffer and Adam. The
// domain (models/admets/admets_training.h) rolls out episodes with a frozen copy of the online
// network, hands every transition to Add, and calls Update, which
//   1. draws a minibatch from the replay buffer (uniform, seeded per update),
//   2. forms the Bellman targets  y = r                                   (terminal)
//                                 y = r + γ Qφ(U*, Zφ(s'))  U* = argmax_k λ1 Q(U_k, Z(s')) +
//                                 bonus_k
//      over the next state's candidate actions U_k — the policy's own objective λ1(Q − Q̄) + Φ
//      (Q̄ is a constant and drops out of the argmax), evaluated exactly by enumeration; the
//      selecting network is φ, or θ with `double_q` (double DQN),
//   3. backpropagates the Huber (or, with huber_delta = 0, squared) Bellman error of
//      Qθ(U, Zθ(s)) through the Q layers into Z and the LSTM (AcquisitionNetwork::Backward),
//   4. takes one Adam step on θ and the soft update φ ← τθ + (1 − τ)φ.
// The minibatch gradient is summed over a fixed number of chunks (gradient_chunks), each a
// contiguous slice of the batch, in chunk order; chunks may be computed concurrently through the
// ParallelFor the caller passes and over a FanOut's processes (engine/meta/fan_out.h), and the
// result is bit-identical for any number of threads and processes.
//
// No I/O: State() / Restore() expose everything a checkpoint needs (θ, φ, Adam's moments, the
// buffer, the update count); the caller serializes it.
//
//   DqnTrainer trainer(initial_net, DqnOptions{});
//   trainer.Add(std::move(transition));
//   if (trainer.buffer().size() >= options.warmup_transitions) trainer.Update(parallel_for);
//   const AcquisitionNetwork& learned = trainer.online();
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/acquisition/acquisition_network.h"
#include "engine/meta/replay_buffer.h"
#include "engine/nn/adam.h"

namespace safetune::meta {

class FanOut;  // engine/meta/fan_out.h

struct DqnOptions {
  double gamma = 0.9;           // discount, in [0, 1)
  double tau = 0.01;            // soft-update rate, in (0, 1]
  int batch_size = 32;          // >= 1
  int replay_capacity = 20000;  // >= batch_size
  double huber_delta = 1.0;     // > 0: Huber loss; 0: squared error
  double lambda1 = 1.0;         // the policy's weight of Q in the argmax, >= 0
  bool double_q = false;        // select U* with θ (double DQN) instead of φ
  int gradient_chunks = 4;      // fixed split of the batch for parallel gradients, >= 1
  std::uint64_t seed = 0;       // minibatch sampling: update k draws from DeriveSeed(seed, k)
  nn::Adam::Options adam;       // learning rate 1e-3, clipping, ...
  bool IsValid(std::string* why) const;
};

// Runs body(i) for i in [0, n), possibly concurrently; returns when all are done.
using ParallelFor = std::function<void(int n, const std::function<void(int)>& body)>;
// The sequential ParallelFor.
void SequentialFor(int n, const std::function<void(int)>& body);
// A ParallelFor on up to `workers` threads (the caller's included; 1 = SequentialFor): threads
// take the next index in turn, so body must not depend on which thread runs it.
ParallelFor ThreadedFor(int workers);

struct DqnUpdateReport {
  bool applied = false;      // false: buffer empty or a non-finite gradient (nothing changed)
  double loss = 0.0;         // mean Bellman loss over the batch
  double mean_abs_td = 0.0;  // mean |Qθ − y|
  double mean_target = 0.0;  // mean y
  double gradient_norm = 0.0;
};

// Everything needed to resume training bit-identically.
struct DqnState {
  Eigen::VectorXd online;  // θ (flat parameters)
  Eigen::VectorXd target;  // φ
  Eigen::VectorXd adam_m, adam_v;
  int adam_steps = 0;
  std::int64_t updates = 0;        // Update calls applied or attempted
  std::vector<Transition> buffer;  // oldest first
  std::int64_t buffer_added = 0;
};

class DqnTrainer {
 public:
  // The target starts as a copy of `initial`. Preconditions: options.IsValid(), query_size 1 or
  // more, initial's parameters finite.
  DqnTrainer(const acquisition::AcquisitionNetwork& initial, const DqnOptions& options);

  const DqnOptions& options() const { return options_; }
  const acquisition::AcquisitionNetwork& online() const { return online_; }
  const acquisition::AcquisitionNetwork& target() const { return target_; }
  const ReplayBuffer& buffer() const { return buffer_; }
  std::int64_t updates() const { return updates_; }

  void Add(Transition t) { buffer_.Add(std::move(t)); }

  // One minibatch step (see the header). parallel_for may be SequentialFor. With a fan_out (every
  // part calling Update on the same trainer state) the gradient chunks are split over its parts
  // and summed in chunk order: the same step, bit for bit.
  DqnUpdateReport Update(const ParallelFor& parallel_for, const FanOut* fan_out = nullptr);

  // The Bellman target of one transition under the current target (and online) network.
  double Target(const Transition& t) const;

  // The mean Bellman loss of the buffer transitions `batch` (indices into buffer()) under the
  // online network, targets held fixed (semi-gradient), and its gradient dL/dθ (*grad, resized
  // to num_parameters) — what Update descends. report (may be null) gets loss, |TD| and target.
  double BatchLoss(const std::vector<int>& batch, const ParallelFor& parallel_for,
                   Eigen::VectorXd* grad, DqnUpdateReport* report,
                   const FanOut* fan_out = nullptr) const;

  // Replaces θ (tests, warm starts). Precondition: params.size() == online().num_parameters().
  void SetOnlineParameters(const Eigen::VectorXd& params) { online_.SetParameters(params); }

  DqnState State() const;
  // Precondition: the state's vectors match this trainer's network sizes.
  void Restore(const DqnState& state);

 private:
  DqnOptions options_;
  acquisition::AcquisitionNetwork online_;
  acquisition::AcquisitionNetwork target_;
  ReplayBuffer buffer_;
  nn::Adam adam_;
  std::int64_t updates_ = 0;
};

// Q(U_k, Z(state)) for every column of `candidates` (query_size × K) by one batched pass.
Eigen::VectorXd QOfCandidates(const acquisition::AcquisitionNetwork& net,
                              const Eigen::Ref<const Eigen::MatrixXd>& state,
                              const Eigen::Ref<const Eigen::MatrixXd>& candidates);

}  // namespace safetune::meta
