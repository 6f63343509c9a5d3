// MemberNetwork: one ensemble member, an affine map or a small tanh MLP, over a flat parameter
// vector.
//
// A member maps a (standardized) input z of size input_size() to an output of size output_size():
//
//   a_0 = z
//   a_l = tanh(W_l a_{l-1} + b_l)       l = 1 .. L-1   (hidden layers; none for a linear member)
//   y   = W_L a_{L-1} + b_L [+ S z]      (output layer, no activation; S: optional linear skip)
//
// The optional skip S (output_size x input_size, no bias: b_L serves) lets an MLP member be an
// affine model plus a nonlinear correction, so it is never worse than ridge on a nearly linear
// plant (docs/decisions/ensemble.md).
//
// All weights live in ONE flat Eigen::VectorXd so that one first-order optimizer (nn::Adam) and
// one least-squares solver (Ceres, one parameter block per weight row) can both train it. The
// layout is layer by layer, and inside a layer row by row, each row being its fan_in weights
// followed by its bias: parameters[RowOffset(l, j) + k] = W_l(j, k), [RowOffset(l, j) + fan_in]
// = b_l(j); the skip S follows all layers, row by row: parameters[SkipOffset(o) + k] = S(o, k).
// Rows are contiguous, so a Ceres parameter block is simply a pointer to a row.
//
// Everything here is in the member's own (standardized) units; Ensemble converts to raw units.
//
// Usage:
//   MemberNetwork net(/*input_size=*/16, /*hidden_sizes=*/{32}, /*output_size=*/12);
//   std::mt19937_64 rng(seed);
//   net.InitializeGlorot(&rng);
//   Eigen::MatrixXd y = net.Forward(z_batch);                 // z_batch: 16 x n, y: 12 x n
//   Eigen::VectorXd grad;
//   double loss = net.LossAndGradient(z_batch, y_batch, 1e-4, &grad);
//   Eigen::MatrixXd jac = net.InputJacobian(z);                // 12 x 16
#pragma once

#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/nn/relu_network.h"

namespace safetune::ensemble {

class MemberNetwork {
 public:
  MemberNetwork() = default;
  // Sizes must be >= 1 (hidden_sizes may be empty: an affine member; then linear_skip must be
  // false). Parameters start at zero.
  MemberNetwork(int input_size, std::vector<int> hidden_sizes, int output_size,
                bool linear_skip = false);

  int input_size() const { return sizes_.front(); }
  int output_size() const { return sizes_.back(); }
  // Number of weight layers L (= hidden layers + 1).
  int num_layers() const { return static_cast<int>(sizes_.size()) - 1; }
  const std::vector<int>& hidden_sizes() const { return hidden_sizes_; }
  int fan_in(int layer) const { return sizes_[layer]; }  // layer in [0, num_layers)
  int fan_out(int layer) const { return sizes_[layer + 1]; }
  int num_parameters() const { return static_cast<int>(parameters_.size()); }
  bool has_skip() const { return skip_offset_ >= 0; }
  // Index of row o of the skip S (input_size() weights). Precondition: has_skip().
  int SkipOffset(int output) const { return skip_offset_ + output * input_size(); }
  // S as a matrix (output_size x input_size); zero-sized when !has_skip().
  Eigen::MatrixXd SkipWeight() const;
  // Overwrites S (precondition: has_skip(), shape output_size x input_size).
  void SetSkipWeight(const Eigen::MatrixXd& skip);
  // Overwrites the output layer's bias b_L (size output_size).
  void SetOutputBias(const Eigen::VectorXd& bias);
  // Index into parameters() of row `row` of layer `layer` (fan_in(layer) weights, then the bias).
  int RowOffset(int layer, int row) const {
    return layer_offsets_[layer] + row * (fan_in(layer) + 1);
  }

  const Eigen::VectorXd& parameters() const { return parameters_; }
  Eigen::VectorXd* mutable_parameters() { return &parameters_; }

  // Glorot-uniform layer weights (limit sqrt(6 / (fan_in + fan_out))), zero biases and skip.
  void InitializeGlorot(std::mt19937_64* rng);

  // Forward pass of a batch: inputs input_size() x n (one sample per column) -> output_size() x n.
  Eigen::MatrixXd Forward(const Eigen::MatrixXd& inputs) const;

  // L(θ) = 1/(2n) Σ_i ‖f(z_i) − y_i‖² + (weight_decay/2) (Σ_l ‖W_l‖² + ‖S‖²)  (no bias decay).
  // inputs: input_size() x n, targets: output_size() x n, n >= 1. Writes ∂L/∂θ (same layout as
  // parameters()) into *gradient when it is not null. Returns L.
  double LossAndGradient(const Eigen::MatrixXd& inputs, const Eigen::MatrixXd& targets,
                         double weight_decay, Eigen::VectorXd* gradient) const;

  // ∂f/∂z at z (size input_size()): output_size() x input_size(), analytic.
  Eigen::MatrixXd InputJacobian(const Eigen::VectorXd& z) const;

  // The layers as plain weights (weight: fan_out x fan_in), without the skip; and back, with an
  // optional skip (nullptr or an empty matrix: none). FromLayers returns false (and sets *why)
  // when shapes do not chain or a value is not finite.
  std::vector<DenseLayerWeights> ToLayers() const;
  static bool FromLayers(const std::vector<DenseLayerWeights>& layers, const Eigen::MatrixXd* skip,
                         MemberNetwork* out, std::string* why);

  // True when every parameter is finite.
  bool AllFinite() const;

 private:
  using RowMajorMap =
      Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>, 0,
                 Eigen::OuterStride<>>;
  using BiasMap = Eigen::Map<const Eigen::VectorXd, 0, Eigen::InnerStride<>>;
  RowMajorMap Weight(int layer) const;
  BiasMap Bias(int layer) const;

  std::vector<int> sizes_{1, 1};  // input, hidden..., output
  std::vector<int> hidden_sizes_;
  std::vector<int> layer_offsets_{0};
  int skip_offset_ = -1;  // -1: no skip
  Eigen::VectorXd parameters_ = Eigen::VectorXd::Zero(2);
};

}  // namespace safetune::ensemble
