#include "engine/policy/baselines.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>

namespace safetune::policy {

namespace {

// The allowed index with the largest score; ties take the lowest index (allowed is increasing).
template <typename Score>
GridPolicy::Choice ArgmaxAllowed(const SafeSet& safe, Score score) {
  int best = -1;
  double best_value = -std::numeric_limits<double>::infinity();
  for (int g : safe.allowed) {
    const double v = score(g);
    if (best < 0 || v > best_value) {
      best = g;
      best_value = v;
    }
  }
  return {best, best_value};
}

}  // namespace

GridPolicy::Choice RandomPolicy::Choose(const History&, const GridModel&, const SafeSet& safe,
                                        const SafetyLimits&, const ProposeOptions& options) const {
  std::mt19937_64 rng(options.seed);
  // An explicit uniform draw (53 bits), not std::uniform_int_distribution, whose algorithm is
  // implementation-defined: the same seed picks the same point on every standard library.
  const double u = static_cast<double>(rng() >> 11) * 0x1.0p-53;
  const std::size_t n = safe.allowed.size();
  const std::size_t k = std::min(n - 1, static_cast<std::size_t>(u * static_cast<double>(n)));
  return {safe.allowed[k], 1.0 / static_cast<double>(n)};
}

GridPolicy::Choice UncertaintyPolicy::Choose(const History&, const GridModel& model,
                                             const SafeSet& safe, const SafetyLimits&,
                                             const ProposeOptions&) const {
  return ArgmaxAllowed(safe, [&](int g) { return model.std(g); });
}

GridPolicy::Choice DiversityPolicy::Choose(const History& history, const GridModel& model,
                                           const SafeSet& safe, const SafetyLimits&,
                                           const ProposeOptions&) const {
  return ArgmaxAllowed(safe, [&](int g) {
    double nearest = std::numeric_limits<double>::infinity();
    for (const Observation& o : history)
      nearest = std::min(nearest, std::abs(model.grid(g) - o.setting));
    return nearest;
  });
}

bool BaoPolicy::Options::IsValid(std::string* why) const {
  if (!(eta > 0.0 && std::isfinite(eta))) {
    *why = "eta must be finite and > 0";
    return false;
  }
  return true;
}

BaoPolicy::BaoPolicy() : BaoPolicy(Options{}) {}

BaoPolicy::BaoPolicy(const Options& options) : options_(options) {
  std::string why;
  assert(options_.IsValid(&why));
  (void)why;
}

double BaoPolicy::Beta(int t) {
  const double tt = static_cast<double>(std::max(t, 1));
  return 2.0 * std::log(tt * tt * M_PI * M_PI / 6.0);
}

GridPolicy::Choice BaoPolicy::Choose(const History& history, const GridModel& model,
                                     const SafeSet& safe, const SafetyLimits&,
                                     const ProposeOptions&) const {
  const double root = std::sqrt(options_.eta * Beta(static_cast<int>(history.size())));
  return ArgmaxAllowed(
      safe, [&](int g) { return model.ObjectiveMean(g) + root * model.ObjectiveStd(g); });
}

GridPolicy::Choice SafeOptPolicy::Choose(const History&, const GridModel& model,
                                         const SafeSet& safe, const SafetyLimits& limits,
                                         const ProposeOptions&) const {
  const double z = safe.z;
  // Maximizers: objective upper bound at least the best objective lower bound in the safe set.
  double best_lower = -std::numeric_limits<double>::infinity();
  for (int g : safe.allowed) {
    best_lower = std::max(best_lower, model.ObjectiveMean(g) - z * model.ObjectiveStd(g));
  }
  std::vector<char> maximizer(model.size(), 0);
  int best_m = -1;
  for (int g : safe.allowed) {
    if (model.ObjectiveMean(g) + z * model.ObjectiveStd(g) >= best_lower) {
      maximizer[g] = 1;
      if (best_m < 0 || model.std(g) > model.std(best_m)) best_m = g;
    }
  }
  assert(best_m >= 0);  // the argmax of the lower bound is always a maximizer

  // Expanders can only win with a wider interval than the best maximizer; try those in order of
  // decreasing width (ties: lowest index) and take the first that is an expander.
  std::vector<int> candidates;
  for (int g : safe.allowed) {
    if (!maximizer[g] && model.std(g) > model.std(best_m)) candidates.push_back(g);
  }
  std::stable_sort(candidates.begin(), candidates.end(),
                   [&](int a, int b) { return model.std(a) > model.std(b); });
  // The points an expansion could make safe: inside the hard limits, neither certified nor
  // declared safe.
  std::vector<int> targets;
  for (int g = 0; g < model.size(); ++g) {
    if (safe.hard_ok[g] && !safe.IsSafe(g)) targets.push_back(g);
  }
  if (!candidates.empty() && !targets.empty()) {
    Eigen::MatrixXd target_points(static_cast<Eigen::Index>(targets.size()), 1);
    for (std::size_t i = 0; i < targets.size(); ++i) {
      target_points(static_cast<Eigen::Index>(i), 0) = model.grid(targets[i]);
    }
    for (int g : candidates) {
      gp::GaussianProcess hypothetical = *model.gp;
      const double optimistic = model.mean(g) + z * model.std(g);
      if (!hypothetical.AddObservation(Eigen::VectorXd::Constant(1, model.grid(g)), optimistic)
               .IsUsable()) {
        continue;
      }
      const gp::Posterior after = hypothetical.Predict(target_points);
      for (Eigen::Index i = 0; i < after.mean.size(); ++i) {
        const double sd = std::sqrt(std::max(after.latent_variance(i), 0.0));
        if (after.mean(i) - z * sd >= limits.threshold) return {g, 2.0 * z * model.std(g)};
      }
    }
  }
  return {best_m, 2.0 * z * model.std(best_m)};
}

}  // namespace safetune::policy
