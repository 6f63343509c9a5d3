#include "engine/ensemble/member_training.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <numeric>
#include <vector>

#include <ceres/problem.h>
#include <ceres/solver.h>
#include <Eigen/Cholesky>

#include "engine/common/fail.h"
#include "engine/nn/adam.h"

namespace safetune::ensemble {

MlpOutputResidual::MlpOutputResidual(const std::vector<int>* sizes, const double* z, double y,
                                     double scale, bool linear_skip)
    : sizes_(sizes), z_(z), y_(y), scale_(scale), linear_skip_(linear_skip) {
  set_num_residuals(1);
  const int num_layers = static_cast<int>(sizes_->size()) - 1;
  for (int l = 0; l + 1 < num_layers; ++l) {
    for (int j = 0; j < (*sizes_)[l + 1]; ++j) {
      mutable_parameter_block_sizes()->push_back((*sizes_)[l] + 1);
    }
  }
  mutable_parameter_block_sizes()->push_back((*sizes_)[num_layers - 1] + 1);
  if (linear_skip_) mutable_parameter_block_sizes()->push_back((*sizes_)[0]);
}

bool MlpOutputResidual::Evaluate(double const* const* parameters, double* residuals,
                                 double** jacobians) const {
  const std::vector<int>& sizes = *sizes_;
  const int num_layers = static_cast<int>(sizes.size()) - 1;
  // acts[l] = input of weight layer l (acts[0] = z).
  std::vector<std::vector<double>> acts(num_layers);
  acts[0].assign(z_, z_ + sizes[0]);
  int block = 0;
  for (int l = 0; l + 1 < num_layers; ++l) {
    const int fan_in = sizes[l];
    acts[l + 1].resize(sizes[l + 1]);
    for (int j = 0; j < sizes[l + 1]; ++j, ++block) {
      const double* row = parameters[block];
      double p = row[fan_in];
      for (int k = 0; k < fan_in; ++k) p += row[k] * acts[l][k];
      acts[l + 1][j] = std::tanh(p);
    }
  }
  const int out_block = block;
  const int last_in = sizes[num_layers - 1];
  const double* out_row = parameters[out_block];
  double value = out_row[last_in];
  for (int k = 0; k < last_in; ++k) value += out_row[k] * acts[num_layers - 1][k];
  const int skip_block = out_block + 1;
  if (linear_skip_) {
    for (int k = 0; k < sizes[0]; ++k) value += parameters[skip_block][k] * z_[k];
  }
  residuals[0] = (value - y_) * scale_;
  if (jacobians == nullptr) return true;

  if (linear_skip_ && jacobians[skip_block] != nullptr) {
    for (int k = 0; k < sizes[0]; ++k) jacobians[skip_block][k] = scale_ * z_[k];
  }

  if (jacobians[out_block] != nullptr) {
    for (int k = 0; k < last_in; ++k) jacobians[out_block][k] = scale_ * acts[num_layers - 1][k];
    jacobians[out_block][last_in] = scale_;
  }
  if (num_layers == 1) return true;
  // delta[j] = ∂r/∂(pre-activation j) of the hidden layer being processed.
  std::vector<double> delta(last_in);
  for (int j = 0; j < last_in; ++j) {
    const double a = acts[num_layers - 1][j];
    delta[j] = scale_ * out_row[j] * (1.0 - a * a);
  }
  // Block index of row 0 of each hidden layer.
  std::vector<int> first_block(num_layers, 0);
  for (int l = 1; l + 1 < num_layers; ++l) first_block[l] = first_block[l - 1] + sizes[l];
  for (int l = num_layers - 2; l >= 0; --l) {
    const int fan_in = sizes[l];
    for (int j = 0; j < sizes[l + 1]; ++j) {
      double* jac = jacobians[first_block[l] + j];
      if (jac == nullptr) continue;
      for (int k = 0; k < fan_in; ++k) jac[k] = delta[j] * acts[l][k];
      jac[fan_in] = delta[j];
    }
    if (l == 0) break;
    std::vector<double> previous(fan_in, 0.0);
    for (int j = 0; j < sizes[l + 1]; ++j) {
      const double* row = parameters[first_block[l] + j];
      for (int k = 0; k < fan_in; ++k) previous[k] += row[k] * delta[j];
    }
    for (int k = 0; k < fan_in; ++k) {
      const double a = acts[l][k];
      previous[k] *= 1.0 - a * a;
    }
    delta.swap(previous);
  }
  return true;
}

WeightDecayResidual::WeightDecayResidual(int fan_in, double sqrt_lambda, bool has_bias)
    : fan_in_(fan_in), block_size_(has_bias ? fan_in + 1 : fan_in), sqrt_lambda_(sqrt_lambda) {
  set_num_residuals(fan_in);
  mutable_parameter_block_sizes()->push_back(block_size_);
}

bool WeightDecayResidual::Evaluate(double const* const* parameters, double* residuals,
                                   double** jacobians) const {
  for (int k = 0; k < fan_in_; ++k) residuals[k] = sqrt_lambda_ * parameters[0][k];
  if (jacobians != nullptr && jacobians[0] != nullptr) {
    std::fill(jacobians[0], jacobians[0] + fan_in_ * block_size_, 0.0);
    for (int k = 0; k < fan_in_; ++k) jacobians[0][k * block_size_ + k] = sqrt_lambda_;
  }
  return true;
}
bool LevenbergMarquardtOptions::IsValid(std::string* why) const {
  if (max_iterations < 1) return Fail(why, "max_iterations must be >= 1");
  if (!(function_tolerance > 0.0) || !std::isfinite(function_tolerance)) {
    return Fail(why, "function_tolerance must be finite and > 0");
  }
  if (!(gradient_tolerance > 0.0) || !std::isfinite(gradient_tolerance)) {
    return Fail(why, "gradient_tolerance must be finite and > 0");
  }
  if (!(parameter_tolerance > 0.0) || !std::isfinite(parameter_tolerance)) {
    return Fail(why, "parameter_tolerance must be finite and > 0");
  }
  if (linear_solver != ceres::DENSE_QR && linear_solver != ceres::DENSE_NORMAL_CHOLESKY &&
      linear_solver != ceres::SPARSE_NORMAL_CHOLESKY && linear_solver != ceres::CGNR) {
    return Fail(why,
                "linear_solver must be DENSE_QR, DENSE_NORMAL_CHOLESKY, SPARSE_NORMAL_CHOLESKY "
                "or CGNR");
  }
  if (!(max_time_seconds > 0.0) || !std::isfinite(max_time_seconds)) {
    return Fail(why, "max_time_seconds must be finite and > 0");
  }
  return true;
}

bool AdamTrainingOptions::IsValid(std::string* why) const {
  if (max_epochs < 1) return Fail(why, "max_epochs must be >= 1");
  if (batch_size < 1) return Fail(why, "batch_size must be >= 1");
  if (!(learning_rate > 0.0) || !std::isfinite(learning_rate)) {
    return Fail(why, "learning_rate must be finite and > 0");
  }
  if (!(final_learning_rate > 0.0) || !std::isfinite(final_learning_rate)) {
    return Fail(why, "final_learning_rate must be finite and > 0");
  }
  if (check_every < 1) return Fail(why, "check_every must be >= 1");
  if (!(relative_tolerance >= 0.0) || !std::isfinite(relative_tolerance)) {
    return Fail(why, "relative_tolerance must be finite and >= 0");
  }
  if (!(max_gradient_norm >= 0.0) || !std::isfinite(max_gradient_norm)) {
    return Fail(why, "max_gradient_norm must be finite and >= 0");
  }
  return true;
}

MemberTrainingReport FitRidge(const Eigen::MatrixXd& inputs, const Eigen::MatrixXd& targets,
                              double ridge, MemberNetwork* net) {
  assert(net->num_layers() == 1);
  assert(inputs.rows() == net->input_size() && targets.rows() == net->output_size());
  assert(inputs.cols() == targets.cols() && inputs.cols() >= 1);
  MemberTrainingReport report;
  report.initial_loss = net->LossAndGradient(inputs, targets, ridge, nullptr);
  const double n = static_cast<double>(inputs.cols());
  const Eigen::VectorXd z_mean = inputs.rowwise().mean();
  const Eigen::VectorXd y_mean = targets.rowwise().mean();
  const Eigen::MatrixXd zc = inputs.colwise() - z_mean;
  const Eigen::MatrixXd yc = targets.colwise() - y_mean;
  Eigen::MatrixXd gram = zc * zc.transpose();
  gram.diagonal().array() += n * ridge;
  const Eigen::LLT<Eigen::MatrixXd> llt(gram);
  if (llt.info() != Eigen::Success) {
    report.message = "ridge normal equations are singular (ridge = 0 with collinear inputs)";
    return report;
  }
  const Eigen::MatrixXd weight_t = llt.solve(zc * yc.transpose());  // input x output
  const Eigen::MatrixXd weight = weight_t.transpose();
  const Eigen::VectorXd bias = y_mean - weight * z_mean;
  std::vector<DenseLayerWeights> layers(1);
  layers[0].weight = weight;
  layers[0].bias = bias;
  std::string why;
  if (!MemberNetwork::FromLayers(layers, nullptr, net, &why)) {
    report.message = "ridge solution not usable: " + why;
    return report;
  }
  report.final_loss = net->LossAndGradient(inputs, targets, ridge, nullptr);
  report.usable = std::isfinite(report.final_loss);
  report.converged = report.usable;
  report.iterations = 1;
  report.message = report.usable ? "closed-form ridge solution" : "non-finite ridge loss";
  return report;
}

MemberTrainingReport TrainLevenbergMarquardt(const Eigen::MatrixXd& inputs,
                                             const Eigen::MatrixXd& targets, double weight_decay,
                                             const LevenbergMarquardtOptions& options,
                                             MemberNetwork* net) {
  assert(inputs.rows() == net->input_size() && targets.rows() == net->output_size());
  assert(inputs.cols() == targets.cols() && inputs.cols() >= 1);
  const int n = static_cast<int>(inputs.cols());
  const int num_layers = net->num_layers();
  std::vector<int> sizes;
  sizes.push_back(net->input_size());
  for (int h : net->hidden_sizes()) sizes.push_back(h);
  sizes.push_back(net->output_size());

  double* theta = net->mutable_parameters()->data();
  std::vector<double*> hidden_blocks;
  for (int l = 0; l + 1 < num_layers; ++l) {
    for (int j = 0; j < net->fan_out(l); ++j) hidden_blocks.push_back(theta + net->RowOffset(l, j));
  }
  // Column-major copy so that sample i's input is contiguous.
  const Eigen::MatrixXd z = inputs;
  const double scale = 1.0 / std::sqrt(static_cast<double>(n));

  ceres::Problem problem;
  std::vector<double*> blocks = hidden_blocks;
  const size_t out_index = blocks.size();
  blocks.push_back(nullptr);
  if (net->has_skip()) blocks.push_back(nullptr);
  for (int i = 0; i < n; ++i) {
    for (int o = 0; o < net->output_size(); ++o) {
      blocks[out_index] = theta + net->RowOffset(num_layers - 1, o);
      if (net->has_skip()) blocks[out_index + 1] = theta + net->SkipOffset(o);
      problem.AddResidualBlock(
          new MlpOutputResidual(&sizes, z.data() + static_cast<Eigen::Index>(i) * z.rows(),
                                targets(o, i), scale, net->has_skip()),
          nullptr, blocks);
    }
  }
  if (weight_decay > 0.0) {
    const double sqrt_lambda = std::sqrt(weight_decay);
    for (int l = 0; l < num_layers; ++l) {
      for (int j = 0; j < net->fan_out(l); ++j) {
        problem.AddResidualBlock(new WeightDecayResidual(net->fan_in(l), sqrt_lambda), nullptr,
                                 theta + net->RowOffset(l, j));
      }
    }
    if (net->has_skip()) {
      for (int o = 0; o < net->output_size(); ++o) {
        problem.AddResidualBlock(
            new WeightDecayResidual(net->input_size(), sqrt_lambda, /*has_bias=*/false), nullptr,
            theta + net->SkipOffset(o));
      }
    }
  }

  ceres::Solver::Options solver_options;
  solver_options.minimizer_type = ceres::TRUST_REGION;
  solver_options.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  solver_options.linear_solver_type = options.linear_solver;
  if (options.linear_solver == ceres::CGNR) solver_options.preconditioner_type = ceres::JACOBI;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.function_tolerance = options.function_tolerance;
  solver_options.gradient_tolerance = options.gradient_tolerance;
  solver_options.parameter_tolerance = options.parameter_tolerance;
  solver_options.max_solver_time_in_seconds = options.max_time_seconds;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;

  MemberTrainingReport report;
  std::string why;
  if (!solver_options.IsValid(&why)) {
    report.message = "Ceres rejected the solver options: " + why;
    return report;
  }
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  report.initial_loss = summary.initial_cost;
  report.final_loss = summary.final_cost;
  report.iterations = static_cast<int>(summary.iterations.size());
  report.usable = summary.IsSolutionUsable() && net->AllFinite();
  report.converged = report.usable && summary.termination_type == ceres::CONVERGENCE;
  report.message = summary.message;
  return report;
}

MemberTrainingReport TrainAdam(const Eigen::MatrixXd& inputs, const Eigen::MatrixXd& targets,
                               double weight_decay, const AdamTrainingOptions& options,
                               std::mt19937_64* rng, MemberNetwork* net) {
  assert(inputs.rows() == net->input_size() && targets.rows() == net->output_size());
  assert(inputs.cols() == targets.cols() && inputs.cols() >= 1);
  const int n = static_cast<int>(inputs.cols());
  const int batch = std::min(options.batch_size, n);
  MemberTrainingReport report;
  report.initial_loss = net->LossAndGradient(inputs, targets, weight_decay, nullptr);

  nn::Adam::Options adam_options;
  adam_options.learning_rate = options.learning_rate;
  adam_options.max_gradient_norm = options.max_gradient_norm;
  nn::Adam adam(net->num_parameters(), adam_options);
  Eigen::VectorXd* theta = net->mutable_parameters();
  Eigen::VectorXd gradient(net->num_parameters());
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  Eigen::MatrixXd z_batch(inputs.rows(), batch);
  Eigen::MatrixXd y_batch(targets.rows(), batch);
  const double decay = std::log(options.final_learning_rate / options.learning_rate) /
                       static_cast<double>(options.max_epochs);
  double last_check = report.initial_loss;
  int skipped = 0;
  int epoch = 0;
  while (epoch < options.max_epochs) {
    adam.set_learning_rate(options.learning_rate * std::exp(decay * epoch));
    std::shuffle(order.begin(), order.end(), *rng);
    for (int start = 0; start < n; start += batch) {
      const int size = std::min(batch, n - start);
      if (size != z_batch.cols()) {
        z_batch.resize(Eigen::NoChange, size);
        y_batch.resize(Eigen::NoChange, size);
      }
      for (int c = 0; c < size; ++c) {
        z_batch.col(c) = inputs.col(order[start + c]);
        y_batch.col(c) = targets.col(order[start + c]);
      }
      net->LossAndGradient(z_batch, y_batch, weight_decay, &gradient);
      const nn::Adam::StepReport step = adam.Step(gradient, theta);
      if (step.status != nn::AdamStepStatus::kApplied) ++skipped;
      if (z_batch.cols() != batch) {
        z_batch.resize(Eigen::NoChange, batch);
        y_batch.resize(Eigen::NoChange, batch);
      }
    }
    ++epoch;
    if (epoch % options.check_every == 0 && epoch < options.max_epochs) {
      const double loss = net->LossAndGradient(inputs, targets, weight_decay, nullptr);
      if (!std::isfinite(loss)) break;
      if (last_check - loss < options.relative_tolerance * loss) {
        report.converged = true;
        break;
      }
      last_check = loss;
    }
  }
  report.iterations = epoch;
  report.final_loss = net->LossAndGradient(inputs, targets, weight_decay, nullptr);
  report.usable = std::isfinite(report.final_loss) && net->AllFinite();
  if (!report.usable) {
    report.converged = false;
    report.message = "Adam diverged (non-finite loss or parameters)";
  } else {
    report.message = std::string(report.converged ? "loss stalled within relative_tolerance"
                                                  : "epoch limit reached") +
                     " after " + std::to_string(epoch) + " epochs";
    if (skipped > 0) report.message += ", " + std::to_string(skipped) + " non-finite steps skipped";
  }
  return report;
}

}  // namespace safetune::ensemble
