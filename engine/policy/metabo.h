// Meta BO: GP-UCB with a prior estimated from past tasks (Wang, Kim & Kaelbling 2018, "Regret
// bounds for meta Bayesian optimization with an unknown Gaussian process prior", the finite-domain
// variant, PEM-BO).
//
// Offline, N training tasks are each observed with noise on the whole of a finite grid; the
// prior's mean μ̂ and covariance K̂ on that grid are their sample mean and (N − 1)-normalized
// sample covariance, with no kernel and no hyperparameters. Online, after t observations (X_t, y_t)
// of the new task the paper's unbiased posterior is
//   μ_t(x)     = μ̂(x) + K̂(x, X_t) K̂(X_t, X_t)⁻¹ (y_t − μ̂(X_t))
//   k_t(x, x') = (N − 1)/(N − t − 1) · (K̂(x, x') − K̂(x, X_t) K̂(X_t, X_t)⁻¹ K̂(X_t, x'))
// and the next point maximizes μ_t + ζ_{t+1} √k_t on the objective, here objective_scale · f (DA
// for ADMETS, like bao), inside the common safe set (the GP's, grid_safe_set.h: metabo only
// changes how it picks inside it). ζ_t is the paper's choice for the finite domain (Theorem 2):
//   ζ_t = (√(6(N − 3 + t + 2√(t log(6/δ)) + 2 log(6/δ)) / (δ N (N − t − 1))) + √(2 log(3/δ)))
//         / √(1 − 2 √(log(6/δ) / (N − t))).
//
// Where the paper leaves room (docs/decisions/baselines.md):
// - Noise is kept apart from the latent covariance. The prior holds K̂_f (latent, projected onto
//   the PSD cone) and a per-point noise variance σ̂²; an observation's covariance is
//   K̂_f + diag(σ̂²), which on distinct points is exactly the paper's noisy K̂(X_t, X_t), stays
//   positive definite, and makes repeated settings well-posed: repeats at one grid point are
//   averaged and their noise variance divided by the count. t in the formulas is the number of
//   distinct grid points observed, the dimension of the matrix the Wishart correction is about.
// - Settings are attributed to the nearest prior grid point (history and the model's grid alike),
//   so a model grid that differs from the prior's still gets a posterior.
// - t ≥ N − 1 cannot happen: MetaBoPrior::IsValid requires N ≥ G + 2 + 4 log(6/δ_min) (see
//   MinTasks), and t ≤ G.
//
// Usage:
//   std::shared_ptr<const MetaBoPrior> prior = ...;   // models/admets/metabo_prior.h estimates it
//   MetaBoPolicy metabo(prior, MetaBoPolicy::Options{});
//   Proposal p = metabo.Propose(history, model, limits, {});
#pragma once

#include <memory>
#include <optional>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "engine/policy/policy.h"

namespace safetune::policy {

// The prior on a finite grid, estimated from N tasks. Immutable once built; shared read-only.
struct MetaBoPrior {
  Eigen::VectorXd grid;            // G settings, strictly increasing, finite
  Eigen::VectorXd mean;            // μ̂, G entries (outcome units)
  Eigen::MatrixXd covariance;      // K̂_f, G×G latent covariance, symmetric PSD
  Eigen::VectorXd noise_variance;  // σ̂², G entries, > 0: the variance of one observation's noise
  int num_tasks = 0;               // N
  nlohmann::json provenance;       // how it was estimated (free-form; an object)

  int size() const { return static_cast<int>(grid.size()); }
  // Shapes, finiteness, symmetry, a PSD check (smallest eigenvalue >= −1e-9·max diagonal), noise
  // > 0, and N >= MinTasks(G).
  bool IsValid(std::string* why) const;
  // The smallest N for which the scaling and ζ are defined for every t <= G at δ >= 1e-3.
  static int MinTasks(int grid_size);

  nlohmann::json ToJson() const;  // bit-exact doubles (engine/common/json_double.h)
  static std::optional<MetaBoPrior> FromJson(const nlohmann::json& j, std::string* why);
};

// Estimates the prior from `sweeps`: one matrix per replicate sweep, each N×G (row i = task i's
// noisy observations on the grid). With R >= 2 replicates the noise variance is the pooled
// within-task variance; μ̂ is the mean over tasks of the replicate means, and K̂_f the sample
// covariance of the replicate means minus σ̂²/R on the diagonal, projected onto the PSD cone
// (negative eigenvalues set to 0). noise_floor bounds σ̂² below. Preconditions: R >= 2, equal
// shapes, N >= 2, grid strictly increasing with G = columns.
MetaBoPrior EstimateMetaBoPrior(const Eigen::VectorXd& grid,
                                const std::vector<Eigen::MatrixXd>& sweeps, double noise_floor);

// The posterior of the latent outcome at query points.
struct MetaBoPosterior {
  Eigen::VectorXd mean;      // μ_t at each query point
  Eigen::VectorXd variance;  // k_t(x, x) at each query point, >= 0 (scaled)
  // The variance of one new observation there, k_t(x, x) + scaling · σ̂²(x): what the paper's
  // estimator of K from noisy task data yields at an unobserved point (the authors' code uses it).
  Eigen::VectorXd observation_variance;
  int distinct_points = 0;  // t: distinct prior grid points observed
  double scaling = 1.0;     // (N − 1)/(N − t − 1)
  double jitter = 0.0;      // added to the observation covariance's diagonal (0 when not needed)
};

// Preconditions: prior.IsValid(); finite history. Query points and settings are attributed to the
// nearest prior grid point.
MetaBoPosterior ComputeMetaBoPosterior(const MetaBoPrior& prior, const History& history,
                                       const Eigen::VectorXd& query);

class MetaBoPolicy final : public GridPolicy {
 public:
  struct Options {
    double delta = 0.05;  // δ of ζ_t, in [1e-3, 1)
    // The UCB bonus ζ √v with v the latent variance k_t (false) or the observation variance
    // k_t + scaling · σ̂² (true; docs/decisions/baselines.md has the measured comparison).
    bool bonus_includes_noise = false;
    bool IsValid(std::string* why) const;
  };
  // Preconditions: prior is not null and IsValid(); options.IsValid().
  MetaBoPolicy(std::shared_ptr<const MetaBoPrior> prior, const Options& options);
  std::string_view name() const override { return "metabo"; }

  // The paper's ζ_t for N tasks; NaN where it is undefined (N − t − 1 <= 0 or the root's
  // argument <= 0).
  static double Zeta(int t, int num_tasks, double delta);

 protected:
  Choice Choose(const History& history, const GridModel& model, const SafeSet& safe,
                const SafetyLimits& limits, const ProposeOptions& options) const override;

 private:
  std::shared_ptr<const MetaBoPrior> prior_;
  Options options_;
};

}  // namespace safetune::policy
