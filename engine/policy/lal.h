// LAL: Learning Active Learning from Data (Konyushkova, Sznitman & Fua 2017), LAL-independent.
//
// A regressor trained offline predicts, from hand-made features of the current learning state and
// of one candidate, how much the error of the model would drop if that candidate were labelled.
// Online, the policy scores every allowed grid point with the regressor and samples the one with
// the largest predicted error reduction. The regressor is a random forest (Breiman), dlib's
// random_forest_regression_trainer; this file only wraps it, it does not implement a forest.
// Training data come from simulated tasks (models/admets/lal_training.h: synthetic rats only).
//
// Features of candidate g (kLalFeatureCount of them, in this order; R = grid range, z = safe.z):
//   0 mean        μ_g, posterior mean of the safety outcome at the candidate
//   1 std         σ_g, latent posterior std at the candidate
//   2 pool_std    mean σ over the allowed set (the pool)
//   3 error_proxy (max − min of the plausible optimizers) / R, where the plausible optimizers are
//                 the model-safe points (chance and hard limits) whose objective upper bound
//                 μ_obj + zσ_obj reaches the best objective lower bound: the current uncertainty
//                 about where the optimum is, which is what the error measures
//   4 samples     number of observations so far
//   5 nearest     distance from the candidate to the nearest observed setting / R
//   6 to_estimate |a_g − â*| / R, â* the current estimate of the optimum (metrics.h)
//   7 ucb_gap     (objective upper bound at g − best objective lower bound) / max|objective_scale|
//   8 prob_safe   Φ((μ_g − threshold)/σ_g)
//   9 position    (a_g − a_min) / R
//
// Usage:
//   LalRegressor::TrainSummary s;
//   std::optional<LalRegressor> forest = LalRegressor::Train(x, y, LalRegressor::TrainOptions{},
//   &s); std::string bytes = forest->Serialize();            // the artifact (the caller writes it)
//   LalPolicy lal(std::make_shared<const LalRegressor>(*LalRegressor::Deserialize(bytes, &why)));
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "engine/policy/policy.h"

namespace safetune::policy {

inline constexpr int kLalFeatureCount = 10;
const std::array<std::string_view, kLalFeatureCount>& LalFeatureNames();

// One row per allowed grid point (in safe.allowed order), kLalFeatureCount columns.
// Preconditions: model.IsValid(), safe = ComputeSafeSet(model, limits, history), limits valid.
Eigen::MatrixXd LalCandidateFeatures(const History& history, const GridModel& model,
                                     const SafeSet& safe, const SafetyLimits& limits);

// A trained random-forest regressor from kLalFeatureCount features to the error reduction, plus
// the metadata of its training (free-form JSON object). Immutable; Predict is thread-safe.
class LalRegressor {
 public:
  struct TrainOptions {
    int num_trees = 100;            // > 0
    int min_samples_per_leaf = 40;  // > 0; the forest's depth control (dlib has no depth limit)
    double feature_fraction = 1.0 / 3.0;  // features tried per split, in (0, 1]
    std::uint64_t seed = 0;               // dlib's trainer seed (per tree: seed + tree index)
    bool IsValid(std::string* why) const;
  };
  enum class TrainStatus { kOk = 0, kInvalidInput = 1 };
  struct TrainSummary {
    TrainStatus status = TrainStatus::kInvalidInput;
    std::string message;
    int samples = 0;
    double target_variance = 0.0;  // of y
    double oob_mse = 0.0;          // out-of-bag mean squared error
    double oob_r2 = 0.0;           // 1 − oob_mse / target_variance
    bool IsUsable() const { return status == TrainStatus::kOk; }
    std::string BriefReport() const;
  };

  LalRegressor(LalRegressor&&) noexcept;
  LalRegressor& operator=(LalRegressor&&) noexcept;
  ~LalRegressor();

  // x is samples × kLalFeatureCount, y the error reductions; all finite, at least 2 samples.
  // Uses every core (dlib's parallel_for); the result does not depend on the thread count.
  static std::optional<LalRegressor> Train(const Eigen::MatrixXd& x, const Eigen::VectorXd& y,
                                           const TrainOptions& options, TrainSummary* summary);

  // Precondition: features has kLalFeatureCount finite entries.
  double Predict(const Eigen::Ref<const Eigen::VectorXd>& features) const;
  int num_trees() const;
  std::size_t num_nodes() const;  // internal nodes + leaves over all trees

  const nlohmann::json& metadata() const { return metadata_; }
  void set_metadata(nlohmann::json metadata) { metadata_ = std::move(metadata); }

  // dlib's binary serialization, preceded by a format tag and the metadata as JSON text.
  std::string Serialize() const;
  static std::optional<LalRegressor> Deserialize(const std::string& bytes, std::string* why);

 private:
  struct Impl;
  explicit LalRegressor(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
  nlohmann::json metadata_ = nlohmann::json::object();
};

class LalPolicy final : public GridPolicy {
 public:
  // Precondition: regressor is not null.
  explicit LalPolicy(std::shared_ptr<const LalRegressor> regressor);
  std::string_view name() const override { return "lal"; }

 protected:
  Choice Choose(const History& history, const GridModel& model, const SafeSet& safe,
                const SafetyLimits& limits, const ProposeOptions& options) const override;

 private:
  std::shared_ptr<const LalRegressor> regressor_;
};

}  // namespace safetune::policy
