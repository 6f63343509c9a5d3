// ReluNetwork: a plain feed-forward ReLU network with a scalar output, as data.
//
// This is the hand-over type between the meta-learned acquisition network (engine/acquisition),
// which produces it with the context embedding Z folded into the first layer's bias, and the MILP
// encoder (engine/milp), which encodes it exactly. It owns its weights and has no training state.
//
//   h_0 = u                                   (input, size input_size())
//   h_k = max(0, W_k h_{k-1} + b_k)           for k = 1 .. L-1   (hidden layers, ReLU)
//   q   = W_L h_{L-1} + b_L                   (output layer, 1 row, no activation)
//
// Usage:
//   ReluNetwork net;
//   net.layers = {{W1, b1}, {W2, b2}, {W3, b3}};   // W3 is 1 x hidden
//   std::string why;
//   if (!net.IsValid(&why)) { ... }
//   double q = net.Evaluate(u);
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

namespace safetune {

struct DenseLayerWeights {
  Eigen::MatrixXd weight;  // rows = outputs, cols = inputs
  Eigen::VectorXd bias;    // size = outputs
};

struct ReluNetwork {
  // At least one layer; the last has exactly one output and no activation, all others are ReLU.
  std::vector<DenseLayerWeights> layers;

  // True when shapes chain (cols of layer k == rows of layer k-1), the last layer has one row and
  // every weight is finite. Otherwise *why names the first problem.
  bool IsValid(std::string* why) const;

  int input_size() const;
  int num_hidden_layers() const { return static_cast<int>(layers.size()) - 1; }

  // Forward pass. Precondition: IsValid() and u.size() == input_size().
  double Evaluate(const Eigen::VectorXd& u) const;
  // Pre-activations of every hidden layer (for bound checks and tests).
  std::vector<Eigen::VectorXd> HiddenPreActivations(const Eigen::VectorXd& u) const;
};

}  // namespace safetune
