// The aircraft model type (`model_type: "aircraft"`, issue 13 item 4): one session is one damaged
// airframe, whose damage is latent and never sent; the service learns its dynamics from the
// flown transitions and suggests the next T held actions that return it to the sphere of safe
// flight (models/aircraft/aircraft_decision.h Decide, docs/decisions/aircraft.md).
//
// Space (defaults):
//   {"plant": "gtm_t2", "reference": {"keas": 80, "altitude_ft": 800}, "hold_steps": 4,
//    "horizon": 2, "control_half_range": {"elevator_deg": 19, "aileron_deg": 20,
//    "rudder_deg": 30, "throttle_pct": 32}}
//   One action is held for hold_steps plant steps of 0.05 s (0.2 s); a decision is `horizon`
//   actions. A control may deviate from the reference trim by its half range (u in [-1, 1]).
//   Only the GTM T2 is served ("linear_747" has no learning frame: 422).
// Safety (defaults):
//   {"epsilon": 0.05, "half_widths": {"phi_deg": 30, "theta_deg": 10, "alpha_deg": 5,
//    "beta_deg": 5, "p_deg_s": 60, "q_deg_s": 30, "r_deg_s": 30, "speed_fraction": 0.2,
//    "altitude_ft": 100}, "alpha_max_deg": 10, "l1_scale": 3, "max_rate": 0.5}
//   epsilon: the joint risk of not being back in the L1 sphere (radii l1_scale x half_widths)
//   at t + T; max_rate: |u_s - u_{s-1}| per action and control, in half ranges.
// State (the ask's "state", and each entry of an outcome): the GTM plant's observation, named:
//   tas_fps alpha_deg beta_deg p_deg_s q_deg_s r_deg_s phi_deg theta_deg psi_deg altitude_ft
//   elevator_deg aileron_deg rudder_deg throttle_pct (all required, finite).
// Setting: {"steps": [{"elevator_deg", "aileron_deg", "rudder_deg", "throttle_pct"} x T]}, each
//   control inside trim +- half range.
// Outcome: {"states": [x_t, ..., x_{t+T}]}: the state before the first action and after each.
//
// Every validation names the field at fault ("state.alpha_deg", "setting.steps[1].rudder_deg",
// "outcome.states", ...). Thread-safe: the learning frames (a trim each) are built once per
// configuration and shared (FrameFor).
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "models/aircraft/learning_frame.h"
#include "models/model_type.h"

namespace safetune::aircraft {

inline constexpr std::string_view kModelTypeName = "aircraft";

// A session's configuration as the learning loop reads it.
struct AircraftConfig {
  LearningFrameOptions frame;  // reference, hold, control half ranges, sphere, l1_scale
  int horizon = 2;             // T
  double epsilon = 0.05;
  double max_rate = 0.5;
  double lambda = 1.0;
};

class AircraftModelType final : public ModelType {
 public:
  std::string_view name() const override { return kModelTypeName; }
  nlohmann::json Describe() const override;
  std::optional<SessionConfig> ValidateConfig(const nlohmann::json& space,
                                              const nlohmann::json& safety,
                                              const nlohmann::json& lambda,
                                              FieldError* error) const override;
  std::optional<nlohmann::json> MergeSafetyPatch(const SessionConfig& current,
                                                 const nlohmann::json& patch,
                                                 FieldError* error) const override;
  bool ValidateSetting(const SessionConfig& config, const nlohmann::json& setting,
                       FieldError* error) const override;
  // Any number (>= 2) of states; ValidateSessionOutcome checks T + 1.
  bool ValidateOutcome(const nlohmann::json& outcome, FieldError* error) const override;
  bool ValidateSessionOutcome(const SessionConfig& config, const nlohmann::json& outcome,
                              FieldError* error) const override;
  bool TakesAskState() const override { return true; }
  bool ValidateAskState(const SessionConfig& config, const nlohmann::json& state,
                        FieldError* error) const override;
  std::vector<std::string> PolicyNames() const override;
  std::string DefaultPolicy() const override;
  // {"sphere": {"centre", "radius" (SphereNames), "alpha_max_deg", "norm": "l1"},
  //  "trim_controls", "control_box": {"lower", "upper"} (ControlNames), "hold_seconds"};
  // null when the reference cannot be trimmed.
  nlohmann::json Derived(const SessionConfig& config) const override;
  // An AircraftAdvisor, always (the baselines need no artifact), with meta over
  // `artifacts_dir`/acquisition.json when that file is a valid aircraft acquisition network
  // (LoadAircraftMetaArtifact); otherwise a warning naming the file and its fault, and meta
  // answers 503 policy_unavailable saying so. DefaultPolicy() is `uncertainty` either way
  // (aircraft_advisor.h says why).
  AdvisorLoad LoadAdvisor(const std::filesystem::path& artifacts_dir) const override;

  // The typed view of a validated configuration. Throws nlohmann::json::exception when it is not
  // one ValidateConfig produced.
  static AircraftConfig ConfigOf(const SessionConfig& config);
  // The shared learning frame of a configuration (built and trimmed on first use); nullptr and
  // *why when the reference cannot be trimmed.
  static std::shared_ptr<const LearningFrame> FrameFor(const AircraftConfig& config,
                                                       std::string* why);
};

// The 14 plant observation names of a state object, in order.
const std::vector<std::string>& StateNames();
// The 4 control names of a step object, in order.
const std::vector<std::string>& ControlNames();
// The nine sphere dimensions' names of the learning frame's state 0..8 (deviations).
const std::vector<std::string>& SphereNames();

// A validated state object as the plant's observation vector (14).
Eigen::VectorXd ObservationOf(const nlohmann::json& state);
// A validated step object as physical controls (4), and the scaled action of a frame.
Eigen::VectorXd PhysicalOf(const nlohmann::json& step);
Eigen::VectorXd ScaledAction(const LearningFrame& frame, const Eigen::VectorXd& physical);
// The step object of a scaled action.
nlohmann::json StepJson(const LearningFrame& frame, const Eigen::VectorXd& u);

}  // namespace safetune::aircraft
