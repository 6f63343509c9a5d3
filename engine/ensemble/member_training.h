// Training one ensemble member on (standardized) data: ridge least squares for an affine member,
// and two trainers for an MLP member, Ceres Levenberg–Marquardt and Adam, that minimise the SAME
// objective
//
//   L(θ) = 1/(2n) Σ_i ‖f_θ(z_i) − y_i‖² + (λ/2) Σ_l ‖W_l‖²          (λ = weight_decay)
//
// so that the measured difference between them (docs/decisions/ensemble.md) is the optimizer's.
//
// Levenberg–Marquardt sees the problem as n · output_size residuals (f_o(z_i) − y_io)/√n plus
// √λ·W regularization residuals; each weight row (fan_in weights + bias) is one Ceres parameter
// block, and the Jacobian of residual (i, o) is hand-written (backpropagation from output o).
// Adam minimises L on shuffled mini-batches with the nn::Adam optimizer.
//
// Usage (Ensemble does this for each member; callers rarely need it directly):
//   MemberNetwork net(16, {32}, 12);
//   net.InitializeGlorot(&rng);
//   LevenbergMarquardtOptions lm;
//   MemberTrainingReport r = TrainLevenbergMarquardt(z, y, /*weight_decay=*/1e-3, lm, &net);
//   if (!r.usable) { ... r.message ... }
#pragma once

#include <random>
#include <string>
#include <vector>

#include <ceres/cost_function.h>
#include <ceres/types.h>
#include <Eigen/Core>

#include "engine/ensemble/member_network.h"

namespace safetune::ensemble {

struct LevenbergMarquardtOptions {
  int max_iterations = 30;            // >= 1: Ceres max_num_iterations
  double function_tolerance = 1e-7;   // > 0: Ceres function_tolerance (relative cost change)
  double gradient_tolerance = 1e-10;  // > 0
  double parameter_tolerance = 1e-8;  // > 0
  // Linear solver of each LM step. DENSE_QR, DENSE_NORMAL_CHOLESKY, SPARSE_NORMAL_CHOLESKY, CGNR
  // are accepted (measured in docs/performance/ensemble.md).
  ceres::LinearSolverType linear_solver = ceres::DENSE_NORMAL_CHOLESKY;
  double max_time_seconds = 10.0;  // > 0: wall-clock cap per member

  bool IsValid(std::string* why) const;
};

struct AdamTrainingOptions {
  int max_epochs = 400;               // >= 1
  int batch_size = 32;                // >= 1; a batch larger than n means full-batch steps
  double learning_rate = 3e-2;        // > 0, initial
  double final_learning_rate = 3e-3;  // > 0: lr decays geometrically to this at max_epochs
  // Early stop: every check_every epochs the full-data loss L is evaluated; training stops when it
  // improved by less than relative_tolerance · L since the previous check.
  int check_every = 20;              // >= 1
  double relative_tolerance = 1e-4;  // >= 0 (0 = never stop early)
  double max_gradient_norm = 0.0;    // >= 0, passed to nn::Adam (0 = no clipping)

  bool IsValid(std::string* why) const;
};

struct MemberTrainingReport {
  bool usable = false;        // parameters are finite and the trainer did not fail
  bool converged = false;     // stopped on a tolerance (not on an iteration/epoch/time limit)
  int iterations = 0;         // LM iterations or Adam epochs (informational)
  double initial_loss = 0.0;  // L before training
  double final_loss = 0.0;    // L after training
  std::string message;
};

// Closed-form ridge regression for an affine member (net->num_layers() == 1):
// minimises the objective above with λ = ridge on the weights (never the bias).
// inputs: input_size x n, targets: output_size x n. ridge >= 0; with ridge == 0 and a singular
// system the report is not usable.
MemberTrainingReport FitRidge(const Eigen::MatrixXd& inputs, const Eigen::MatrixXd& targets,
                              double ridge, MemberNetwork* net);

// Levenberg–Marquardt (Ceres) from the current parameters of *net. Preconditions: shapes match,
// n >= 1, options.IsValid().
MemberTrainingReport TrainLevenbergMarquardt(const Eigen::MatrixXd& inputs,
                                             const Eigen::MatrixXd& targets, double weight_decay,
                                             const LevenbergMarquardtOptions& options,
                                             MemberNetwork* net);

// Adam on mini-batches (order drawn from *rng) from the current parameters of *net.
MemberTrainingReport TrainAdam(const Eigen::MatrixXd& inputs, const Eigen::MatrixXd& targets,
                               double weight_decay, const AdamTrainingOptions& options,
                               std::mt19937_64* rng, MemberNetwork* net);

// The Ceres residuals of TrainLevenbergMarquardt, public so that their hand-written Jacobians can
// be checked against finite differences and reused in other Ceres problems.
//
// MlpOutputResidual: one residual (f_o(z) − y) · scale for one sample z and one output o of a
// network with layer sizes `sizes` (input, hidden..., output). Parameter blocks, in order: every
// row of every hidden layer (layer by layer, row by row; size fan_in + 1: weights then bias), then
// row o of the output layer, then (linear_skip) row o of the skip S (size input_size). Does NOT
// take ownership of `sizes` or `z`; both must outlive it.
class MlpOutputResidual final : public ceres::CostFunction {
 public:
  MlpOutputResidual(const std::vector<int>* sizes, const double* z, double y, double scale,
                    bool linear_skip = false);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  const std::vector<int>* sizes_;
  const double* z_;
  double y_;
  double scale_;
  bool linear_skip_;
};

// WeightDecayResidual: √λ · w for the fan_in weights of one row block of size fan_in + 1 (weights
// then a bias, which is not decayed) or, with has_bias = false, of size fan_in (a skip row).
class WeightDecayResidual final : public ceres::CostFunction {
 public:
  WeightDecayResidual(int fan_in, double sqrt_lambda, bool has_bias = true);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  int fan_in_;
  int block_size_;
  double sqrt_lambda_;
};

}  // namespace safetune::ensemble
