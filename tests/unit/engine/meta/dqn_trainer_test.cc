// engine/meta: replay buffer, soft update, the Bellman-loss gradient (finite differences) and the
// determinism of parallel minibatch gradients.
#include "engine/meta/dqn_trainer.h"

#include <atomic>
#include <cmath>
#include <random>
#include <sstream>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "engine/meta/checkpoint_io.h"
#include "engine/nn/random.h"

namespace safetune::meta {
namespace {

acquisition::AcquisitionNetwork SmallNet(std::uint64_t seed) {
  acquisition::AcquisitionNetwork::Architecture arch;
  arch.encoder.hidden_size = 6;
  arch.encoder.embedding_size = 4;
  arch.q_hidden_sizes = {7, 5};
  acquisition::AcquisitionNetwork net(arch);
  std::mt19937_64 rng(seed);
  net.Initialize(&rng);
  return net;
}

Transition RandomTransition(std::mt19937_64* rng, bool terminal) {
  Transition t;
  const int n = 1 + static_cast<int>(nn::Uniform(0.0, 6.0, rng));
  t.state.resize(4, n);
  for (int i = 0; i < t.state.size(); ++i) t.state.data()[i] = nn::Uniform(-1.0, 1.0, rng);
  t.action = Eigen::VectorXd::Constant(1, nn::Uniform(0.0, 4.0, rng));
  t.reward = nn::Uniform(-0.5, 1.0, rng);
  t.terminal = terminal;
  t.next_state.resize(4, n + 1);
  for (int i = 0; i < t.next_state.size(); ++i)
    t.next_state.data()[i] = nn::Uniform(-1.0, 1.0, rng);
  if (!terminal) {
    const int k = 2 + static_cast<int>(nn::Uniform(0.0, 10.0, rng));
    t.next_candidates.resize(1, k);
    t.next_bonus.resize(k);
    for (int i = 0; i < k; ++i) {
      t.next_candidates(0, i) = 0.1 * i;
      t.next_bonus(i) = nn::Uniform(0.95, 1.0, rng);
    }
  }
  return t;
}

void TwoThreads(int n, const std::function<void(int)>& body) {
  std::thread other([&] {
    for (int i = 1; i < n; i += 2) body(i);
  });
  for (int i = 0; i < n; i += 2) body(i);
  other.join();
}

TEST(DqnTrainerTest, SoftUpdateMixesTargetTowardsOnline) {
  const acquisition::AcquisitionNetwork net = SmallNet(1);
  DqnOptions o;
  o.tau = 0.25;
  o.batch_size = 4;
  o.replay_capacity = 16;
  DqnTrainer trainer(net, o);
  std::mt19937_64 rng(2);
  for (int k = 0; k < 8; ++k) trainer.Add(RandomTransition(&rng, k % 3 == 0));
  const Eigen::VectorXd phi0 = trainer.target().GetParameters();
  ASSERT_TRUE(trainer.Update(SequentialFor).applied);
  const Eigen::VectorXd theta1 = trainer.online().GetParameters();
  const Eigen::VectorXd expect = 0.25 * theta1 + 0.75 * phi0;
  EXPECT_LT((trainer.target().GetParameters() - expect).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_GT((theta1 - phi0).norm(), 0.0);
}

TEST(DqnTrainerTest, TargetUsesThePolicyArgmaxAndTerminalIsTheReward) {
  const acquisition::AcquisitionNetwork net = SmallNet(4);
  DqnOptions o;
  o.gamma = 0.7;
  o.lambda1 = 2.0;
  DqnTrainer trainer(net, o);
  std::mt19937_64 rng(5);
  const Transition terminal = RandomTransition(&rng, true);
  EXPECT_DOUBLE_EQ(trainer.Target(terminal), terminal.reward);
  const Transition t = RandomTransition(&rng, false);
  const Eigen::VectorXd q = QOfCandidates(trainer.target(), t.next_state, t.next_candidates);
  Eigen::Index best = 0;
  for (Eigen::Index k = 1; k < q.size(); ++k) {
    if (2.0 * q(k) + t.next_bonus(k) > 2.0 * q(best) + t.next_bonus(best)) best = k;
  }
  EXPECT_NEAR(trainer.Target(t), t.reward + 0.7 * q(best), 1e-12);
  // One candidate's Q equals a direct evaluation.
  acquisition::AcquisitionNetwork::Workspace ws;
  EXPECT_NEAR(q(1), trainer.target().Evaluate(t.next_state, t.next_candidates.col(1), &ws), 1e-12);
}

// The hand-written Bellman-loss derivative (Huber clamp and squared error), by central
// differences on θ with the targets held fixed (a terminal-only batch, so y does not move with θ,
// plus non-terminal ones with the target network separate from θ).
TEST(DqnTrainerTest, BatchLossGradientMatchesFiniteDifferences) {
  for (double delta : {0.0, 0.3}) {
    const acquisition::AcquisitionNetwork net = SmallNet(7);
    DqnOptions o;
    o.huber_delta = delta;
    o.gradient_chunks = 3;
    DqnTrainer trainer(net, o);
    std::mt19937_64 rng(8);
    for (int k = 0; k < 6; ++k) trainer.Add(RandomTransition(&rng, k % 2 == 0));
    const std::vector<int> batch = {0, 1, 2, 3, 4, 5, 2};
    Eigen::VectorXd grad;
    trainer.BatchLoss(batch, SequentialFor, &grad, nullptr);
    const Eigen::VectorXd theta = trainer.online().GetParameters();
    const double h = 1e-6;
    double worst = 0.0;
    for (int i = 0; i < theta.size(); i += 3) {
      Eigen::VectorXd p = theta;
      p(i) += h;
      trainer.SetOnlineParameters(p);
      Eigen::VectorXd unused;
      const double up = trainer.BatchLoss(batch, SequentialFor, &unused, nullptr);
      p(i) -= 2 * h;
      trainer.SetOnlineParameters(p);
      const double down = trainer.BatchLoss(batch, SequentialFor, &unused, nullptr);
      const double fd = (up - down) / (2 * h);
      worst = std::max(worst, std::abs(fd - grad(i)) / (1e-4 + std::abs(fd) + std::abs(grad(i))));
    }
    trainer.SetOnlineParameters(theta);
    EXPECT_LT(worst, 1e-4) << "delta " << delta;
  }
}

TEST(DqnTrainerTest, ParallelChunksGiveBitIdenticalUpdates) {
  const acquisition::AcquisitionNetwork net = SmallNet(9);
  DqnOptions o;
  o.batch_size = 9;
  o.gradient_chunks = 4;
  o.seed = 11;
  DqnTrainer one(net, o), two(net, o);
  std::mt19937_64 rng(10);
  for (int k = 0; k < 20; ++k) {
    const Transition t = RandomTransition(&rng, k % 4 == 0);
    one.Add(t);
    two.Add(t);
  }
  for (int u = 0; u < 5; ++u) {
    one.Update(SequentialFor);
    two.Update(TwoThreads);
  }
  EXPECT_EQ(one.online().GetParameters(), two.online().GetParameters());
  EXPECT_EQ(one.target().GetParameters(), two.target().GetParameters());
  // State / Restore resumes bit-identically.
  DqnTrainer resumed(net, o);
  resumed.Restore(one.State());
  one.Update(SequentialFor);
  resumed.Update(SequentialFor);
  EXPECT_EQ(one.online().GetParameters(), resumed.online().GetParameters());
}

TEST(ThreadedFor, RunsEveryIndexExactlyOnceOnAnyWorkerCount) {
  for (int workers : {1, 2, 5}) {
    std::vector<std::atomic<int>> seen(37);
    ThreadedFor(workers)(37, [&](int i) { seen[static_cast<std::size_t>(i)].fetch_add(1); });
    for (const std::atomic<int>& v : seen) EXPECT_EQ(v.load(), 1) << workers;
  }
  int calls = 0;
  ThreadedFor(4)(0, [&](int) { ++calls; });
  EXPECT_EQ(calls, 0);
}

TEST(CheckpointIo, DqnStateRoundTripsExactlyAndTruncationIsDetected) {
  DqnState s;
  s.online = Eigen::VectorXd::LinSpaced(7, -1.0, 1.0 / 3.0);
  s.target = s.online * 0.5;
  s.adam_m = Eigen::VectorXd::Constant(7, 1e-300);
  s.adam_v = Eigen::VectorXd::Constant(7, 2.0 / 7.0);
  s.adam_steps = 11;
  s.updates = 12;
  s.buffer_added = 40;
  Transition t;
  t.state = Eigen::MatrixXd::Random(3, 2);
  t.action = Eigen::VectorXd::Random(2);
  t.reward = -0.125;
  t.terminal = false;
  t.next_state = Eigen::MatrixXd::Random(3, 3);
  t.next_candidates = Eigen::MatrixXd::Random(2, 5);
  t.next_bonus = Eigen::VectorXd::Random(5);
  s.buffer = {t, t};
  s.buffer[1].terminal = true;
  std::stringstream io;
  CheckpointWriter w(&io);
  WriteDqnState(&w, s);
  ASSERT_TRUE(w.ok());
  const std::string bytes = io.str();
  std::stringstream in(bytes);
  CheckpointReader r(&in);
  DqnState back;
  ASSERT_TRUE(ReadDqnState(&r, &back));
  EXPECT_EQ(back.online, s.online);
  EXPECT_EQ(back.target, s.target);
  EXPECT_EQ(back.adam_m, s.adam_m);
  EXPECT_EQ(back.adam_v, s.adam_v);
  EXPECT_EQ(back.adam_steps, 11);
  EXPECT_EQ(back.updates, 12);
  EXPECT_EQ(back.buffer_added, 40);
  ASSERT_EQ(back.buffer.size(), 2u);
  EXPECT_EQ(back.buffer[0].state, t.state);
  EXPECT_EQ(back.buffer[0].next_candidates, t.next_candidates);
  EXPECT_EQ(back.buffer[0].next_bonus, t.next_bonus);
  EXPECT_EQ(back.buffer[0].reward, -0.125);
  EXPECT_FALSE(back.buffer[0].terminal);
  EXPECT_TRUE(back.buffer[1].terminal);
  std::stringstream cut(bytes.substr(0, bytes.size() - 3));
  CheckpointReader rc(&cut);
  DqnState partial;
  EXPECT_FALSE(ReadDqnState(&rc, &partial));
}

}  // namespace
}  // namespace safetune::meta
