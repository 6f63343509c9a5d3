#include "engine/gp/gaussian_process.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <sstream>
#include <utility>
#include <vector>

#include <ceres/first_order_function.h>
#include <ceres/gradient_problem.h>
#include <ceres/gradient_problem_solver.h>

#include "engine/common/fail.h"
#include "engine/common/json_double.h"
#include "engine/gp/marginal_likelihood.h"

namespace safetune::gp {

// ---------------------------------------------------------------------------------------------
// Enums and summaries.

std::string_view ToString(Scaling s) {
  switch (s) {
    case Scaling::kNone: return "none";
    case Scaling::kStandardize: return "standardize";
  }
  return "unknown";
}

std::optional<Scaling> ScalingFromString(std::string_view name) {
  for (Scaling s : {Scaling::kNone, Scaling::kStandardize}) {
    if (ToString(s) == name) return s;
  }
  return std::nullopt;
}

std::string_view ToString(ConditionStatus s) {
  switch (s) {
    case ConditionStatus::kOk: return "ok";
    case ConditionStatus::kInvalidInput: return "invalid_input";
    case ConditionStatus::kNotPositiveDefinite: return "not_positive_definite";
  }
  return "unknown";
}

std::optional<ConditionStatus> ConditionStatusFromString(std::string_view name) {
  for (ConditionStatus s : {ConditionStatus::kOk, ConditionStatus::kInvalidInput,
                            ConditionStatus::kNotPositiveDefinite}) {
    if (ToString(s) == name) return s;
  }
  return std::nullopt;
}

std::string_view ToString(FitStatus s) {
  switch (s) {
    case FitStatus::kConverged: return "converged";
    case FitStatus::kMaxIterations: return "max_iterations";
    case FitStatus::kFailed: return "failed";
    case FitStatus::kInvalidOptions: return "invalid_options";
  }
  return "unknown";
}

std::optional<FitStatus> FitStatusFromString(std::string_view name) {
  for (FitStatus s : {FitStatus::kConverged, FitStatus::kMaxIterations, FitStatus::kFailed,
                      FitStatus::kInvalidOptions}) {
    if (ToString(s) == name) return s;
  }
  return std::nullopt;
}

std::string ConditionSummary::BriefReport() const {
  std::ostringstream out;
  out << "GP condition: " << ToString(status) << (rank_one_update ? " (rank-one update)" : "")
      << ", jitter " << jitter;
  if (!message.empty()) out << ": " << message;
  return out.str();
}

std::string FitSummary::BriefReport() const {
  std::ostringstream out;
  out << "GP fit: " << ToString(status) << ", log posterior " << log_posterior << ", "
      << starts_converged << "/" << starts_used << " starts converged, " << iterations
      << " iterations, jitter " << jitter;
  if (!message.empty()) out << ": " << message;
  return out.str();
}

bool FitOptions::IsValid(std::string* why) const {
  auto fail = [why](const char* msg) {
    if (why) *why = msg;
    return false;
  };
  if (num_starts < 1) return fail("fit.num_starts must be >= 1");
  if (max_iterations < 1) return fail("fit.max_iterations must be >= 1");
  if (!(gradient_tolerance >= 0.0 && std::isfinite(gradient_tolerance))) {
    return fail("fit.gradient_tolerance must be finite and >= 0");
  }
  if (!(function_tolerance >= 0.0 && std::isfinite(function_tolerance))) {
    return fail("fit.function_tolerance must be finite and >= 0");
  }
  if (!(parameter_tolerance >= 0.0 && std::isfinite(parameter_tolerance))) {
    return fail("fit.parameter_tolerance must be finite and >= 0");
  }
  return true;
}

bool GaussianProcess::Options::IsValid(std::string* why) const {
  if (input_dim < 1) {
    if (why) *why = "input_dim must be >= 1";
    return false;
  }
  if (!prior.IsValid(why) || !jitter.IsValid(why)) return false;
  if (initial) {
    if (!initial->IsValid(why)) return false;
    if (initial->input_dim() != input_dim) {
      if (why) *why = "initial.length_scales must have input_dim entries";
      return false;
    }
  }
  return true;
}

GaussianProcess::Options AdmetsGpOptions() {
  GaussianProcess::Options options;
  options.kernel = KernelType::kSquaredExponential;
  options.input_dim = 1;
  options.prior = SafeOptAdmetsPrior();
  return options;
}

// ---------------------------------------------------------------------------------------------
// Parameter transforms between raw units and the scaled working space.

namespace {

Eigen::VectorXd WorkingFromRaw(const Eigen::VectorXd& theta, const DataScaling& s) {
  const int d = static_cast<int>(s.input_scale.size());
  Eigen::VectorXd w(theta.size());
  w[MeanIndex()] = (theta[MeanIndex()] - s.output_shift) / s.output_scale;
  for (int k = 0; k < d; ++k) {
    w[LogLengthScaleIndex(k)] = theta[LogLengthScaleIndex(k)] - std::log(s.input_scale[k]);
  }
  const double log_out = std::log(s.output_scale);
  w[LogSignalStdIndex(d)] = theta[LogSignalStdIndex(d)] - log_out;
  w[LogNoiseStdIndex(d)] = theta[LogNoiseStdIndex(d)] - log_out;
  return w;
}

void RawFromWorking(const double* w, const DataScaling& s, double* theta) {
  const int d = static_cast<int>(s.input_scale.size());
  theta[MeanIndex()] = s.output_shift + s.output_scale * w[MeanIndex()];
  for (int k = 0; k < d; ++k) {
    theta[LogLengthScaleIndex(k)] = w[LogLengthScaleIndex(k)] + std::log(s.input_scale[k]);
  }
  const double log_out = std::log(s.output_scale);
  theta[LogSignalStdIndex(d)] = w[LogSignalStdIndex(d)] + log_out;
  theta[LogNoiseStdIndex(d)] = w[LogNoiseStdIndex(d)] + log_out;
}

// Room for the observations to come, so that AddObservation rarely reallocates.
int CapacityFor(int n) { return std::max(16, n + std::max(16, n / 2)); }

DataScaling ComputeScaling(const GaussianProcess::Options& options, const Eigen::MatrixXd& x,
                           const Eigen::VectorXd& y) {
  const int d = options.input_dim;
  const Eigen::Index n = y.size();
  DataScaling s;
  s.input_shift = Eigen::VectorXd::Zero(d);
  s.input_scale = Eigen::VectorXd::Ones(d);
  if (options.input_scaling == Scaling::kStandardize && n > 0) {
    s.input_shift = x.rowwise().mean();
    for (int k = 0; k < d; ++k) {
      const double var = (x.row(k).array() - s.input_shift[k]).square().mean();
      const double sd = std::sqrt(var);
      s.input_scale[k] = sd > 0.0 && std::isfinite(sd) ? sd : 1.0;
    }
  }
  if (options.output_scaling == Scaling::kStandardize && n > 0) {
    s.output_shift = y.mean();
    const double sd = std::sqrt((y.array() - s.output_shift).square().mean());
    s.output_scale = sd > 0.0 && std::isfinite(sd) ? sd : 1.0;
  }
  return s;
}

// −log posterior in raw units, as a function of the working-space θ.
class NegativeLogPosterior final : public ceres::FirstOrderFunction {
 public:
  NegativeLogPosterior(MarginalLikelihood* lml, const HyperPrior* prior, const DataScaling* scaling)
      : lml_(lml),
        prior_(prior),
        scaling_(scaling),
        raw_(lml->num_parameters()),
        raw_gradient_(lml->num_parameters()),
        log_jacobian_(static_cast<double>(lml->num_observations()) *
                      std::log(scaling->output_scale)) {}

  bool Evaluate(const double* w, double* cost, double* gradient) const override {
    double lml_value = 0.0;
    if (!lml_->Evaluate(w, &lml_value, gradient)) return false;
    RawFromWorking(w, *scaling_, raw_.data());
    raw_gradient_.setZero();
    const double lp = prior_->LogDensity(raw_, gradient ? raw_gradient_.data() : nullptr);
    *cost = -(lml_value - log_jacobian_ + lp);
    if (!std::isfinite(*cost)) return false;
    if (gradient) {
      const int p = NumParameters();
      // Chain rule through RawFromWorking: ∂m/∂m' = output_scale, the log entries shift by 1.
      raw_gradient_[MeanIndex()] *= scaling_->output_scale;
      for (int i = 0; i < p; ++i) gradient[i] = -(gradient[i] + raw_gradient_[i]);
    }
    return true;
  }

  int NumParameters() const override { return lml_->num_parameters(); }

 private:
  MarginalLikelihood* lml_;     // not owned
  const HyperPrior* prior_;     // not owned
  const DataScaling* scaling_;  // not owned
  mutable Eigen::VectorXd raw_;
  mutable Eigen::VectorXd raw_gradient_;
  double log_jacobian_;
};

// A start for the multi-start fit, in working space: prior draws where a prior exists, else a
// draw around a data-based guess.
Eigen::VectorXd DrawStart(const HyperPrior& prior, const DataScaling& s, const Eigen::MatrixXd& xw,
                          const Eigen::VectorXd& yw, std::mt19937_64& rng) {
  const int d = static_cast<int>(xw.rows());
  std::normal_distribution<double> normal(0.0, 1.0);
  const Eigen::Index n = yw.size();
  const double y_mean = n > 0 ? yw.mean() : 0.0;
  double y_sd = n > 1 ? std::sqrt((yw.array() - y_mean).square().mean()) : 1.0;
  if (!(y_sd > 0.0)) y_sd = 1.0;
  Eigen::VectorXd raw_draw(NumHyperparameters(d));
  Eigen::VectorXd w(NumHyperparameters(d));
  auto draw = [&](const GaussianPrior& p) { return p.mean + std::sqrt(p.variance) * normal(rng); };
  // Draw raw values from the priors, map them to working space, then overwrite the flat entries.
  raw_draw[MeanIndex()] = prior.mean ? draw(*prior.mean) : 0.0;
  for (int k = 0; k < d; ++k) {
    raw_draw[LogLengthScaleIndex(k)] = prior.log_length_scale ? draw(*prior.log_length_scale) : 0.0;
  }
  raw_draw[LogSignalStdIndex(d)] = prior.log_signal_std ? draw(*prior.log_signal_std) : 0.0;
  raw_draw[LogNoiseStdIndex(d)] = prior.log_noise_std ? draw(*prior.log_noise_std) : 0.0;
  w = WorkingFromRaw(raw_draw, s);
  if (!prior.mean) w[MeanIndex()] = y_mean + 0.5 * y_sd * normal(rng);
  if (!prior.log_length_scale) {
    for (int k = 0; k < d; ++k) {
      double span = n > 1 ? xw.row(k).maxCoeff() - xw.row(k).minCoeff() : 1.0;
      if (!(span > 0.0)) span = 1.0;
      w[LogLengthScaleIndex(k)] = std::log(0.3 * span) + 0.7 * normal(rng);
    }
  }
  if (!prior.log_signal_std) w[LogSignalStdIndex(d)] = std::log(y_sd) + 0.5 * normal(rng);
  if (!prior.log_noise_std) w[LogNoiseStdIndex(d)] = std::log(0.3 * y_sd) + 0.7 * normal(rng);
  return w;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// GaussianProcess.

GaussianProcess::GaussianProcess(const Options& options) : options_(options) {
  assert(options.IsValid(nullptr));
  const int d = options_.input_dim;
  Hyperparameters h;
  if (options_.initial) {
    h = *options_.initial;
  } else {
    const HyperPrior& p = options_.prior;
    h.mean = p.mean ? p.mean->mean : 0.0;
    h.length_scales =
        Eigen::VectorXd::Constant(d, p.log_length_scale ? std::exp(p.log_length_scale->mean) : 1.0);
    h.signal_std = p.log_signal_std ? std::exp(p.log_signal_std->mean) : 1.0;
    h.noise_std = p.log_noise_std ? std::exp(p.log_noise_std->mean) : 0.1;
  }
  theta_ = h.ToLogVector();
  hyper_ = Hyperparameters::FromLogVector(theta_, d);
  scaling_.input_shift = Eigen::VectorXd::Zero(d);
  scaling_.input_scale = Eigen::VectorXd::Ones(d);
  Reserve(16);
  UpdateWorkingParameters();
}

Eigen::MatrixXd GaussianProcess::inputs() const { return x_raw_.leftCols(n_).transpose(); }
Eigen::VectorXd GaussianProcess::outputs() const { return y_raw_.head(n_); }

void GaussianProcess::Reserve(int capacity) {
  if (capacity <= capacity_) return;
  const int d = options_.input_dim;
  x_raw_.conservativeResize(d, capacity);
  y_raw_.conservativeResize(capacity);
  x_work_.conservativeResize(d, capacity);
  y_work_.conservativeResize(capacity);
  chol_.conservativeResize(capacity, capacity);
  beta_.conservativeResize(capacity);
  kernel_column_.resize(capacity);
  r2_column_.resize(capacity, 1);
  capacity_ = capacity;
}

void GaussianProcess::UpdateWorkingParameters() {
  const int d = options_.input_dim;
  theta_work_ = WorkingFromRaw(theta_, scaling_);
  mean_work_ = theta_work_[MeanIndex()];
  inv_length_scales_work_.resize(d);
  for (int k = 0; k < d; ++k) {
    inv_length_scales_work_[k] = std::exp(-theta_work_[LogLengthScaleIndex(k)]);
  }
  signal_var_work_ = std::exp(2.0 * theta_work_[LogSignalStdIndex(d)]);
  noise_var_work_ = std::exp(2.0 * theta_work_[LogNoiseStdIndex(d)]);
}

void GaussianProcess::UpdateWorkingData() {
  for (int i = 0; i < n_; ++i) {
    x_work_.col(i).array() =
        (x_raw_.col(i).array() - scaling_.input_shift.array()) / scaling_.input_scale.array();
    y_work_[i] = (y_raw_[i] - scaling_.output_shift) / scaling_.output_scale;
  }
}

bool GaussianProcess::FactorAll(std::optional<double> fixed_jitter, std::string* why) {
  ++revision_;
  factored_prefix_ = n_;
  const int n = n_;
  if (n == 0) {
    jitter_ = fixed_jitter.value_or(0.0);
    return true;
  }
  Eigen::MatrixXd r2(n, n);
  ScaledSquaredDistances(x_work_.leftCols(n), x_work_.leftCols(n), inv_length_scales_work_, r2);
  Eigen::MatrixXd k(n, n);
  EvaluateKernel(options_.kernel, signal_var_work_, r2, k, nullptr);
  k.diagonal().array() += noise_var_work_;
  Eigen::Block<Eigen::MatrixXd> l = chol_.topLeftCorner(n, n);
  if (fixed_jitter) {
    if (!CholeskyWithJitter(k, *fixed_jitter, l)) {
      if (why) *why = "the kernel matrix does not factor with the stored jitter";
      return false;
    }
    jitter_ = *fixed_jitter;
  } else {
    const CholeskyResult result = SafeCholesky(k, options_.jitter, l);
    if (!result.ok) {
      if (why) {
        *why = "the kernel matrix is not positive definite after " +
               std::to_string(result.attempts) + " jitter attempts";
      }
      return false;
    }
    jitter_ = result.jitter;
  }
  beta_.head(n) = y_work_.head(n).array() - mean_work_;
  l.triangularView<Eigen::Lower>().solveInPlace(beta_.head(n));
  return beta_.head(n).allFinite();
}

bool GaussianProcess::ExtendFactor(int i) {
  assert(i < capacity_);
  if (i > 0) {
    Eigen::Block<Eigen::MatrixXd> r2 = r2_column_.topRows(i);
    ScaledSquaredDistances(x_work_.leftCols(i), x_work_.col(i), inv_length_scales_work_, r2);
    Eigen::Map<Eigen::MatrixXd> kcol(kernel_column_.data(), i, 1);
    EvaluateKernel(options_.kernel, signal_var_work_, r2, kcol, nullptr);
    chol_.topLeftCorner(i, i).triangularView<Eigen::Lower>().solveInPlace(kcol);
  }
  const Eigen::VectorBlock<Eigen::VectorXd> l = kernel_column_.head(i);
  const double pivot = (signal_var_work_ + noise_var_work_) + jitter_ - l.squaredNorm();
  if (!(pivot > 0.0) || !std::isfinite(pivot)) return false;
  const double lii = std::sqrt(pivot);
  const double b = (y_work_[i] - mean_work_ - l.dot(beta_.head(i))) / lii;
  if (!std::isfinite(b) || !l.allFinite()) return false;
  chol_.row(i).head(i) = l.transpose();
  chol_(i, i) = lii;
  beta_[i] = b;
  return true;
}

ConditionSummary GaussianProcess::SetData(const Eigen::MatrixXd& x, const Eigen::VectorXd& y) {
  ConditionSummary summary;
  if (x.cols() != input_dim() || x.rows() != y.size()) {
    summary.status = ConditionStatus::kInvalidInput;
    summary.message = "x must be n×" + std::to_string(input_dim()) + " with n = y.size() (got " +
                      std::to_string(x.rows()) + "×" + std::to_string(x.cols()) + ", " +
                      std::to_string(y.size()) + " outputs)";
    return summary;
  }
  if (!x.allFinite() || !y.allFinite()) {
    summary.status = ConditionStatus::kInvalidInput;
    summary.message = "inputs and outputs must be finite";
    return summary;
  }
  GaussianProcess next = *this;
  const int n = static_cast<int>(y.size());
  next.Reserve(CapacityFor(n));
  next.n_ = n;
  next.x_raw_.leftCols(n) = x.transpose();
  next.y_raw_.head(n) = y;
  next.scaling_ = ComputeScaling(options_, x.transpose(), y);
  next.UpdateWorkingParameters();
  next.UpdateWorkingData();
  if (!next.FactorAll(std::nullopt, &summary.message)) {
    summary.status = ConditionStatus::kNotPositiveDefinite;
    return summary;
  }
  *this = std::move(next);
  summary.jitter = jitter_;
  return summary;
}

ConditionSummary GaussianProcess::SetHyperparameters(const Hyperparameters& h) {
  ConditionSummary summary;
  if (!h.IsValid(&summary.message) || h.input_dim() != input_dim()) {
    summary.status = ConditionStatus::kInvalidInput;
    if (summary.message.empty()) summary.message = "length_scales must have input_dim entries";
    return summary;
  }
  GaussianProcess next = *this;
  next.theta_ = h.ToLogVector();
  next.hyper_ = Hyperparameters::FromLogVector(next.theta_, input_dim());
  next.UpdateWorkingParameters();
  if (!next.FactorAll(std::nullopt, &summary.message)) {
    summary.status = ConditionStatus::kNotPositiveDefinite;
    return summary;
  }
  *this = std::move(next);
  summary.jitter = jitter_;
  return summary;
}

ConditionSummary GaussianProcess::AddObservation(const Eigen::VectorXd& x, double y) {
  ConditionSummary summary;
  if (x.size() != input_dim() || !x.allFinite() || !std::isfinite(y)) {
    summary.status = ConditionStatus::kInvalidInput;
    summary.message =
        "x must have " + std::to_string(input_dim()) + " finite entries and y must be finite";
    return summary;
  }
  if (n_ == capacity_) Reserve(CapacityFor(capacity_));
  const int i = n_;
  // Writes beyond the active block only, so a failed extension leaves the state unchanged.
  x_raw_.col(i) = x;
  y_raw_[i] = y;
  x_work_.col(i).array() =
      (x_raw_.col(i).array() - scaling_.input_shift.array()) / scaling_.input_scale.array();
  y_work_[i] = (y - scaling_.output_shift) / scaling_.output_scale;
  if (ExtendFactor(i)) {
    n_ = i + 1;
    summary.rank_one_update = true;
    summary.jitter = jitter_;
    return summary;
  }
  GaussianProcess next = *this;
  next.n_ = i + 1;
  if (!next.FactorAll(std::nullopt, &summary.message)) {
    summary.status = ConditionStatus::kNotPositiveDefinite;
    return summary;
  }
  *this = std::move(next);
  summary.jitter = jitter_;
  return summary;
}

FitSummary GaussianProcess::Fit(const FitOptions& options) {
  FitSummary summary;
  summary.hyperparameters = hyper_;
  if (!options.IsValid(&summary.message)) {
    summary.status = FitStatus::kInvalidOptions;
    return summary;
  }
  const int d = input_dim();
  const int p = NumHyperparameters(d);
  GaussianProcess next = *this;
  next.scaling_ = ComputeScaling(options_, x_raw_.leftCols(n_), y_raw_.head(n_));
  next.UpdateWorkingData();
  MarginalLikelihood lml(options_.kernel, next.x_work_.leftCols(n_), next.y_work_.head(n_),
                         options_.jitter);

  ceres::GradientProblemSolver::Options solver_options;
  solver_options.line_search_direction_type = ceres::LBFGS;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.gradient_tolerance = options.gradient_tolerance;
  solver_options.function_tolerance = options.function_tolerance;
  solver_options.parameter_tolerance = options.parameter_tolerance;
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;
  std::string ceres_why;
  if (!solver_options.IsValid(&ceres_why)) {
    summary.status = FitStatus::kInvalidOptions;
    summary.message = "solver options: " + ceres_why;
    return summary;
  }

  std::mt19937_64 rng(options.seed);
  const ceres::GradientProblem problem(
      new NegativeLogPosterior(&lml, &options_.prior, &next.scaling_));
  Eigen::VectorXd best(p);
  double best_cost = std::numeric_limits<double>::infinity();
  bool best_converged = false;
  std::string last_failure;
  for (int s = 0; s < options.num_starts; ++s) {
    Eigen::VectorXd w = (s == 0 && options.warm_start)
                            ? WorkingFromRaw(theta_, next.scaling_)
                            : DrawStart(options_.prior, next.scaling_, next.x_work_.leftCols(n_),
                                        next.y_work_.head(n_), rng);
    ceres::GradientProblemSolver::Summary solver_summary;
    ceres::Solve(solver_options, problem, w.data(), &solver_summary);
    ++summary.starts_used;
    summary.iterations += static_cast<int>(solver_summary.iterations.size());
    summary.function_evaluations +=
        solver_summary.num_cost_evaluations + solver_summary.num_gradient_evaluations;
    const bool converged = solver_summary.termination_type == ceres::CONVERGENCE;
    const bool stopped = solver_summary.termination_type == ceres::NO_CONVERGENCE;
    if (!(converged || stopped) || !w.allFinite() || !std::isfinite(solver_summary.final_cost)) {
      last_failure = solver_summary.message;
      continue;
    }
    if (converged) ++summary.starts_converged;
    if (solver_summary.final_cost < best_cost) {
      best_cost = solver_summary.final_cost;
      best = w;
      best_converged = converged;
      summary.best_start = s;
    }
  }
  if (summary.best_start < 0) {
    summary.status = FitStatus::kFailed;
    summary.message = "no start gave a finite posterior; last solver message: " + last_failure;
    return summary;
  }
  RawFromWorking(best.data(), next.scaling_, next.theta_.data());
  next.hyper_ = Hyperparameters::FromLogVector(next.theta_, d);
  std::string why;
  if (!next.hyper_.IsValid(&why)) {
    summary.status = FitStatus::kFailed;
    summary.message = "fitted hyperparameters are not usable: " + why;
    return summary;
  }
  next.UpdateWorkingParameters();
  if (!next.FactorAll(std::nullopt, &why)) {
    summary.status = FitStatus::kFailed;
    summary.message = "refactoring at the fitted hyperparameters failed: " + why;
    return summary;
  }
  *this = std::move(next);
  summary.status = best_converged ? FitStatus::kConverged : FitStatus::kMaxIterations;
  summary.hyperparameters = hyper_;
  summary.log_marginal_likelihood = LogMarginalLikelihood();
  summary.log_posterior =
      summary.log_marginal_likelihood + options_.prior.LogDensity(theta_, nullptr);
  summary.jitter = jitter_;
  return summary;
}

Posterior GaussianProcess::Predict(const Eigen::MatrixXd& x) const {
  assert(x.cols() == input_dim());
  const Eigen::Index m = x.rows();
  const double s_y = scaling_.output_scale;
  const double s_y2 = s_y * s_y;
  Posterior post;
  if (n_ == 0) {
    post.mean = Eigen::VectorXd::Constant(m, scaling_.output_shift + s_y * mean_work_);
    post.latent_variance = Eigen::VectorXd::Constant(m, s_y2 * signal_var_work_);
    post.predictive_variance =
        Eigen::VectorXd::Constant(m, s_y2 * (signal_var_work_ + noise_var_work_));
    return post;
  }
  Eigen::MatrixXd xw = x.transpose();
  xw = (xw.array().colwise() - scaling_.input_shift.array()).colwise() /
       scaling_.input_scale.array();
  // vt = (L⁻¹ K(X, X*))ᵀ, m×n, by forward substitution one observation (column) at a time: each
  // step is a matrix-vector product on contiguous columns, faster than a blocked triangular
  // solve at these sizes (docs/performance/gp.md).
  Eigen::MatrixXd vt(m, n_);
  ScaledSquaredDistances(xw, x_work_.leftCols(n_), inv_length_scales_work_, vt);
  EvaluateKernel(options_.kernel, signal_var_work_, vt, vt, nullptr);
  for (int i = 0; i < n_; ++i) {
    if (i > 0) vt.col(i).noalias() -= vt.leftCols(i) * chol_.row(i).head(i).transpose();
    vt.col(i) /= chol_(i, i);
  }
  post.mean.noalias() = vt * beta_.head(n_);
  post.mean.array() = scaling_.output_shift + s_y * (post.mean.array() + mean_work_);
  post.latent_variance = (signal_var_work_ - vt.rowwise().squaredNorm().array()).max(0.0) * s_y2;
  post.predictive_variance = post.latent_variance.array() + s_y2 * noise_var_work_;
  return post;
}

double GaussianProcess::LogMarginalLikelihood() const {
  const double n = static_cast<double>(n_);
  return -0.5 * beta_.head(n_).squaredNorm() -
         chol_.topLeftCorner(n_, n_).diagonal().array().log().sum() -
         0.5 * n * std::log(2.0 * std::numbers::pi) - n * std::log(scaling_.output_scale);
}

// ---------------------------------------------------------------------------------------------
// JSON state.

namespace {

constexpr const char* kFormat = "safetune.gp";
constexpr int kVersion = 1;

nlohmann::json OptionsToJson(const GaussianProcess::Options& o) {
  nlohmann::json j{{"kernel", std::string(ToString(o.kernel))},
                   {"input_dim", o.input_dim},
                   {"input_scaling", std::string(ToString(o.input_scaling))},
                   {"output_scaling", std::string(ToString(o.output_scaling))},
                   {"prior", ToJson(o.prior)},
                   {"jitter",
                    {{"first_relative", o.jitter.first_relative},
                     {"last_relative", o.jitter.last_relative},
                     {"growth", o.jitter.growth}}}};
  j["initial"] = o.initial ? ToJson(*o.initial) : nlohmann::json(nullptr);
  return j;
}

std::nullopt_t Bad(std::string* why, const std::string& msg) {
  if (why) *why = msg;
  return std::nullopt;
}

bool ReadFinite(const nlohmann::json& j, const char* key, double* out, std::string* why) {
  if (!j.is_object() || !j.contains(key) || !j.at(key).is_number()) {
    return Fail(why, std::string("'") + key + "' must be a number");
  }
  *out = j.at(key).get<double>();
  if (!std::isfinite(*out)) return Fail(why, std::string("'") + key + "' must be finite");
  return true;
}

bool ReadString(const nlohmann::json& j, const char* key, std::string* out, std::string* why) {
  if (!j.is_object() || !j.contains(key) || !j.at(key).is_string()) {
    return Fail(why, std::string("'") + key + "' must be a string");
  }
  *out = j.at(key).get<std::string>();
  return true;
}

bool ReadInt(const nlohmann::json& j, const char* key, int* out, std::string* why) {
  if (!j.is_object() || !j.contains(key) || !j.at(key).is_number_integer()) {
    return Fail(why, std::string("'") + key + "' must be an integer");
  }
  const std::int64_t v = j.at(key).get<std::int64_t>();
  if (v < 0 || v > (1 << 30)) return Fail(why, std::string("'") + key + "' is out of range");
  *out = static_cast<int>(v);
  return true;
}

std::optional<GaussianProcess::Options> OptionsFromJson(const nlohmann::json& j, std::string* why) {
  GaussianProcess::Options o;
  std::string s;
  if (!ReadString(j, "kernel", &s, why)) return std::nullopt;
  std::optional<KernelType> kernel = KernelTypeFromString(s);
  if (!kernel) return Bad(why, "unknown kernel '" + s + "'");
  o.kernel = *kernel;
  if (!ReadInt(j, "input_dim", &o.input_dim, why)) return std::nullopt;
  if (!ReadString(j, "input_scaling", &s, why)) return std::nullopt;
  std::optional<Scaling> in = ScalingFromString(s);
  if (!in) return Bad(why, "unknown input_scaling '" + s + "'");
  o.input_scaling = *in;
  if (!ReadString(j, "output_scaling", &s, why)) return std::nullopt;
  std::optional<Scaling> out = ScalingFromString(s);
  if (!out) return Bad(why, "unknown output_scaling '" + s + "'");
  o.output_scaling = *out;
  if (!j.contains("prior")) return Bad(why, "'prior' is missing");
  std::optional<HyperPrior> prior = HyperPriorFromJson(j.at("prior"), why);
  if (!prior) return std::nullopt;
  o.prior = *prior;
  if (!j.contains("jitter")) return Bad(why, "'jitter' is missing");
  const nlohmann::json& jj = j.at("jitter");
  if (!ReadFinite(jj, "first_relative", &o.jitter.first_relative, why) ||
      !ReadFinite(jj, "last_relative", &o.jitter.last_relative, why) ||
      !ReadFinite(jj, "growth", &o.jitter.growth, why)) {
    return std::nullopt;
  }
  if (j.contains("initial") && !j.at("initial").is_null()) {
    std::optional<Hyperparameters> h = HyperparametersFromJson(j.at("initial"), why);
    if (!h) return std::nullopt;
    o.initial = *h;
  }
  if (!o.IsValid(why)) return std::nullopt;
  return o;
}

}  // namespace

nlohmann::json GaussianProcess::ToJson() const {
  nlohmann::json j;
  j["format"] = kFormat;
  j["version"] = kVersion;
  j["options"] = OptionsToJson(options_);
  j["theta"] = VectorToJson(theta_);
  j["hyperparameters"] = gp::ToJson(hyper_);  // informational; theta is the canonical state
  j["scaling"] = {{"input_shift", VectorToJson(scaling_.input_shift)},
                  {"input_scale", VectorToJson(scaling_.input_scale)},
                  {"output_shift", scaling_.output_shift},
                  {"output_scale", scaling_.output_scale}};
  j["x"] = MatrixToJson(inputs());
  j["y"] = VectorToJson(outputs());
  j["factored_prefix"] = factored_prefix_;
  j["jitter"] = jitter_;
  return j;
}

std::optional<GaussianProcess> GaussianProcess::FromJson(const nlohmann::json& j,
                                                         std::string* why) {
  std::string format;
  if (!ReadString(j, "format", &format, why)) return std::nullopt;
  if (format != kFormat) return Bad(why, "'format' must be " + std::string(kFormat));
  int version = 0;
  if (!ReadInt(j, "version", &version, why)) return std::nullopt;
  if (version != kVersion) {
    return Bad(why, "unsupported version " + std::to_string(version));
  }
  if (!j.contains("options")) return Bad(why, "'options' is missing");
  std::string inner;
  std::optional<Options> options = OptionsFromJson(j.at("options"), &inner);
  if (!options) return Bad(why, "options: " + inner);
  const int d = options->input_dim;
  GaussianProcess gp(*options);

  if (!j.contains("theta")) return Bad(why, "'theta' is missing");
  std::optional<Eigen::VectorXd> theta = VectorFromJson(j.at("theta"), &inner);
  if (!theta || theta->size() != NumHyperparameters(d)) {
    return Bad(why, "'theta' must hold input_dim + 3 finite numbers");
  }
  gp.theta_ = *theta;
  gp.hyper_ = Hyperparameters::FromLogVector(gp.theta_, d);
  if (!gp.hyper_.IsValid(&inner)) return Bad(why, "theta: " + inner);

  if (!j.contains("scaling")) return Bad(why, "'scaling' is missing");
  const nlohmann::json& js = j.at("scaling");
  if (!js.is_object() || !js.contains("input_shift") || !js.contains("input_scale")) {
    return Bad(why, "'scaling' needs input_shift and input_scale");
  }
  std::optional<Eigen::VectorXd> shift = VectorFromJson(js.at("input_shift"), &inner);
  std::optional<Eigen::VectorXd> scale = VectorFromJson(js.at("input_scale"), &inner);
  if (!shift || !scale || shift->size() != d || scale->size() != d ||
      !(scale->array() > 0.0).all()) {
    return Bad(why, "scaling: input_shift/input_scale must have input_dim entries, scale > 0");
  }
  gp.scaling_.input_shift = *shift;
  gp.scaling_.input_scale = *scale;
  if (!ReadFinite(js, "output_shift", &gp.scaling_.output_shift, why) ||
      !ReadFinite(js, "output_scale", &gp.scaling_.output_scale, why)) {
    return std::nullopt;
  }
  if (!(gp.scaling_.output_scale > 0.0)) {
    return Bad(why, "scaling.output_scale must be > 0");
  }

  if (!j.contains("x") || !j.contains("y")) return Bad(why, "'x' and 'y' are required");
  std::optional<Eigen::MatrixXd> x = MatrixFromJson(j.at("x"), &inner);
  if (!x) return Bad(why, "x: " + inner);
  std::optional<Eigen::VectorXd> y = VectorFromJson(j.at("y"), &inner);
  if (!y) return Bad(why, "y: " + inner);
  const int n = static_cast<int>(y->size());
  if (!(x->rows() == n && (n == 0 || x->cols() == d))) {
    return Bad(why, "'x' must be n×input_dim with n = size of 'y'");
  }
  int prefix = 0;
  if (!ReadInt(j, "factored_prefix", &prefix, why)) return std::nullopt;
  if (prefix > n) return Bad(why, "'factored_prefix' exceeds the number of points");
  double jitter = 0.0;
  if (!ReadFinite(j, "jitter", &jitter, why)) return std::nullopt;
  if (jitter < 0.0) return Bad(why, "'jitter' must be >= 0");

  // Replay the arithmetic that built the factor: one full factorization, then the appended rows.
  gp.Reserve(CapacityFor(n));
  gp.n_ = n;
  if (n > 0) {
    gp.x_raw_.leftCols(n) = x->transpose();
    gp.y_raw_.head(n) = *y;
  }
  gp.UpdateWorkingParameters();
  gp.UpdateWorkingData();
  gp.n_ = prefix;
  if (!gp.FactorAll(jitter, &inner)) return Bad(why, inner);
  for (int i = prefix; i < n; ++i) {
    if (!gp.ExtendFactor(i)) {
      return Bad(why, "appended observation " + std::to_string(i) + " does not factor");
    }
    gp.n_ = i + 1;
  }
  gp.factored_prefix_ = prefix;
  return gp;
}

}  // namespace safetune::gp
