// ReplayBuffer: the DQN's memory of transitions (paper Algorithm 1, "store transition in D").
//
// A transition is one decision of an episode: the encoder's input before it (the history step
// matrix), the action taken, the reward, and what the Bellman target needs of the next state —
// its step matrix and its candidate actions with the objective's action-dependent constant
// (ADMETS: the allowed grid amplitudes and Φ((μ_g − threshold)/σ_g) there). Nothing here knows a
// model type.
//
// The buffer is a ring of fixed capacity: once full, each Add overwrites the oldest transition.
// Sampling draws indices uniformly with replacement from an explicit 53-bit uniform of a
// std::mt19937_64, so the same generator state draws the same batch on every standard library.
//
//   ReplayBuffer buffer(20000);
//   buffer.Add(std::move(transition));
//   std::vector<int> batch = buffer.SampleIndices(32, &rng);
//   const Transition& t = buffer.at(batch[0]);
#pragma once

#include <cstdint>
#include <random>
#include <vector>

#include <Eigen/Core>

namespace safetune::meta {

struct Transition {
  Eigen::MatrixXd state;   // step_size × T: history before the decision
  Eigen::VectorXd action;  // query_size: the action taken
  double reward = 0.0;
  bool terminal = false;            // no next decision (episode end or nothing allowed)
  Eigen::MatrixXd next_state;       // step_size × T': history after the observation
  Eigen::MatrixXd next_candidates;  // query_size × K: actions allowed at the next state
  Eigen::VectorXd next_bonus;       // K: the objective's constant term per candidate
};

class ReplayBuffer {
 public:
  // Precondition: capacity >= 1.
  explicit ReplayBuffer(int capacity);

  int capacity() const { return capacity_; }
  int size() const { return static_cast<int>(data_.size()); }
  // Transitions ever added (including overwritten ones).
  std::int64_t added() const { return added_; }

  void Add(Transition t);
  // Storage order: index i in [0, size()); not the insertion order once the ring wrapped.
  const Transition& at(int i) const { return data_[static_cast<std::size_t>(i)]; }
  // The stored transitions oldest first (checkpoints), and the inverse.
  std::vector<Transition> InInsertionOrder() const;
  // Replaces the contents: `oldest_first` as returned by InInsertionOrder, and the total count.
  // Precondition: oldest_first.size() <= capacity, added >= oldest_first.size().
  void Restore(std::vector<Transition> oldest_first, std::int64_t added);

  // `count` indices uniform on [0, size()) with replacement. Precondition: size() >= 1.
  std::vector<int> SampleIndices(int count, std::mt19937_64* rng) const;

 private:
  int capacity_;
  std::vector<Transition> data_;
  int next_ = 0;  // the slot the next Add writes once full
  std::int64_t added_ = 0;
};

}  // namespace safetune::meta
