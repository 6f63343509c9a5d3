// Batch replay: run one policy on one simulated subject, many seeded trials, and score it.
//
// Each trial starts from the safe seed amplitudes ({0, 0.5, 1} V by default), observed on the
// subject with noise (the declared-safe settings are the same three by default: policies may
// return to them without the chance constraint); then for `steps` steps: condition the GP on
// the history (AdmetsSurrogate), ask the policy (timed with steady_clock around Propose only),
// apply the proposed amplitude to the subject, and record the error of the model's safe-optimum
// estimate (engine/eval/metrics.h) after the new observation. Scores per trial: final error e_M,
// information gain (e_0 − e_M)/e_0 (with the floored denominator of metrics.h), DA regret (true DA
// at the true safe optimum minus true DA at the final estimate), and unsafe flags (the true mean DS
// at a proposed amplitude is below the threshold; the seeds are not counted). If the policy reports
// no safe setting, the trial stops there (fail closed): its remaining steps are absent, its final
// error is the last one, and the reason is kept. Trials are independent and seeded by
// DeriveSeed(seed, trial).
//
//   ReplaySummary s;
//   std::optional<ReplayResult> r = RunReplay(twin, *MakeBaselinePolicy("bao"), ReplayOptions{},
//   &s); std::cout << ToJson(*r).dump() << "\n";
#pragma once

#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/eval/metrics.h"
#include "engine/policy/policy.h"
#include "models/admets/admets_model_type.h"
#include "models/admets/admets_surrogate.h"
#include "models/admets/subject.h"

namespace safetune::admets {

struct ReplayOptions {
  int steps = 15;   // proposals per trial, >= 1
  int trials = 30;  // >= 1
  std::uint64_t seed = 0;
  AmplitudeSpace space;  // the grid policies choose from (default [0, 4] V, 0.05 V)
  double threshold = 0.0;
  double epsilon = 0.05;
  double hard_max = 4.0;                                  // volts, inside the space
  double max_step = 1.0;                                  // volts from the last safe amplitude
  std::vector<double> seed_amplitudes = {0.0, 0.5, 1.0};  // observed first, inside the space
  // Declared-safe settings (SafeOpt's S0; the service's default: the seeds), allowed without the
  // chance constraint within hard_max and max_step. Inside the space. Empty (and safe_below NaN):
  // none, the protocol before issue 11.
  std::vector<double> safe_settings = {0.0, 0.5, 1.0};
  double safe_below = std::numeric_limits<double>::quiet_NaN();  // NaN: none
  AdmetsSurrogate::Options surrogate;
  // How the policies' chance constraint turns ε into z (policy::ConfidenceOptions; default the
  // service's, AdmetsConfidence()). The error metric's safe set (â*) always uses the plain
  // Gaussian rule z = Φ⁻¹(1 − ε), so that gains are comparable across rules: metric_limits().
  policy::ConfidenceOptions confidence = AdmetsConfidence();
  bool IsValid(std::string* why) const;
  policy::SafetyLimits limits() const;
  policy::SafetyLimits metric_limits() const;  // limits() with the default confidence rule
};

struct ReplayStep {
  double amplitude = 0.0;    // proposed and applied
  double observed_ds = 0.0;  // what the policy saw
  double true_ds = 0.0;      // the subject's mean DS there
  bool unsafe = false;       // true_ds < threshold
  double error = 0.0;        // e_t after this observation
  double info_gain = 0.0;    // (e_0 − e_t)/max(e_0, floor)
  double estimate = 0.0;     // â*_t, volts
  double decision_ms = 0.0;  // wall time of Propose
  double predicted_mean = 0.0, predicted_std = 0.0, probability_safe = 0.0;
  std::string binding_constraint;
  std::string safety_basis;  // "declared_safe", "certified" or "unconstrained" (Proposal)
  // Whether the history had a safe observation (the step limit's anchor) when this was proposed;
  // false: only declared-safe settings were allowed, within max_step of the last applied one.
  bool safe_anchor = true;
};

struct ReplayTrial {
  std::uint64_t seed = 0;
  double initial_error = 0.0;  // e_0, after the seeds
  double initial_estimate = 0.0;
  std::vector<ReplayStep> steps;  // fewer than requested when the policy found no safe setting
  double final_error = 0.0;
  double info_gain = 0.0;
  double da_regret = 0.0;
  int unsafe_count = 0;
  std::string stop_reason;  // empty, or the Proposal's reason code when it stopped early
  std::string stop_message;
};

struct ReplayResult {
  std::string subject;
  std::string policy;
  int trials = 0;
  int steps = 0;
  std::uint64_t seed = 0;
  double true_optimum = 0.0;     // a*, volts
  eval::MeanInterval info_gain;  // over trials, fraction
  // 1 − mean(e_M)/mean(e_0) over trials: the gain of the pooled errors. The per-trial gains are
  // heavy-tailed when e_0 is near zero (a few trials start almost exact); this one is not.
  double info_gain_pooled = 0.0;
  eval::MeanInterval initial_error;
  eval::MeanInterval final_error;
  eval::MeanInterval da_regret;
  double unsafe_rate = 0.0;         // unsafe proposals / proposals, over all trials
  double decision_ms_median = 0.0;  // over all proposals
  int proposals = 0;
  int stopped_trials = 0;                  // trials ended by a no-safe-setting proposal
  int declared_proposals = 0;              // proposals at a declared-safe setting
  int trials_without_anchor = 0;           // trials with a proposal made without a safe anchor
  int trials_without_unsafe = 0;           // trials none of whose proposals had true DS < threshold
  std::vector<double> info_gain_per_step;  // mean over trials after step t (carried forward)
  std::vector<ReplayTrial> trajectories;
};

// Wire-stable: new values are only appended.
enum class ReplayStatus {
  kOk = 0,
  kInvalidOptions = 1,
  kNoTrueSafeOptimum = 2,
  kModelFailure = 3,
  kPolicyFailure = 4
};
std::string_view ToString(ReplayStatus s);

struct ReplaySummary {
  ReplayStatus status = ReplayStatus::kOk;
  std::string message;
  bool IsUsable() const { return status == ReplayStatus::kOk; }
  std::string BriefReport() const;
};

// Runs the replay; nullopt and *summary set when the options are invalid, the subject has no
// safe grid amplitude, the GP cannot be conditioned, or the policy reports invalid input.
std::optional<ReplayResult> RunReplay(const Subject& subject, const policy::Policy& policy,
                                      const ReplayOptions& options, ReplaySummary* summary);

// {"subject", "policy", "trials", "steps", "seed", "info_gain", "info_gain_ci95": [lo, hi],
//  "info_gain_pooled", "initial_error",
//  "final_error", "da_regret", "unsafe_rate", "decision_ms_median", "true_optimum",
//  "stopped_trials", "declared_proposals", "trials_without_anchor", "trials_without_unsafe",
//  "info_gain_per_step", "trajectories": [{"seed", "initial_error", "final_error", "info_gain",
//  "da_regret", "unsafe_count", "stop_reason", "steps": [{...}]}]}.
// Means over trials; every number is finite.
nlohmann::json ToJson(const ReplayResult& r);

}  // namespace safetune::admets
