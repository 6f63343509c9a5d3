// Adam: first-order stochastic optimizer over one flat parameter vector.
//
// Every trainable thing in engine/nn (Mlp, Lstm, the acquisition network) exposes its parameters
// as one flat Eigen::VectorXd with a gradient of the same layout, so one optimizer serves them all.
// Adam (Kingma & Ba 2015) keeps per-coordinate first and second moment estimates m, v and takes
//
//   g   <- clip(gradient)                       (optional: global L2-norm clipping)
//   m   <- β1 m + (1 − β1) g
//   v   <- β2 v + (1 − β2) g²
//   θ   <- θ − lr · m̂ / (sqrt(v̂) + ε),   m̂ = m / (1 − β1^t),  v̂ = v / (1 − β2^t)
//
// A gradient with a NaN or infinity is not applied (the step is skipped and reported), so one bad
// sample cannot poison the parameters; the caller decides whether to stop.
//
// Usage:
//   safetune::nn::Adam::Options options;
//   options.learning_rate = 1e-3;
//   options.max_gradient_norm = 10.0;           // 0 disables clipping
//   std::string why;
//   if (!options.IsValid(&why)) { ... }
//   safetune::nn::Adam adam(static_cast<int>(params.size()), options);
//   for (...) {
//     Eigen::VectorXd grad = ...;                // same size and layout as params
//     safetune::nn::Adam::StepReport r = adam.Step(grad, &params);
//     if (r.status != safetune::nn::AdamStepStatus::kApplied) { ... }
//   }
#pragma once

#include <string>

#include <Eigen/Core>

namespace safetune::nn {

enum class AdamStepStatus {
  kApplied = 0,            // parameters were updated
  kNonFiniteGradient = 1,  // gradient had NaN/Inf; nothing changed (moments, step count, params)
};
const char* ToString(AdamStepStatus status);

class Adam {
 public:
  struct Options {
    double learning_rate = 1e-3;  // > 0
    double beta1 = 0.9;           // in [0, 1)
    double beta2 = 0.999;         // in [0, 1)
    double epsilon = 1e-8;        // > 0
    // Global L2-norm clipping: when > 0 and ‖g‖₂ exceeds it, g is scaled to have this norm.
    // 0 disables clipping. Must be >= 0.
    double max_gradient_norm = 0.0;

    // False (and *why names the field) when a value is outside its range or not finite.
    bool IsValid(std::string* why) const;
  };

  struct StepReport {
    AdamStepStatus status = AdamStepStatus::kApplied;
    double gradient_norm = 0.0;  // ‖g‖₂ before clipping (NaN/Inf when non-finite)
    bool clipped = false;        // true when clipping scaled the gradient down
  };

  // num_parameters >= 0; precondition: options.IsValid().
  Adam(int num_parameters, const Options& options);

  // One Adam step. Preconditions: gradient.size() == params->size() == num_parameters().
  StepReport Step(const Eigen::VectorXd& gradient, Eigen::VectorXd* params);

  // Forgets the moments and the step count (as if freshly constructed).
  void Reset();

  int num_parameters() const { return static_cast<int>(m_.size()); }
  int step_count() const { return step_count_; }
  const Options& options() const { return options_; }
  // Changes the learning rate (schedules). Precondition: finite and > 0.
  void set_learning_rate(double learning_rate);
  const Eigen::VectorXd& first_moment() const { return m_; }
  const Eigen::VectorXd& second_moment() const { return v_; }
  // Restores a saved state (checkpoints). Preconditions: m and v have num_parameters() entries,
  // step_count >= 0.
  void RestoreState(const Eigen::VectorXd& m, const Eigen::VectorXd& v, int step_count);

 private:
  Options options_;
  Eigen::VectorXd m_;
  Eigen::VectorXd v_;
  Eigen::VectorXd clipped_;  // scratch, reused across steps
  int step_count_ = 0;
};

}  // namespace safetune::nn
