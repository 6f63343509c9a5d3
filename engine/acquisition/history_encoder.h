// HistoryEncoder: a session's history so far → the context embedding Z (algorithm.md §2).
//
// The meta-learned acquisition function Q(U, Z) scores a candidate action U in the context of
// everything observed for this subject. Z summarizes that context: an LSTM runs over one vector
// per observed step, and its last hidden state is concatenated with the mean and standard
// deviation of the actions and outcomes seen so far; one dense (linear) layer maps that feature
// vector to Z.
//
//   step vector  s_t = [action (A); outcome (O); model mean at the action (O);
//                       model std at the action (O)]                         (step_size = A + 3O)
//   x_t = (s_t − shift) ⊘ scale                           (fixed normalization, per entry)
//   h_T = LSTM(x_1 .. x_T)                                (hidden_size H; h_0 = 0)
//   m, sd = mean and population std over t of the first A + O entries of x_t
//   Z = W_z [h_T; m; sd] + b_z                            (embedding_size)
//
// Empty history (T = 0, no step observed yet): h_T = 0, m = 0 and sd = 0, so Z = b_z — the
// learned "nothing seen yet" embedding. A single step has sd = 0. No special-casing is needed by
// callers; Encode accepts a step_size × 0 matrix.
//
// The encoder owns its normalization constants (shift, scale): they are part of the trained
// artifact. Inputs are validated by CheckSteps (request data); Encode itself asserts.
//
// Usage:
//   HistoryEncoder encoder({.action_size = 1, .outcome_size = 1, .hidden_size = 32,
//                           .embedding_size = 16});
//   std::mt19937_64 rng(seed);
//   encoder.Initialize(&rng);
//   Eigen::MatrixXd steps(encoder.architecture().step_size(), t);     // one column per step
//   steps.col(k) = HistoryEncoder::MakeStep(action, outcome, mean, std);
//   HistoryEncoder::Workspace ws;
//   std::string why;
//   if (!encoder.CheckSteps(steps, &why)) { ... }
//   const Eigen::VectorXd& z = encoder.Encode(steps, &ws);
#pragma once

#include <random>
#include <string>

#include <Eigen/Core>

#include "engine/nn/dense.h"
#include "engine/nn/lstm.h"

namespace safetune::acquisition {

class HistoryEncoder {
 public:
  struct Architecture {
    int action_size = 1;      // A >= 1: entries of one step's action
    int outcome_size = 1;     // O >= 1: entries of one step's outcome
    int hidden_size = 32;     // LSTM width (spec range 32–64; any >= 1 accepted)
    int embedding_size = 16;  // size of Z (spec range 16–32; any >= 1 accepted)

    bool IsValid(std::string* why) const;
    bool operator==(const Architecture&) const = default;
    int step_size() const { return action_size + 3 * outcome_size; }
    int statistics_size() const { return 2 * (action_size + outcome_size); }  // [m; sd]
    int feature_size() const { return hidden_size + statistics_size(); }
  };

  // x = (s − shift) ⊘ scale. Both have step_size entries; scale > 0 and finite.
  struct Normalization {
    Eigen::VectorXd shift;
    Eigen::VectorXd scale;
  };

  // Forward cache; reuse across calls (no allocation once sized for the longest history).
  struct Workspace {
    Eigen::MatrixXd normalized;  // step_size × T
    nn::Lstm::Workspace lstm;
    Eigen::VectorXd feature;    // [h_T; m; sd], feature_size
    Eigen::VectorXd embedding;  // Z, embedding_size
  };

  HistoryEncoder() = default;
  // Zero weights, identity normalization. Precondition: architecture.IsValid().
  explicit HistoryEncoder(const Architecture& architecture);

  // The step vector [action; outcome; mean; std]. Preconditions: sizes match the architecture
  // the caller uses (not checked here; CheckSteps checks the assembled matrix).
  static Eigen::VectorXd MakeStep(const Eigen::VectorXd& action, const Eigen::VectorXd& outcome,
                                  const Eigen::VectorXd& model_mean,
                                  const Eigen::VectorXd& model_std);

  const Architecture& architecture() const { return architecture_; }

  // LSTM: Glorot with forget bias 1; projection: Glorot, zero bias.
  void Initialize(std::mt19937_64* rng);

  // False (and *why) when normalization has wrong sizes or a non-positive / non-finite scale.
  bool CheckNormalization(const Normalization& normalization, std::string* why) const;
  // Sets the normalization. Precondition: CheckNormalization().
  void set_normalization(const Normalization& normalization);
  const Normalization& normalization() const { return normalization_; }

  // False (and *why) when steps has the wrong number of rows or a non-finite entry.
  bool CheckSteps(const Eigen::Ref<const Eigen::MatrixXd>& steps, std::string* why) const;

  // Z for the history `steps` (step_size × T, T >= 0, raw units). Returns ws->embedding.
  const Eigen::VectorXd& Encode(const Eigen::Ref<const Eigen::MatrixXd>& steps,
                                Workspace* ws) const;

  // Z for every prefix of the history in one LSTM pass: column t of *embeddings is the Z of the
  // first t steps (t = 0 .. T), equal to Encode(steps.leftCols(t)). embedding_size × (T+1).
  void EncodeEveryPrefix(const Eigen::Ref<const Eigen::MatrixXd>& steps, Workspace* ws,
                         Eigen::MatrixXd* embeddings) const;

  // After Encode(steps, ws): grad (num_parameters entries) += dL/dθ given dz = dL/dZ.
  void Backward(const Workspace& ws, const Eigen::Ref<const Eigen::VectorXd>& dz,
                Eigen::Ref<Eigen::VectorXd> grad) const;

  // Trainable parameters: the LSTM's flat vector, then the projection's (weight col-major, bias).
  // Normalization constants are not parameters.
  int num_parameters() const;
  Eigen::VectorXd GetParameters() const;
  void GetParameters(Eigen::Ref<Eigen::VectorXd> out) const;
  void SetParameters(const Eigen::Ref<const Eigen::VectorXd>& params);

  const nn::Lstm& lstm() const { return lstm_; }
  nn::Lstm& mutable_lstm() { return lstm_; }  // shapes must not change
  const nn::Dense& projection() const { return projection_; }
  nn::Dense& mutable_projection() { return projection_; }  // shapes must not change

 private:
  Architecture architecture_;
  Normalization normalization_;
  nn::Lstm lstm_;
  nn::Dense projection_;  // embedding_size × feature_size
};

}  // namespace safetune::acquisition
