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

class AdmetsModelType final : public ModelType {
 public:
  std::string_view name() const override { return kModelTypeName; }
  nlohmann::json Describe() const override;
  std::optional<SessionConfig> ValidateSessionConfig(const nlohmann::json& space,
                                                     const nlohmann::json& safety,
                                                     const nlohmann::json& lambda,
                                                     FieldError* error) const override;
  std::optional<SafetySpec> ValidateSafetyPatch(const SessionConfig& current,
                                                const nlohmann::json& patch,
                                                FieldError* error) const override;
  bool ValidateSetting(const SessionConfig& config, const nlohmann::json& setting,
                       FieldError* error) const override;
  bool ValidateOutcome(const nlohmann::json& outcome, FieldError* error) const override;
  std::vector<std::string> PolicyNames() const override;
  std::string DefaultPolicy() const override;
  // An AdmetsAdvisor over admets::LoadAdmetsArtifacts(artifacts_dir), always: when the directory
  // cannot be read it serves the policies that need no artifact, and the warning says why.
  AdvisorLoad LoadAdvisor(const std::filesystem::path& artifacts_dir) const override;

  // The space stored in a validated SessionConfig.
  static AmplitudeSpace SpaceOf(const SessionConfig& config);
};

}  // namespace safetune::admets
