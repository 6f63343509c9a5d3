// QFunction: the acquisition function Q(U, Z) — a ReLU network on the candidate action U and the
// context embedding Z (algorithm.md §2–§3).
//
//   v_1 = W_1 [U; Z] + b_1 = W_U U + (W_Z Z + b_1),   a_1 = relu(v_1)
//   v_k = W_k a_{k−1} + b_k,  a_k = relu(v_k)          (k = 2 .. L−1)
//   Q   = W_L a_{L−1} + b_L                            (scalar)
// Default widths: [U; Z] → ReLU(32) → ReLU(32) → 1.
//
// The policy builds a MILP in which Z is a constant (computed beforehand by the encoder), so
// FoldEmbedding(Z) hands the MILP encoder a safetune::ReluNetwork over U alone, with W_Z·Z folded
// into the first layer's bias; that network evaluates to exactly Q(U, Z).
//
// Usage:
//   QFunction q({.query_size = 1, .embedding_size = 16, .hidden_sizes = {32, 32}});
//   q.Initialize(&rng);
//   QFunction::Workspace ws;
//   double value = q.Evaluate(u, z, &ws);
//   Eigen::VectorXd dz;
//   q.Backward(ws, dloss_dq, grad, &dz, nullptr);    // grad += dL/dθ_Q, dz = dL/dZ
//   safetune::ReluNetwork milp_net = q.FoldEmbedding(z);
#pragma once

#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/nn/dense.h"
#include "engine/nn/relu_network.h"

namespace safetune::acquisition {

class QFunction {
 public:
  struct Architecture {
    int query_size = 1;                        // size of U (>= 1)
    int embedding_size = 16;                   // size of Z (>= 1)
    std::vector<int> hidden_sizes = {32, 32};  // ReLU widths, at least one layer, each >= 1

    bool IsValid(std::string* why) const;
    bool operator==(const Architecture&) const = default;
    nn::Mlp::Architecture mlp() const {
      return {.input_size = query_size + embedding_size,
              .hidden_sizes = hidden_sizes,
              .output_size = 1};
    }
  };

  struct Workspace {
    Eigen::VectorXd input;  // [U; Z]
    nn::Mlp::Workspace mlp;
  };

  QFunction() = default;
  // Zero weights. Precondition: architecture.IsValid().
  explicit QFunction(const Architecture& architecture);
  // Wraps an existing MLP (e.g. read from JSON). Preconditions: architecture.IsValid() and
  // mlp.architecture() == architecture.mlp().
  QFunction(const Architecture& architecture, nn::Mlp mlp);

  const Architecture& architecture() const { return architecture_; }

  // He for the hidden layers, Glorot for the linear output layer; zero biases.
  void Initialize(std::mt19937_64* rng);

  // Q(U, Z). Preconditions: u.size() == query_size, z.size() == embedding_size.
  double Evaluate(const Eigen::Ref<const Eigen::VectorXd>& u,
                  const Eigen::Ref<const Eigen::VectorXd>& z, Workspace* ws) const;

  // After Evaluate(u, z, ws), for a loss L with dL/dQ = dq:
  //   grad (num_parameters entries) += dq · dQ/dθ;  *dz = dq · dQ/dZ;  *du = dq · dQ/dU.
  // dz and du may be null.
  void Backward(const Workspace& ws, double dq, Eigen::Ref<Eigen::VectorXd> grad,
                Eigen::VectorXd* dz, Eigen::VectorXd* du) const;

  // The Q-network over U only, with W_Z·Z + b_1 as the first layer's bias.
  // Precondition: z.size() == embedding_size.
  ReluNetwork FoldEmbedding(const Eigen::Ref<const Eigen::VectorXd>& z) const;

  int num_parameters() const { return mlp_.num_parameters(); }
  Eigen::VectorXd GetParameters() const { return mlp_.GetParameters(); }
  void GetParameters(Eigen::Ref<Eigen::VectorXd> out) const { mlp_.GetParameters(out); }
  void SetParameters(const Eigen::Ref<const Eigen::VectorXd>& params) {
    mlp_.SetParameters(params);
  }
  // The underlying MLP on [U; Z]; flat layout as nn::Mlp.
  const nn::Mlp& mlp() const { return mlp_; }
  nn::Mlp& mutable_mlp() { return mlp_; }  // shapes must not change

 private:
  Architecture architecture_;
  nn::Mlp mlp_;
};

}  // namespace safetune::acquisition
