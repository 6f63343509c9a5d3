// AdmetsAdvisor: the ADMETS model type's Advisor (models/advisor.h).
//
// The server does no numerics itself (architecture.md): this class only wires a session's stored
// configuration and history into the functions the replay and the bench use — the GP surrogate
// (admets::AdmetsSurrogate), the policy factory (admets::MakeAdmetsPolicy) over the artifacts
// loaded once at startup, the safe set (policy::ComputeSafeSet) and the safe-optimum estimate
// (eval::ModelSafeOptimumIndex) — and renders the result, with its full provenance, as JSON.
//
// Determinism: the GP fit and the policy draw from one seed derived from (session seed, session
// id, observation count) — SeedFor() — and the surrogate is built from scratch from the whole
// history on every call, so the same stored history gives bit-for-bit the same suggestion after a
// restart. Thread-safe: every method is const and the artifacts are read-only.
//
// The Advisor methods read a SessionSnapshot ({"amplitude"} settings, {"ds"} outcomes) into an
// AdviceInput, the typed view the numerics use (InputOf), and answer from it.
//
//   AdmetsAdvisor advisor(artifacts, "");
//   Advice a = advisor.Suggest(snapshot);        // or SuggestFor(AdviceInput)
//   if (a.status == Advice::Status::kNoSafeSetting) { 409 with a.code / a.message }
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/policy/policy.h"
#include "engine/safety/risk_budget.h"
#include "models/admets/admets_model_type.h"
#include "models/admets/admets_policies.h"
#include "models/advisor.h"
#include "models/model_type.h"

namespace safetune::admets {

// One stored observation as the advisor needs it.
struct AdviceObservation {
  double amplitude = 0.0;
  std::optional<double> ds;  // absent for failed / aborted (no data)
  std::string status;        // completed | adverse | failed | aborted
};

struct AdviceInput {
  std::string session_id;
  std::int64_t session_seed = 0;
  std::string policy;    // an AdmetsPolicyNames() entry
  double lambda1 = 1.0;  // the session's lambda (meta: information vs probability of safety)
  admets::AmplitudeSpace space;
  SafetySpec safety;
  std::int64_t observation_count = 0;  // every stored observation, with or without data
  std::vector<AdviceObservation> observations;
  bool want_lp_text = true;  // meta: keep the MILP as LP text
  // The risk budget's state (safety.session_risk): the session's consumed suggestions (those an
  // observation named) and the sum of the risk they spent (RiskSpentBy of each).
  int consumed_suggestions = 0;
  double risk_spent = 0.0;
};

// "unknown policy 'x' (one of: meta ... random)".
std::string UnknownPolicyMessage(const std::string& name);

class AdmetsAdvisor final : public Advisor {
 public:
  // `artifacts` may be absent (the directory could not be read): then only the policies that
  // need no artifact are available, and `load_error` explains the rest.
  AdmetsAdvisor(std::optional<admets::AdmetsArtifacts> artifacts, std::string load_error);

  // Advisor.
  std::string_view model_type() const override { return kModelTypeName; }
  std::vector<std::string> PolicyNames() const override;
  std::string DefaultPolicy() const override;
  PolicyCheck CheckPolicy(const std::string& name, double lambda) const override;
  Advice Suggest(const SessionSnapshot& session) const override;
  // {"grid", "mean", ...} as Posterior(AdviceInput) below, or kModelFailure.
  AdvisorResult Posterior(const SessionSnapshot& session) const override;
  // The CSV's column names: subject_column, amplitude_column, ds_column (DatasetOptions).
  std::vector<std::string> ReplayDatasetOptions() const override;
  // Rows {subject, amplitude (V, [0, 20]), ds ([-1, 1])}, or CSV text (admets::ParseDatasetCsv
  // with the request's column names): the errors the API has always given for them (400
  // unknown_field / invalid_argument, 413 too_many_rows, 422 invalid_value / invalid_dataset).
  AdvisorResult ReadReplayDataset(ReplayRequest* request) const override;
  // admets::ToJson(ReplayResult); kInvalidRequest (field "subject") when the subject cannot
  // make a twin or the replay fails.
  AdvisorResult Replay(const ReplayRequest& request) const override;

  // The typed view of a snapshot. Throws nlohmann::json::exception when a stored setting or
  // outcome is not the {"amplitude"} / {"ds"} ModelType validated (a corrupt database).
  static AdviceInput InputOf(const SessionSnapshot& session);

  // Whether `name` is an ADMETS policy at all (sessions are validated against this).
  static bool IsKnownPolicy(const std::string& name);
  // Whether it can be built with the loaded artifacts; *why otherwise.
  bool IsAvailable(const std::string& name, double lambda1, std::string* why) const;
  // The policy built over the loaded artifacts; nullptr and *why when it cannot be.
  std::unique_ptr<policy::Policy> MakePolicy(const std::string& name,
                                             const admets::AdmetsPolicyOptions& options,
                                             std::string* why) const;

  // The next setting ({"amplitude": volts}), or why there is none. Never throws for bad data.
  Advice SuggestFor(const AdviceInput& input) const;

  // The posterior on the grid: {"grid", "mean", "std", "lower", "upper", "z",
  // "probability_safe", "safe", "safe_set", "allowed", "declared_safe", "optimum", "gp", "seed",
  // ...}. "safe" / "safe_set": certified or declared safe, inside the hard limits.
  // std::nullopt and *code/*why when the GP cannot be conditioned.
  std::optional<nlohmann::json> PosteriorFor(const AdviceInput& input, std::string* code,
                                             std::string* why) const;

  // The risk a stored suggestion spent, from its provenance: risk.spends when it was made under
  // a budget; otherwise its epsilon when it was certified (a suggestion stored before
  // declared-safe settings existed has no safety_basis and was certified), 0 when declared safe.
  static double RiskSpentBy(const nlohmann::json& provenance);
  // The policy limits of the next decision: the session's (LimitsFromSpec), with the chance
  // constraint at the risk budget's ε_t when safety.session_risk is set (no certified point at
  // all once it is spent); *step (may be null) receives the budget's step when there is one.
  static policy::SafetyLimits DecisionLimits(const AdviceInput& input,
                                             std::optional<RiskStep>* step);

  // The seed a session's next suggestion uses: a 53-bit (JSON-exact) SplitMix mix of the session
  // seed, a 64-bit FNV-1a hash of the session id, and the observation count.
  static std::uint64_t SeedFor(const AdviceInput& input);
  // The GP's training data: completed and adverse observations, in order. An adverse outcome
  // enters as min(ds, threshold − 1e-9): it is data, never an anchor for the step limit, and it
  // can only lower the posterior there.
  static policy::History HistoryOf(const AdviceInput& input);

  const std::string& artifact_sha256() const { return artifact_sha256_; }
  const std::string& load_error() const { return load_error_; }
  bool has_artifacts() const { return artifacts_.has_value(); }

 private:
  std::optional<admets::AdmetsArtifacts> artifacts_;
  std::string load_error_;
  std::string artifact_sha256_;
};

}  // namespace safetune::admets
