// Exact Gaussian-process regression with MAP-fitted hyperparameters.
//
// A GaussianProcess holds data (x_i, y_i), hyperparameters (hyperparameters.h) and the Cholesky
// factor of K + σ_n² I. It answers posterior queries for batches of points, fits hyperparameters
// by MAP under the configured priors (Ceres GradientProblemSolver, L-BFGS, multi-start), and takes
// new observations by extending the factor with one row (O(n²)) instead of refactoring (O(n³)).
// Every operation that a request can make fail returns a summary with a status and leaves the
// object unchanged on failure. ToJson/FromJson round-trip the state so that the restored object
// gives bit-identical posteriors (the factor is rebuilt by replaying the same arithmetic).
//
// Usage (ADMETS: 1-D amplitude → DS, SAFE-OPT priors, raw units):
//   GaussianProcess gp(AdmetsGpOptions());
//   ConditionSummary c = gp.SetData(amplitudes /*n×1*/, ds /*n*/);
//   FitSummary fit = gp.Fit(FitOptions{});                 // warm-started from current values
//   if (!fit.IsUsable()) { ... fit.message ... }
//   gp.AddObservation(Eigen::VectorXd::Constant(1, 1.5), 0.2);   // rank-one, hyperparameters fixed
//   Posterior p = gp.Predict(grid /*m×1*/);                 // p.mean, p.predictive_variance
//
// Scaling (Options::input_scaling / output_scaling) is a reparametrization: priors are always given
// in raw units and are transformed into the scaled space, so it changes conditioning and the
// multi-start draws, not the model. Scaling constants are computed by SetData and Fit from the data
// then held fixed by AddObservation. Not thread-safe; one object per session.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "engine/gp/hyperparameters.h"
#include "engine/gp/kernel.h"
#include "engine/gp/safe_cholesky.h"

namespace safetune::gp {

// Wire-stable enums: new values are only appended.
enum class Scaling {
  kNone = 0,
  kStandardize = 1,  // subtract the mean, divide by the std (a std of 0 is taken as 1)
};
enum class ConditionStatus {
  kOk = 0,
  kInvalidInput = 1,         // wrong shape or non-finite value; nothing changed
  kNotPositiveDefinite = 2,  // K + σ_n² I did not factor within the jitter ladder; nothing changed
};
enum class FitStatus {
  kConverged = 0,       // the best start met a convergence tolerance
  kMaxIterations = 1,   // the best start stopped at max_iterations; its point is still usable
  kFailed = 2,          // no start produced a finite posterior; hyperparameters unchanged
  kInvalidOptions = 3,  // FitOptions::IsValid failed; nothing was run
};

std::string_view ToString(Scaling s);
std::optional<Scaling> ScalingFromString(std::string_view name);
std::string_view ToString(ConditionStatus s);
std::optional<ConditionStatus> ConditionStatusFromString(std::string_view name);
std::string_view ToString(FitStatus s);
std::optional<FitStatus> FitStatusFromString(std::string_view name);

struct ConditionSummary {
  ConditionStatus status = ConditionStatus::kOk;
  std::string message;
  double jitter = 0.0;           // absolute jitter in the factor (working units)
  bool rank_one_update = false;  // AddObservation: true when the factor was extended by one row
  bool IsUsable() const { return status == ConditionStatus::kOk; }
  std::string BriefReport() const;
};

struct FitOptions {
  int num_starts = 1;        // start 0 is the current hyperparameters when warm_start is set;
  bool warm_start = true;    // the other starts are seeded draws from the prior
  std::uint64_t seed = 0;    // seeds the draws (std::mt19937_64)
  int max_iterations = 100;  // L-BFGS iterations per start
  double gradient_tolerance = 1e-6;   // on max |∂ log posterior / ∂θ|
  double function_tolerance = 1e-12;  // relative decrease
  double parameter_tolerance = 1e-10;
  bool IsValid(std::string* why) const;
};

struct FitSummary {
  FitStatus status = FitStatus::kFailed;
  std::string message;
  double log_posterior = 0.0;            // log p(y | θ) + log p(θ) at the result, raw units
  double log_marginal_likelihood = 0.0;  // log p(y | θ), raw units
  int starts_used = 0;
  int starts_converged = 0;
  int best_start = -1;
  int iterations = 0;               // summed over starts (informational)
  int function_evaluations = 0;     // value and value+gradient evaluations, summed (informational)
  double jitter = 0.0;              // of the final factorization
  Hyperparameters hyperparameters;  // the result (unchanged ones on failure)
  bool IsUsable() const {
    return status == FitStatus::kConverged || status == FitStatus::kMaxIterations;
  }
  std::string BriefReport() const;
};

// Posterior at m points, raw output units. latent_variance is Var[f(x)]; predictive_variance adds
// the noise σ_n² (the variance of a new observation).
struct Posterior {
  Eigen::VectorXd mean;
  Eigen::VectorXd latent_variance;
  Eigen::VectorXd predictive_variance;
};

struct DataScaling {
  Eigen::VectorXd input_shift;  // size d; working x = (x − shift) / scale
  Eigen::VectorXd input_scale;  // size d, > 0
  double output_shift = 0.0;    // working y = (y − shift) / scale
  double output_scale = 1.0;    // > 0
};

class GaussianProcess {
 public:
  struct Options {
    KernelType kernel = KernelType::kSquaredExponential;
    int input_dim = 1;
    Scaling input_scaling = Scaling::kNone;
    Scaling output_scaling = Scaling::kNone;
    HyperPrior prior;  // raw units; absent entries are flat
    JitterOptions jitter;
    // Hyperparameters before any SetHyperparameters/Fit; when absent, the prior means (where
    // present) else m = 0, ℓ = 1, σ_f = 1, σ_n = 0.1.
    std::optional<Hyperparameters> initial;
    bool IsValid(std::string* why) const;
  };

  // Precondition: options.IsValid(). Starts with no data.
  explicit GaussianProcess(const Options& options);

  const Options& options() const { return options_; }
  int input_dim() const { return options_.input_dim; }
  int num_observations() const { return n_; }
  const Hyperparameters& hyperparameters() const { return hyper_; }  // raw units
  const DataScaling& scaling() const { return scaling_; }
  double jitter() const { return jitter_; }
  Eigen::MatrixXd inputs() const;   // n×d, raw
  Eigen::VectorXd outputs() const;  // n, raw

  // Replaces the data (x is n×d, y has n entries, all finite), recomputes the scaling and
  // refactors with the current hyperparameters.
  ConditionSummary SetData(const Eigen::MatrixXd& x, const Eigen::VectorXd& y);
  // Fixes the hyperparameters (no fit; e.g. the simulator twins) and refactors.
  ConditionSummary SetHyperparameters(const Hyperparameters& h);
  // Appends one observation (x has d entries) keeping hyperparameters and scaling: one new row of
  // the Cholesky factor. Falls back to a full refactor with the ladder if the new pivot is not
  // positive (rank_one_update = false then).
  ConditionSummary AddObservation(const Eigen::VectorXd& x, double y);
  // MAP fit on the current data (rescaling first), then refactor. With no data the result is the
  // prior mode.
  FitSummary Fit(const FitOptions& options);

  // Posterior at the rows of x (m×d). Precondition: x.cols() == input_dim(). With no data this is
  // the prior. Allocates its outputs; GridPredictor serves a fixed point set incrementally.
  Posterior Predict(const Eigen::MatrixXd& x) const;
  // log p(y | current hyperparameters) in raw units, from the current factor.
  double LogMarginalLikelihood() const;

  // State: options, θ, scaling, data and how the factor was built. Bit-exact round trip.
  nlohmann::json ToJson() const;
  static std::optional<GaussianProcess> FromJson(const nlohmann::json& j, std::string* why);

 private:
  friend class GridPredictor;

  void Reserve(int capacity);
  // θ (raw, log) → working θ and kernel constants under scaling_.
  void UpdateWorkingParameters();
  // Rebuilds x_work_, y_work_ for the first n_ points from the raw data under scaling_.
  void UpdateWorkingData();
  // Full factorization of the first n_ points; with a fixed jitter when given, else the ladder.
  bool FactorAll(std::optional<double> fixed_jitter, std::string* why);
  // Extends a factor of the first i points to i + 1 (the point at column i of x_work_).
  bool ExtendFactor(int i);

  Options options_;
  int n_ = 0;
  int capacity_ = 0;
  Eigen::MatrixXd x_raw_;          // d × capacity; columns are points
  Eigen::VectorXd y_raw_;          // capacity
  Eigen::MatrixXd x_work_;         // d × capacity, scaled
  Eigen::VectorXd y_work_;         // capacity, scaled
  Eigen::MatrixXd chol_;           // capacity × capacity, lower factor of K + (σ_n² + jitter) I
  Eigen::VectorXd beta_;           // capacity, L⁻¹ (y_work − m_work)
  Eigen::VectorXd kernel_column_;  // capacity, scratch for ExtendFactor
  Eigen::MatrixXd r2_column_;      // capacity × 1, scratch for ExtendFactor

  Eigen::VectorXd theta_;  // raw log-parameters (canonical state)
  Hyperparameters hyper_;  // derived from theta_
  DataScaling scaling_;
  Eigen::VectorXd theta_work_;
  Eigen::VectorXd inv_length_scales_work_;
  double mean_work_ = 0.0, signal_var_work_ = 1.0, noise_var_work_ = 0.01;

  double jitter_ = 0.0;
  int factored_prefix_ = 0;     // points in the last full factorization; the rest were appended
  std::uint64_t revision_ = 1;  // bumped by every full factorization (GridPredictor's cache key)
};

// SE kernel, d = 1, SAFE-OPT priors, no scaling: the ADMETS DS(amplitude) model of algorithm.md §5.
GaussianProcess::Options AdmetsGpOptions();

}  // namespace safetune::gp
