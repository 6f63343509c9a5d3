// LSTM cell unrolled over a sequence, with backpropagation through time.
//
// The history encoder (engine/acquisition) runs one LSTM over the per-step vectors of a session's
// history and uses the last hidden state. Training the encoder end to end (deep Q-learning) needs
// the gradient of a loss on that hidden state with respect to every LSTM weight; this class gives
// it exactly (BPTT), and also the gradient with respect to the inputs.
//
// Gates are stacked in the order [i; f; g; o] (input, forget, cell candidate, output), each of
// hidden_size rows:
//   a_t = W x_t + U h_{t−1} + b                               (4H)
//   i = σ(a_i), f = σ(a_f), g = tanh(a_g), o = σ(a_o)
//   c_t = f ⊙ c_{t−1} + i ⊙ g,     h_t = o ⊙ tanh(c_t),        h_0 = c_0 = 0.
// Flat parameter layout (for nn::Adam): W column-major, then U column-major, then b.
// Initialization: W and U Glorot-uniform per gate block, b = 0 except the forget-gate bias = 1
// (Jozefowicz et al. 2015), so the cell remembers by default.
//
// Usage:
//   safetune::nn::Lstm lstm({.input_size = 4, .hidden_size = 32});
//   std::mt19937_64 rng(1);
//   lstm.Initialize(&rng);
//   safetune::nn::Lstm::Workspace ws;
//   lstm.Forward(x, &ws);                                  // x: 4 × T, T >= 0
//   Eigen::VectorXd h = ws.hidden.col(ws.steps);           // h_T
//   Eigen::VectorXd grad = Eigen::VectorXd::Zero(lstm.num_parameters());
//   lstm.BackwardFinal(x, ws, dl_dh_T, grad, nullptr);    // grad += dL/dθ
#pragma once

#include <random>
#include <string>

#include <Eigen/Core>

namespace safetune::nn {

class Lstm {
 public:
  struct Architecture {
    int input_size = 0;    // D >= 1
    int hidden_size = 32;  // H >= 1

    bool IsValid(std::string* why) const;
    bool operator==(const Architecture&) const = default;
  };

  // Cache of one forward pass (reused across calls; no allocation once sized for the longest T).
  struct Workspace {
    int steps = 0;              // T of the last Forward
    Eigen::MatrixXd gates;      // 4H × T: activated gates [i; f; g; o] of every step
    Eigen::MatrixXd cell;       // H × (T+1): c_0 .. c_T (column 0 is zero)
    Eigen::MatrixXd hidden;     // H × (T+1): h_0 .. h_T (column 0 is zero)
    Eigen::MatrixXd tanh_cell;  // H × T: tanh(c_t), t = 1..T
  };

  Lstm() = default;
  // Zero weights. Precondition: architecture.IsValid().
  explicit Lstm(const Architecture& architecture);

  const Architecture& architecture() const { return architecture_; }
  int input_size() const { return architecture_.input_size; }
  int hidden_size() const { return architecture_.hidden_size; }
  int num_parameters() const;

  // Weights: input (4H × D), recurrent (4H × H), bias (4H). Shapes must not be changed.
  Eigen::MatrixXd input_weight;
  Eigen::MatrixXd recurrent_weight;
  Eigen::VectorXd bias;

  void Initialize(std::mt19937_64* rng);

  // Runs the cell over the columns of x (D × T; T may be 0, then h_T = 0). Fills *ws.
  void Forward(const Eigen::Ref<const Eigen::MatrixXd>& x, Workspace* ws) const;

  // BPTT after Forward(x, ws). dh (H × T) holds the loss gradient with respect to each h_t
  // (t = 1..T, column t−1) through paths OTHER than the recurrence (BPTT adds that part).
  // grad (num_parameters entries) += dL/dθ; *dx = dL/dx (D × T) unless null.
  void Backward(const Eigen::Ref<const Eigen::MatrixXd>& x, const Workspace& ws,
                const Eigen::Ref<const Eigen::MatrixXd>& dh, Eigen::Ref<Eigen::VectorXd> grad,
                Eigen::MatrixXd* dx) const;
  // Same when only the last hidden state h_T carries a loss (dh_final: H). T == 0 adds nothing.
  void BackwardFinal(const Eigen::Ref<const Eigen::MatrixXd>& x, const Workspace& ws,
                     const Eigen::Ref<const Eigen::VectorXd>& dh_final,
                     Eigen::Ref<Eigen::VectorXd> grad, Eigen::MatrixXd* dx) const;

  Eigen::VectorXd GetParameters() const;
  void GetParameters(Eigen::Ref<Eigen::VectorXd> out) const;
  void SetParameters(const Eigen::Ref<const Eigen::VectorXd>& params);

 private:
  // dh == nullptr: only dh_final (on h_T) is non-zero.
  void BackwardImpl(const Eigen::Ref<const Eigen::MatrixXd>& x, const Workspace& ws,
                    const Eigen::Ref<const Eigen::MatrixXd>* dh,
                    const Eigen::Ref<const Eigen::VectorXd>* dh_final,
                    Eigen::Ref<Eigen::VectorXd> grad, Eigen::MatrixXd* dx) const;

  Architecture architecture_;
};

}  // namespace safetune::nn
