// Dense layers, ReLU, a multi-layer perceptron and regression losses, with exact gradients.
//
// These are the small building blocks of every network in safetune: the ensemble's dynamics
// models (engine/ensemble), the Q-function and history encoder (engine/acquisition). They are
// plain data plus forward/backward functions; training state (Adam moments) lives elsewhere.
//
// Conventions used throughout engine/nn:
//   * A batch is a matrix whose COLUMNS are samples: x is (input_size × N). A single sample is an
//     Eigen::VectorXd (N = 1); every batch function also accepts a VectorXd.
//   * Backward functions ADD parameter gradients into the caller's buffers (so gradients can be
//     accumulated over time steps and samples; zero them first) and OVERWRITE the input gradient.
//   * Flat parameter layout of a Dense layer: weight in column-major order, then bias. An Mlp's
//     flat vector is its layers' flat vectors, first layer first. Gradients use the same layout,
//     which is what nn::Adam consumes.
//   * Initialization is seeded (std::mt19937_64) and bit-reproducible (engine/nn/random.h).
//
// Usage:
//   std::mt19937_64 rng(7);
//   safetune::nn::Mlp net({.input_size = 3, .hidden_sizes = {32, 32}, .output_size = 1});
//   net.Initialize(safetune::nn::InitScheme::kHe, &rng);
//   safetune::nn::Mlp::Workspace ws;
//   const Eigen::MatrixXd& y = net.Forward(x, &ws);            // x: 3 × N, y: 1 × N
//   Eigen::MatrixXd dy;
//   double loss = safetune::nn::MeanSquaredError(y, target, &dy);
//   Eigen::VectorXd grad = Eigen::VectorXd::Zero(net.num_parameters());
//   net.Backward(ws, dy, grad, nullptr);                       // grad += dLoss/dParams
//   adam.Step(grad, &params) ... net.SetParameters(params);
#pragma once

#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/nn/relu_network.h"

namespace safetune::nn {

enum class InitScheme {
  kHe = 0,      // weights ~ N(0, 2 / fan_in)                (for layers followed by ReLU)
  kGlorot = 1,  // weights ~ U(−a, a), a = sqrt(6 / (fan_in + fan_out))
  kZero = 2,    // all zeros
};
const char* ToString(InitScheme scheme);
// Parses "he", "glorot", "zero"; false when the name is unknown.
bool FromString(const std::string& name, InitScheme* scheme);

// ---------------------------------------------------------------------------------------------
// Dense (fully connected, affine) layer: y = W x + b.
struct Dense {
  Eigen::MatrixXd weight;  // output_size × input_size
  Eigen::VectorXd bias;    // output_size

  Dense() = default;
  // Zero weights of the given shape. Precondition: sizes >= 1.
  Dense(int input_size, int output_size);

  int input_size() const { return static_cast<int>(weight.cols()); }
  int output_size() const { return static_cast<int>(weight.rows()); }
  int num_parameters() const { return static_cast<int>(weight.size() + bias.size()); }

  // y = W x + b column by column. x: input_size × N; *y is resized to output_size × N.
  void Forward(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::MatrixXd* y) const;
  void Forward(const Eigen::VectorXd& x, Eigen::VectorXd* y) const;

  // Given x (input_size × N) and dy = dL/dy (output_size × N):
  //   dweight += dy xᵀ   (output_size × input_size)
  //   dbias   += Σ_n dy(:, n)
  //   *dinput  = Wᵀ dy   (input_size × N; resized; skipped when dinput is null)
  void Backward(const Eigen::Ref<const Eigen::MatrixXd>& x,
                const Eigen::Ref<const Eigen::MatrixXd>& dy, Eigen::Ref<Eigen::MatrixXd> dweight,
                Eigen::Ref<Eigen::VectorXd> dbias, Eigen::MatrixXd* dinput) const;
  // Same, writing the weight and bias gradients into a flat buffer of num_parameters() entries
  // (layout: weight column-major, then bias) — typically a segment of a network's gradient.
  void BackwardFlat(const Eigen::Ref<const Eigen::MatrixXd>& x,
                    const Eigen::Ref<const Eigen::MatrixXd>& dy, Eigen::Ref<Eigen::VectorXd> grad,
                    Eigen::MatrixXd* dinput) const;

  // Weights drawn by the scheme; bias set to zero.
  void Initialize(InitScheme scheme, std::mt19937_64* rng);

  // Flat parameters. Preconditions: out / params have num_parameters() entries.
  void GetParameters(Eigen::Ref<Eigen::VectorXd> out) const;
  void SetParameters(const Eigen::Ref<const Eigen::VectorXd>& params);
};

// ---------------------------------------------------------------------------------------------
// ReLU, element-wise: h = max(0, v). The derivative at v = 0 is taken as 0.
void Relu(const Eigen::Ref<const Eigen::MatrixXd>& v, Eigen::MatrixXd* h);
// dv = dh ⊙ [v > 0]. v is the PRE-activation; shapes equal; *dv resized.
void ReluBackward(const Eigen::Ref<const Eigen::MatrixXd>& v,
                  const Eigen::Ref<const Eigen::MatrixXd>& dh, Eigen::MatrixXd* dv);

// ---------------------------------------------------------------------------------------------
// Multi-layer perceptron: Dense → ReLU → … → Dense (last layer linear).
//   a_0 = x;  v_k = W_k a_{k−1} + b_k;  a_k = relu(v_k) for k < L;  y = v_L.
class Mlp {
 public:
  struct Architecture {
    int input_size = 0;             // >= 1
    std::vector<int> hidden_sizes;  // each >= 1; may be empty (then the Mlp is one affine map)
    int output_size = 1;            // >= 1

    bool IsValid(std::string* why) const;
    bool operator==(const Architecture&) const = default;
  };

  // Per-call cache for Backward; reuse one across calls to avoid allocations.
  struct Workspace {
    std::vector<Eigen::MatrixXd> pre;   // v_k, k = 1..L  (pre[k-1]); pre.back() is the output y
    std::vector<Eigen::MatrixXd> post;  // a_k, k = 0..L-1 (post[0] = x)
  };

  Mlp() = default;
  // Zero weights. Precondition: architecture.IsValid().
  explicit Mlp(const Architecture& architecture);

  const Architecture& architecture() const { return architecture_; }
  int input_size() const { return architecture_.input_size; }
  int output_size() const { return architecture_.output_size; }
  int num_parameters() const;
  const std::vector<Dense>& layers() const { return layers_; }
  std::vector<Dense>& mutable_layers() { return layers_; }  // shapes must not change

  // Hidden layers use `scheme`; the output layer uses Glorot when scheme is kHe (a linear output
  // layer is not followed by a ReLU), otherwise `scheme`. Biases zero.
  void Initialize(InitScheme scheme, std::mt19937_64* rng);

  // Forward pass on a batch x (input_size × N). Returns ws->pre.back() (output_size × N).
  const Eigen::MatrixXd& Forward(const Eigen::Ref<const Eigen::MatrixXd>& x, Workspace* ws) const;
  // Convenience single-sample forward with a scalar output. Precondition: output_size() == 1.
  double ForwardScalar(const Eigen::VectorXd& x, Workspace* ws) const;

  // Backward pass after Forward(x, ws). dy: output_size × N (dL/dy).
  // grad (num_parameters entries) += dL/dparams; *dx = dL/dx (input_size × N) unless null.
  void Backward(const Workspace& ws, const Eigen::Ref<const Eigen::MatrixXd>& dy,
                Eigen::Ref<Eigen::VectorXd> grad, Eigen::MatrixXd* dx) const;

  // Jacobian dy/dx at one point (output_size × input_size). Where a pre-activation is exactly 0
  // the ReLU derivative is taken as 0.
  Eigen::MatrixXd InputJacobian(const Eigen::VectorXd& x, Workspace* ws) const;

  // Flat parameters (layout in the header comment).
  Eigen::VectorXd GetParameters() const;
  void GetParameters(Eigen::Ref<Eigen::VectorXd> out) const;
  void SetParameters(const Eigen::Ref<const Eigen::VectorXd>& params);

  // The same network as a ReluNetwork (hand-over type). Precondition: output_size() == 1.
  ReluNetwork ToReluNetwork() const;

 private:
  Architecture architecture_;
  std::vector<Dense> layers_;
};

// ---------------------------------------------------------------------------------------------
// Losses. Both average over ALL entries of the prediction (rows × columns), so the value does not
// depend on batch size. prediction and target have equal shapes; *grad = dL/dprediction is
// resized to that shape.

// L = mean((p − t)²); dL/dp = 2 (p − t) / count.
double MeanSquaredError(const Eigen::Ref<const Eigen::MatrixXd>& prediction,
                        const Eigen::Ref<const Eigen::MatrixXd>& target);
double MeanSquaredError(const Eigen::Ref<const Eigen::MatrixXd>& prediction,
                        const Eigen::Ref<const Eigen::MatrixXd>& target, Eigen::MatrixXd* grad);
double MeanSquaredError(const Eigen::Ref<const Eigen::MatrixXd>& prediction,
                        const Eigen::Ref<const Eigen::MatrixXd>& target, Eigen::VectorXd* grad);

// Huber with threshold delta > 0, on r = p − t:
//   ℓ(r) = r²/2 if |r| <= delta, else delta (|r| − delta/2);   L = mean ℓ;
//   dL/dp = clamp(r, −delta, delta) / count.
double HuberLoss(const Eigen::Ref<const Eigen::MatrixXd>& prediction,
                 const Eigen::Ref<const Eigen::MatrixXd>& target, double delta);
double HuberLoss(const Eigen::Ref<const Eigen::MatrixXd>& prediction,
                 const Eigen::Ref<const Eigen::MatrixXd>& target, double delta,
                 Eigen::MatrixXd* grad);
double HuberLoss(const Eigen::Ref<const Eigen::MatrixXd>& prediction,
                 const Eigen::Ref<const Eigen::MatrixXd>& target, double delta,
                 Eigen::VectorXd* grad);

}  // namespace safetune::nn
