// ADMETS: deep brain stimulation amplitude tuning (algorithm.md §5).
//
// Space:   {"amplitude": {"min": 0, "max": 4, "step": 0.05}}  volts; the grid the policy uses.
// Setting: {"amplitude": volts}, inside [min, max].
// Outcome: {"ds": discrimination score}, finite, in [-1, 1].
// Safety:  threshold 0 (DS), epsilon 0.05, hard_max = space max, max_step 1 V by default;
//          declared-safe settings safe_settings (default: those of {0, 0.5, 1} V that are grid
//          points of the space; each given one must be a grid point) and safe_below (default
//          null): allowed without the chance constraint, within hard_max and max_step.
#pragma once

#include "models/model_type.h"

namespace safetune::admets {

inline constexpr std::string_view kModelTypeName = "admets";

struct AmplitudeSpace {
  double min = 0.0;
  double max = 4.0;
  double step = 0.05;
};

// The safety specification of an ADMETS session (SessionConfig::safety is its ToJson).
struct SafetySpec {
  double threshold = 0.0;  // the outcome must stay >= threshold ...
  double epsilon = 0.05;   // ... with probability >= 1 - epsilon, epsilon in (0, 0.5]
  double hard_max = 0.0;   // no setting above this (model type's units)
  double max_step = 0.0;   // no setting farther than this from the last safe setting
  // Declared-safe settings (SafeOpt's S0): settings the clinician declares safe, allowed without
  // the chance constraint (still within hard_max and max_step). Increasing, without duplicates,
  // each a grid point of the space. safe_below: every setting up to it is declared safe too.
  std::vector<double> safe_settings;
  std::optional<double> safe_below;
  // The per-session risk budget (engine/safety/risk_budget.h): the total probability δ of an
  // unsafe certified suggestion over the session, spent over planned_steps suggestions. Absent:
  // no budget, every decision uses epsilon.
  std::optional<double> session_risk;
  int planned_steps = 15;
  // How the chance constraint turns epsilon into its multiplier, as the model type validated and
  // normalized it ({"rule", "scale", "monotone"}); null: the model type's default.
  nlohmann::json confidence = nullptr;

  // {"threshold", "epsilon", "hard_max", "max_step", "safe_settings": [...],
  //  "safe_below": number | null, "session_risk": number | null, "planned_steps"}, and
  // "confidence" only when set (so specs without one read as before).
  nlohmann::json ToJson() const;
  // The inverse of ToJson for a stored spec. A spec stored before declared-safe settings existed
  // has none of the new members: it declares nothing and has no risk budget (its sessions keep
  // the semantics they were created with; PATCH can declare settings). Throws
  // nlohmann::json::exception on a malformed document (stored data is written by ToJson only).
  static SafetySpec FromStored(const nlohmann::json& j);
};

// The typed view of an ADMETS SessionConfig: the same space document, the safety spec read.
struct AdmetsConfig {
  nlohmann::json space;
  SafetySpec safety;
  double lambda = 1.0;
  // The model-neutral config ({space, safety.ToJson(), lambda}).
  operator SessionConfig() const;
  // Throws nlohmann::json::exception when config.safety is not a stored SafetySpec.
  static AdmetsConfig Of(const SessionConfig& config);
};

class AdmetsModelType final : public ModelType {
 public:
  std::string_view name() const override { return kModelTypeName; }
  nlohmann::json Describe() const override;
  // ModelType: the typed validations below, as documents.
  std::optional<SessionConfig> ValidateConfig(const nlohmann::json& space,
                                              const nlohmann::json& safety,
                                              const nlohmann::json& lambda,
                                              FieldError* error) const override;
  std::optional<nlohmann::json> MergeSafetyPatch(const SessionConfig& current,
                                                 const nlohmann::json& patch,
                                                 FieldError* error) const override;
  // A safety stored before declared-safe settings existed is shown with them empty.
  SessionConfig ParseStoredConfig(const std::string& space_json, const std::string& safety_json,
                                  double lambda) const override;

  std::optional<AdmetsConfig> ValidateSessionConfig(const nlohmann::json& space,
                                                    const nlohmann::json& safety,
                                                    const nlohmann::json& lambda,
                                                    FieldError* error) const;
  std::optional<SafetySpec> ValidateSafetyPatch(const SessionConfig& current,
                                                const nlohmann::json& patch,
                                                FieldError* error) const;
  bool ValidateSetting(const SessionConfig& config, const nlohmann::json& setting,
                       FieldError* error) const override;
  bool ValidateOutcome(const nlohmann::json& outcome, FieldError* error) const override;
  std::vector<std::string> PolicyNames() const override;
  std::string DefaultPolicy() const override;
  // An AdmetsAdvisor over admets::LoadAdmetsArtifacts(artifacts_dir), always: when the directory
  // cannot be read it serves the policies that need no artifact, and the warning says why.
  AdvisorLoad LoadAdvisor(const std::filesystem::path& artifacts_dir) const override;

  // The space and the safety spec stored in a validated SessionConfig.
  static AmplitudeSpace SpaceOf(const SessionConfig& config);
  static SafetySpec SafetyOf(const SessionConfig& config);
};

}  // namespace safetune::admets
