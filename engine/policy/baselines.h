// The baseline acquisition rules of algorithm.md §6, all on the same GP, safe set and limits.
//
//   random       uniform over the allowed grid points (the floor).
//   uncertainty  the allowed point with the largest latent posterior std (epistemic uncertainty).
//   diversity    the allowed point farthest from every setting already in the history.
//   bao          GP-UCB on the objective inside the safe set (Ashmaig 2018 / SAFE-OPT, Cole et al.
//                2024): argmax objective_mean + sqrt(η β_t)·objective_std, β_t = 2 log(t²π²/6),
//                t = number of observations so far (at least 1), η = 1.8.
//   safeopt      Sui et al. 2015 with a separate constraint (as Berkenkamp's SafeOpt): inside the
//                safe set, the maximizers M (objective upper bound >= the best objective lower
//                bound) and the expanders G (points where an optimistic observation, the safety
//                upper bound, would make some chance-unsafe point inside the hard limits safe);
//                it samples the point of M ∪ G with the widest confidence interval. Bounds are
//                μ ± z·σ with the safe set's z = Φ⁻¹(1 − ε). The width of a point is the larger
//                of the safety width 2zσ_g and the objective width over max|objective_scale|
//                (Berkenkamp's per-function scaling), which is always 2zσ_g. Sui's intersection
//                of confidence intervals over time is not kept: the policy is stateless.
//
// Ties go to the lowest grid index. Each rule's Options are plain data with IsValid.
#pragma once

#include <string>

#include "engine/policy/policy.h"

namespace safetune::policy {

class RandomPolicy final : public GridPolicy {
 public:
  std::string_view name() const override { return "random"; }

 protected:
  Choice Choose(const History& history, const GridModel& model, const SafeSet& safe,
                const SafetyLimits& limits, const ProposeOptions& options) const override;
};

class UncertaintyPolicy final : public GridPolicy {
 public:
  std::string_view name() const override { return "uncertainty"; }

 protected:
  Choice Choose(const History& history, const GridModel& model, const SafeSet& safe,
                const SafetyLimits& limits, const ProposeOptions& options) const override;
};

class DiversityPolicy final : public GridPolicy {
 public:
  std::string_view name() const override { return "diversity"; }

 protected:
  Choice Choose(const History& history, const GridModel& model, const SafeSet& safe,
                const SafetyLimits& limits, const ProposeOptions& options) const override;
};

class BaoPolicy final : public GridPolicy {
 public:
  struct Options {
    double eta = 1.8;  // scales β_t (SAFE-OPT's ν), > 0
    bool IsValid(std::string* why) const;
  };
  BaoPolicy();
  // Precondition: options.IsValid().
  explicit BaoPolicy(const Options& options);
  std::string_view name() const override { return "bao"; }
  // β_t = 2 log(t²π²/6) for t >= 1.
  static double Beta(int t);

 protected:
  Choice Choose(const History& history, const GridModel& model, const SafeSet& safe,
                const SafetyLimits& limits, const ProposeOptions& options) const override;

 private:
  Options options_;
};

class SafeOptPolicy final : public GridPolicy {
 public:
  std::string_view name() const override { return "safeopt"; }

 protected:
  Choice Choose(const History& history, const GridModel& model, const SafeSet& safe,
                const SafetyLimits& limits, const ProposeOptions& options) const override;
  bool NeedsGp() const override { return true; }
};

}  // namespace safetune::policy
