// Bootstrapped ensemble regression with input Jacobians: the aircraft's dynamics model.
//
// The aircraft model type learns Δx = f(x, u) of a damaged plant from a few dozen transitions and
// needs, at the current state, both a prediction with an uncertainty and a LINEARIZATION with an
// uncertainty: the MILP's chance constraints use Ā, B̄ (mean Jacobians) and σ_A, σ_B (their
// element-wise std across members) — algorithm.md §2–§3. This class is the generic part: a
// regression from inputs z (size input_size()) to outputs y (size output_size()), fitted as K
// members on K bootstrap resamples of the data. Uncertainty is the spread across members.
// engine/ensemble/linearized_dynamics.h turns it into x_{t+1} ≈ A x + B u + c for transitions.
//
// Members are either affine maps fitted by closed-form ridge regression (the seed's precursor used
// linear least squares) or small tanh MLPs (smooth, so member Jacobians vary continuously with the
// point) trained by Ceres Levenberg–Marquardt or by Adam (docs/decisions/ensemble.md says which is
// the default and why, with measurements). All members share one standardization of inputs and
// outputs computed on the full data set (per-column mean and std; a constant column keeps scale
// 1), so raw-unit data with very different scales (thrust in N, angles in degrees) train evenly,
// and every prediction and Jacobian is returned in raw units.
//
// Usage:
//   Ensemble::Options options;            // 5 MLP members, hidden {32}, tanh
//   options.seed = 7;
//   std::string why;
//   if (!options.IsValid(&why)) { ... }
//   Ensemble ensemble;
//   FitSummary summary = Ensemble::Fit(inputs /* n x 16 */, outputs /* n x 12 */, options,
//                                      &ensemble);
//   if (!summary.IsUsable()) { ... summary.message ... }
//   Ensemble::Prediction p = ensemble.Predict(z);        // mean and std, size 12 each
//   JacobianStatistics j = ensemble.Jacobian(z);          // mean / std: 12 x 16
//   JacobianBlocks ab = SplitJacobian(j.mean, /*state_size=*/12);   // 12 x 12 and 12 x 4
//
// Thread safety: a fitted Ensemble is immutable; const methods may be called concurrently.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "engine/ensemble/member_network.h"
#include "engine/ensemble/member_training.h"

namespace safetune::ensemble {

// Values are only appended (they are stored in JSON by name, and compared by value in logs).
enum class MemberKind {
  kLinear = 0,  // y = W z + b, closed-form ridge
  kMlp = 1,     // tanh hidden layers, linear output
};
const char* ToString(MemberKind kind);
bool FromString(const std::string& text, MemberKind* kind);

enum class MlpTrainer {
  kLevenbergMarquardt = 0,  // Ceres, hand-written Jacobians
  kAdam = 1,                // nn::Adam on mini-batches
};
const char* ToString(MlpTrainer trainer);
bool FromString(const std::string& text, MlpTrainer* trainer);

enum class FitStatus {
  kConverged = 0,       // every member stopped on a tolerance (or is a closed-form solution)
  kIterationLimit = 1,  // usable; some member stopped on its iteration, epoch or time limit
  kInvalidOptions = 2,  // Options::IsValid failed; message names the field
  kInvalidData = 3,     // empty data, row-count mismatch or a non-finite value
  kTooFewSamples = 4,   // fewer rows than Options::min_samples
  kMemberFailed = 5,    // a member's trainer failed or produced non-finite parameters
};
const char* ToString(FitStatus status);
bool FromString(const std::string& text, FitStatus* status);

struct FitSummary {
  FitStatus status = FitStatus::kInvalidOptions;
  std::string message;
  int num_samples = 0;
  int input_size = 0;
  int output_size = 0;
  // num_samples < input_size + 1: the data alone cannot determine an affine map; the ridge / weight
  // decay prior decides the unidentified directions, so σ there reflects the prior, not the data.
  bool underdetermined = false;
  // Input columns with zero spread. Derivatives with respect to them are not identified by the
  // data (linear members report 0 with σ 0; MLP members keep their random initialization's
  // spread). Callers that linearize should excite these inputs before trusting their columns.
  std::vector<int> constant_inputs;
  std::vector<MemberTrainingReport> members;  // one per member, in member order
  double fit_seconds = 0.0;                   // wall-clock time of the whole fit

  bool IsUsable() const {
    return status == FitStatus::kConverged || status == FitStatus::kIterationLimit;
  }
  std::string BriefReport() const;
};

// Per-member input Jacobians at one point and their element-wise mean and std (std uses the
// K − 1 denominator, as MATLAB's std in the seed's precursor). Each matrix is
// output_size x input_size, raw units (∂y_raw / ∂z_raw).
struct JacobianStatistics {
  std::vector<Eigen::MatrixXd> members;
  Eigen::MatrixXd mean;
  Eigen::MatrixXd std;
};

// The x and u column blocks of a Jacobian of f(x, u) whose inputs are ordered z = [x; u].
struct JacobianBlocks {
  Eigen::MatrixXd state;   // rows x state_size
  Eigen::MatrixXd action;  // rows x (cols − state_size)
};
// Precondition: 0 <= state_size <= jacobian.cols().
JacobianBlocks SplitJacobian(const Eigen::MatrixXd& jacobian, int state_size);

class Ensemble {
 public:
  struct Options {
    int num_members = 5;  // K, in [2, 256]
    MemberKind member_kind = MemberKind::kMlp;
    // MLP hidden widths, 1 to 4 layers, each in [1, 1024]. Ignored by linear members.
    std::vector<int> hidden_sizes = {32};
    MlpTrainer trainer = MlpTrainer::kAdam;  // see docs/decisions/ensemble.md
    // MLP members get a linear skip y = S z + MLP(z), warm-started (S and the output bias) from
    // the member's ridge solution, so they are never worse than an affine fit on nearly linear
    // dynamics (docs/decisions/ensemble.md).
    bool linear_skip = true;
    // λ of the objective (standardized units): ridge for linear members, weight decay for MLPs.
    // Finite, >= 0. Linear members with λ = 0 need well-posed data.
    double weight_decay = 1e-3;
    // true: member k trains on a bootstrap resample (n draws with replacement). false: every
    // member sees the full data and only MLP initializations differ (a "deep ensemble").
    bool bootstrap = true;
    std::uint64_t seed = 0;  // member k uses a stream derived from (seed, k)
    int min_samples = 2;     // >= 1; fewer rows -> kTooFewSamples
    LevenbergMarquardtOptions levenberg_marquardt;
    AdamTrainingOptions adam;

    // False (and *why names the field) when a value is out of range.
    bool IsValid(std::string* why) const;
  };

  struct Prediction {
    Eigen::VectorXd mean;  // output_size, raw units
    Eigen::VectorXd std;   // output_size, across members (K − 1 denominator)
  };
  struct BatchPrediction {
    Eigen::MatrixXd mean;  // n x output_size
    Eigen::MatrixXd std;   // n x output_size
  };

  // An empty ensemble (num_members() == 0); only Fit and FromJson make a usable one.
  Ensemble() = default;

  // Fits K members. inputs: n x input_size (one sample per row), outputs: n x output_size.
  // *ensemble is replaced only when the summary is usable. Never aborts on bad data: shape,
  // finiteness and option problems come back as a status with a message.
  static FitSummary Fit(const Eigen::MatrixXd& inputs, const Eigen::MatrixXd& outputs,
                        const Options& options, Ensemble* ensemble);

  int num_members() const { return static_cast<int>(members_.size()); }
  int input_size() const { return static_cast<int>(input_mean_.size()); }
  int output_size() const { return static_cast<int>(output_mean_.size()); }
  MemberKind member_kind() const { return member_kind_; }
  const MemberNetwork& member(int k) const { return members_[k]; }
  // Standardization shared by the members: z_std = (z − input_mean) ./ input_scale, and
  // y = output_mean + output_scale .* y_std.
  const Eigen::VectorXd& input_mean() const { return input_mean_; }
  const Eigen::VectorXd& input_scale() const { return input_scale_; }
  const Eigen::VectorXd& output_mean() const { return output_mean_; }
  const Eigen::VectorXd& output_scale() const { return output_scale_; }

  // Preconditions for all below: num_members() > 0, z.size() == input_size(), 0 <= k < K.
  Eigen::VectorXd MemberPredict(int k, const Eigen::VectorXd& z) const;
  Prediction Predict(const Eigen::VectorXd& z) const;
  // inputs: n x input_size.
  BatchPrediction PredictBatch(const Eigen::MatrixXd& inputs) const;
  // ∂y/∂z of member k at z (analytic): output_size x input_size, raw units.
  Eigen::MatrixXd MemberJacobian(int k, const Eigen::VectorXd& z) const;
  JacobianStatistics Jacobian(const Eigen::VectorXd& z) const;

  // Versioned JSON ({"format": "safetune.ensemble", "version": 1, ...}); doubles bit-exact
  // (engine/common/json_double.h). FromJson validates everything and leaves *out unchanged on
  // error (then *why names the problem).
  nlohmann::json ToJson() const;
  static bool FromJson(const nlohmann::json& j, Ensemble* out, std::string* why);

 private:
  Eigen::VectorXd Standardize(const Eigen::VectorXd& z) const;

  MemberKind member_kind_ = MemberKind::kMlp;
  std::vector<MemberNetwork> members_;
  Eigen::VectorXd input_mean_;
  Eigen::VectorXd input_scale_;
  Eigen::VectorXd output_mean_;
  Eigen::VectorXd output_scale_;
};

}  // namespace safetune::ensemble
