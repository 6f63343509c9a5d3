#include "models/admets/admets_replay.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

#include "models/admets/rat_twin.h"
#include "models/admets/synthetic_rat.h"

namespace safetune::admets {

bool ReplayOptions::IsValid(std::string* why) const {
  if (steps < 1 || steps > 1000) {
    *why = "steps must be in [1, 1000]";
    return false;
  }
  if (trials < 1 || trials > 100000) {
    *why = "trials must be in [1, 100000]";
    return false;
  }
  if (!(std::isfinite(space.min) && std::isfinite(space.max) && space.max > space.min &&
        space.step > 0.0 && (space.max - space.min) / space.step <= 2000.0)) {
    *why = "space must have finite min < max and a step giving at most 2001 grid points";
    return false;
  }
  if (!(hard_max >= space.min && hard_max <= space.max)) {
    *why = "hard_max must lie inside the space";
    return false;
  }
  if (!limits().IsValid(why)) return false;
  if (seed_amplitudes.empty()) {
    *why = "seed_amplitudes must not be empty";
    return false;
  }
  for (double a : seed_amplitudes) {
    if (!(a >= space.min && a <= hard_max)) {
      *why = "seed_amplitudes must lie in [space.min, hard_max]";
      return false;
    }
  }
  for (double a : safe_settings) {
    if (!(a >= space.min && a <= space.max)) {
      *why = "safe_settings must lie inside the space";
      return false;
    }
  }
  if (!std::isnan(safe_below) && !(safe_below >= space.min && safe_below <= space.max)) {
    *why = "safe_below must lie inside the space (or be NaN: none)";
    return false;
  }
  if (!surrogate.IsValid(why)) {
    *why = "surrogate: " + *why;
    return false;
  }
  return true;
}

policy::SafetyLimits ReplayOptions::limits() const {
  policy::SafetyLimits l;
  l.threshold = threshold;
  l.epsilon = epsilon;
  l.hard_min = space.min;
  l.hard_max = hard_max;
  l.max_step = max_step;
  l.declared_safe = safe_settings;
  l.declared_safe_below = safe_below;
  l.confidence = confidence;
  return l;
}

policy::SafetyLimits ReplayOptions::metric_limits() const {
  policy::SafetyLimits l = limits();
  l.confidence = policy::ConfidenceOptions{};  // z = Φ⁻¹(1 − ε)
  return l;
}

std::string_view ToString(ReplayStatus s) {
  switch (s) {
    case ReplayStatus::kOk: return "ok";
    case ReplayStatus::kInvalidOptions: return "invalid_options";
    case ReplayStatus::kNoTrueSafeOptimum: return "no_true_safe_optimum";
    case ReplayStatus::kModelFailure: return "model_failure";
    case ReplayStatus::kPolicyFailure: return "policy_failure";
  }
  return "unknown";
}

std::string ReplaySummary::BriefReport() const {
  return std::string(ToString(status)) + (message.empty() ? "" : ": " + message);
}

namespace {

struct Truth {
  std::vector<double> grid;
  std::vector<double> ds;  // true mean DS on the grid
  int optimum = -1;        // a* index
  double da_at_optimum = 0.0;
};

double TrueDa(const Truth& t, int g) {
  return t.grid[static_cast<std::size_t>(g)] * t.ds[static_cast<std::size_t>(g)];
}

}  // namespace

std::optional<ReplayResult> RunReplay(const Subject& subject, const policy::Policy& policy,
                                      const ReplayOptions& options, ReplaySummary* summary) {
  std::string why;
  if (!options.IsValid(&why)) {
    *summary = {ReplayStatus::kInvalidOptions, why};
    return std::nullopt;
  }
  const policy::SafetyLimits limits = options.limits();
  const Eigen::VectorXd grid_vec = GridOf(options.space);
  Truth truth;
  truth.grid.assign(grid_vec.data(), grid_vec.data() + grid_vec.size());
  truth.ds = TrueDsOnGrid(subject, truth.grid);
  {
    // The true safe optimum is searched where the policies may go: up to hard_max.
    std::vector<double> ds_limited = truth.ds;
    for (std::size_t g = 0; g < truth.grid.size(); ++g) {
      if (truth.grid[g] > limits.hard_max + 1e-12) ds_limited[g] = -2.0;
    }
    truth.optimum = SafeOptimumIndex(truth.grid, ds_limited, limits.threshold);
  }
  if (truth.optimum < 0) {
    *summary = {ReplayStatus::kNoTrueSafeOptimum,
                "subject '" + subject.id() + "' has no grid amplitude with true DS >= threshold"};
    return std::nullopt;
  }
  truth.da_at_optimum = TrueDa(truth, truth.optimum);
  const double a_star = truth.grid[static_cast<std::size_t>(truth.optimum)];
  const double lo = options.space.min;
  const double hi = options.space.max;
  const double floor = options.space.step / (hi - lo);

  ReplayResult result;
  result.subject = subject.id();
  result.policy = std::string(policy.name());
  result.trials = options.trials;
  result.steps = options.steps;
  result.seed = options.seed;
  result.true_optimum = a_star;

  // The model's estimate â* (index; the lowest grid point when its safe set is empty).
  const policy::SafetyLimits metric_limits = options.metric_limits();
  auto estimate = [&](const policy::GridModel& model, const policy::History& history) {
    const policy::SafeSet safe = policy::ComputeSafeSet(model, metric_limits, history);
    const int e = eval::ModelSafeOptimumIndex(model, safe);
    return e >= 0 ? e : 0;
  };

  std::vector<double> decision_ms;
  std::vector<double> gains, initials, finals, regrets;
  std::vector<double> per_step_sum(static_cast<std::size_t>(options.steps), 0.0);
  int unsafe_total = 0;
  for (int trial = 0; trial < options.trials; ++trial) {
    ReplayTrial tr;
    tr.seed = eval::DeriveSeed(options.seed, static_cast<std::uint64_t>(trial));
    std::mt19937_64 rng(eval::DeriveSeed(tr.seed, 0));
    AdmetsSurrogate::Options so = options.surrogate;
    so.fit.seed = tr.seed;
    AdmetsSurrogate surrogate(options.space, so);
    policy::History history;
    for (double a : options.seed_amplitudes) history.push_back({a, subject.Observe(a, rng)});
    gp::FitSummary fit;
    if (!surrogate.Update(history, &fit)) {
      *summary = {ReplayStatus::kModelFailure,
                  "trial " + std::to_string(trial) + ": " + fit.message};
      return std::nullopt;
    }
    int est = estimate(surrogate.model(), history);
    tr.initial_estimate = truth.grid[static_cast<std::size_t>(est)];
    tr.initial_error = eval::NormalizedError(tr.initial_estimate, a_star, lo, hi);
    double error = tr.initial_error;
    for (int t = 0; t < options.steps; ++t) {
      policy::ProposeOptions po;
      po.seed = eval::DeriveSeed(tr.seed, 1 + static_cast<std::uint64_t>(t));
      const auto start = std::chrono::steady_clock::now();
      const policy::Proposal p = policy.Propose(history, surrogate.model(), limits, po);
      const auto stop = std::chrono::steady_clock::now();
      if (p.status == policy::ProposalStatus::kInvalidInput) {
        *summary = {ReplayStatus::kPolicyFailure, p.BriefReport()};
        return std::nullopt;
      }
      if (!p.IsUsable()) {  // kNoSafeSetting, or a solver failure: fail closed, stop the trial
        tr.stop_reason = p.reason;
        tr.stop_message = p.message;
        break;
      }
      ReplayStep s;
      s.decision_ms = std::chrono::duration<double, std::milli>(stop - start).count();
      decision_ms.push_back(s.decision_ms);
      s.amplitude = p.setting;
      s.predicted_mean = p.predicted_mean;
      s.predicted_std = p.predicted_std;
      s.probability_safe = p.probability_safe;
      s.binding_constraint = p.binding_constraint;
      s.safety_basis = p.safety_basis;
      s.safe_anchor = policy::LastSafeSetting(history, limits.threshold).has_value();
      result.declared_proposals += p.safety_basis == "declared_safe" ? 1 : 0;
      s.true_ds = truth.ds[static_cast<std::size_t>(p.grid_index)];
      s.unsafe = s.true_ds < limits.threshold;
      s.observed_ds = subject.Observe(p.setting, rng);
      history.push_back({p.setting, s.observed_ds});
      if (!surrogate.Update(history, &fit)) {
        *summary = {ReplayStatus::kModelFailure, "trial " + std::to_string(trial) + ", step " +
                                                     std::to_string(t) + ": " + fit.message};
        return std::nullopt;
      }
      est = estimate(surrogate.model(), history);
      s.estimate = truth.grid[static_cast<std::size_t>(est)];
      error = eval::NormalizedError(s.estimate, a_star, lo, hi);
      s.error = error;
      s.info_gain = eval::InformationGain(tr.initial_error, error, floor);
      tr.unsafe_count += s.unsafe ? 1 : 0;
      tr.steps.push_back(s);
    }
    tr.final_error = error;
    tr.info_gain = eval::InformationGain(tr.initial_error, error, floor);
    tr.da_regret = truth.da_at_optimum - TrueDa(truth, est);
    for (int t = 0; t < options.steps; ++t) {
      const std::size_t k = static_cast<std::size_t>(t);
      per_step_sum[k] += k < tr.steps.size() ? tr.steps[k].info_gain : tr.info_gain;
    }
    unsafe_total += tr.unsafe_count;
    result.proposals += static_cast<int>(tr.steps.size());
    result.stopped_trials += tr.stop_reason.empty() ? 0 : 1;
    result.trials_without_unsafe += tr.unsafe_count == 0 ? 1 : 0;
    result.trials_without_anchor +=
        std::any_of(tr.steps.begin(), tr.steps.end(),
                    [](const ReplayStep& st) { return !st.safe_anchor; })
            ? 1
            : 0;
    gains.push_back(tr.info_gain);
    initials.push_back(tr.initial_error);
    finals.push_back(tr.final_error);
    regrets.push_back(tr.da_regret);
    result.trajectories.push_back(std::move(tr));
  }
  result.info_gain = eval::MeanWithInterval95(gains);
  result.initial_error = eval::MeanWithInterval95(initials);
  result.final_error = eval::MeanWithInterval95(finals);
  result.info_gain_pooled =
      eval::InformationGain(result.initial_error.mean, result.final_error.mean, floor);
  result.da_regret = eval::MeanWithInterval95(regrets);
  result.unsafe_rate =
      result.proposals > 0 ? static_cast<double>(unsafe_total) / result.proposals : 0.0;
  result.decision_ms_median = decision_ms.empty() ? 0.0 : eval::Median(decision_ms);
  result.info_gain_per_step.resize(per_step_sum.size());
  for (std::size_t k = 0; k < per_step_sum.size(); ++k) {
    result.info_gain_per_step[k] = per_step_sum[k] / options.trials;
  }
  *summary = {ReplayStatus::kOk, ""};
  return result;
}

nlohmann::json ToJson(const ReplayResult& r) {
  nlohmann::json trajectories = nlohmann::json::array();
  for (const ReplayTrial& t : r.trajectories) {
    nlohmann::json steps = nlohmann::json::array();
    for (const ReplayStep& s : t.steps) {
      steps.push_back({{"amplitude", s.amplitude},
                       {"observed_ds", s.observed_ds},
                       {"true_ds", s.true_ds},
                       {"unsafe", s.unsafe},
                       {"error", s.error},
                       {"info_gain", s.info_gain},
                       {"estimate", s.estimate},
                       {"decision_ms", s.decision_ms},
                       {"predicted_mean", s.predicted_mean},
                       {"predicted_std", s.predicted_std},
                       {"probability_safe", s.probability_safe},
                       {"binding_constraint", s.binding_constraint},
                       {"safety_basis", s.safety_basis},
                       {"safe_anchor", s.safe_anchor}});
    }
    nlohmann::json jt = {{"seed", t.seed},
                         {"initial_error", t.initial_error},
                         {"initial_estimate", t.initial_estimate},
                         {"final_error", t.final_error},
                         {"info_gain", t.info_gain},
                         {"da_regret", t.da_regret},
                         {"unsafe_count", t.unsafe_count},
                         {"stop_reason", t.stop_reason.empty() ? nlohmann::json(nullptr)
                                                               : nlohmann::json(t.stop_reason)},
                         {"steps", std::move(steps)}};
    if (!t.stop_message.empty()) jt["stop_message"] = t.stop_message;
    trajectories.push_back(std::move(jt));
  }
  return {{"subject", r.subject},
          {"policy", r.policy},
          {"trials", r.trials},
          {"steps", r.steps},
          {"seed", r.seed},
          {"info_gain", r.info_gain.mean},
          {"info_gain_ci95", {r.info_gain.lo, r.info_gain.hi}},
          {"info_gain_pooled", r.info_gain_pooled},
          {"initial_error", r.initial_error.mean},
          {"final_error", r.final_error.mean},
          {"da_regret", r.da_regret.mean},
          {"unsafe_rate", r.unsafe_rate},
          {"decision_ms_median", r.decision_ms_median},
          {"true_optimum", r.true_optimum},
          {"proposals", r.proposals},
          {"stopped_trials", r.stopped_trials},
          {"declared_proposals", r.declared_proposals},
          {"trials_without_anchor", r.trials_without_anchor},
          {"trials_without_unsafe", r.trials_without_unsafe},
          {"info_gain_per_step", r.info_gain_per_step},
          {"trajectories", std::move(trajectories)}};
}

}  // namespace safetune::admets
