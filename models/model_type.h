// ModelType: what the service needs to know about one kind of system it can tune.
//
// A model type (ADMETS, aircraft) owns the schema of its parameter space, settings and outcomes,
// and its safety-spec defaults. The server validates every request body against it before
// anything is stored, and lists the registered types at GET /v1/model-types.
//
// Validation never asserts: a bad request yields a FieldError naming the JSON path
// ("space.amplitude.max", "safety.epsilon", "setting.amplitude") and saying what is wrong.
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

namespace safetune {

struct FieldError {
  // kMalformed: wrong JSON type, missing or unknown member (HTTP 400);
  // kInvalidValue: well-formed but outside what the model type accepts (HTTP 422).
  enum class Kind { kMalformed, kInvalidValue };
  std::string field;    // dotted JSON path of the offending value
  std::string message;  // what is wrong, for a person
  Kind kind = Kind::kInvalidValue;
  // Optional machine-readable code for the API ("unknown_field", "missing_field",
  // "invalid_type"); empty means the generic code of `kind`.
  std::string code = "";
};

class Advisor;  // models/advisor.h

// The safety specification of a session, common to every model type.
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
  // normalized it (ADMETS: {"rule", "scale", "monotone"}); null: the model type's default.
  nlohmann::json confidence = nullptr;

  // {"threshold", "epsilon", "hard_max", "max_step", "safe_settings": [...],
  //  "safe_below": number | null, "session_risk": number | null, "planned_steps"}, and
  // "confidence" only when set (so specs without one read as before).
  nlohmann::json ToJson() const;
  // The inverse of ToJson for a stored spec. A spec stored before declared-safe settings existed
  // has none of the new members: it declares nothing and has no risk budget (its sessions keep
  // the semantics they were created with; PATCH can declare settings). Throws nlohmann::json::exception on a malformed document
  // (stored data is written by ToJson only).
  static SafetySpec FromStored(const nlohmann::json& j);
};

// A session's validated, normalized configuration (defaults filled in).
struct SessionConfig {
  nlohmann::json space;  // the model type's parameter space, normalized
  SafetySpec safety;
  double lambda = 1.0;  // trade-off between information (Q) and probability of safety
};

class ModelType {
 public:
  virtual ~ModelType() = default;

  virtual std::string_view name() const = 0;
  // GET /v1/model-types entry: name, description, parameter schema and defaults.
  virtual nlohmann::json Describe() const = 0;

  // Validates the optional `space`, `safety` and `lambda` members of a session-create body and
  // fills in defaults. `space` / `safety` may be null (absent): defaults apply.
  virtual std::optional<SessionConfig> ValidateSessionConfig(const nlohmann::json& space,
                                                             const nlohmann::json& safety,
                                                             const nlohmann::json& lambda,
                                                             FieldError* error) const = 0;

  // Validates new limits for an existing session (PATCH); `patch` holds any of threshold,
  // epsilon, hard_max, max_step, safe_settings, safe_below (null clears it). Returns the merged
  // spec.
  virtual std::optional<SafetySpec> ValidateSafetyPatch(const SessionConfig& current,
                                                        const nlohmann::json& patch,
                                                        FieldError* error) const = 0;

  // A setting actually applied to the subject, e.g. {"amplitude": 1.5}; must lie in the space.
  virtual bool ValidateSetting(const SessionConfig& config, const nlohmann::json& setting,
                               FieldError* error) const = 0;
  // A measured outcome, e.g. {"ds": 0.3}.
  virtual bool ValidateOutcome(const nlohmann::json& outcome, FieldError* error) const = 0;

  // The configuration of a stored session (space and safety as ValidateSessionConfig normalized
  // them, and lambda). Default: the space as stored and SafetySpec::FromStored. Throws
  // nlohmann::json::exception on a malformed document (stored data is written by the server).
  virtual SessionConfig ParseStoredConfig(const std::string& space_json,
                                          const std::string& safety_json, double lambda) const;

  // The policies a session may name (empty: none is selectable), and the one it gets otherwise.
  // Known without any trained artifact, so sessions are validated on a server without models.
  virtual std::vector<std::string> PolicyNames() const { return {}; }
  virtual std::string DefaultPolicy() const { return ""; }

  // The type's advisor over the trained artifacts in `artifacts_dir` (models/<name>), with what
  // the operator should be told about them.
  struct AdvisorLoad {
    std::unique_ptr<const Advisor> advisor;  // null: this type has no advisor on this server
    bool warning = false;                     // log_message is a warning, not information
    std::string log_message;
    nlohmann::json log_fields = nlohmann::json::object();
  };
  // Default: no advisor (the type's sessions answer 503 models_unavailable to suggestions).
  virtual AdvisorLoad LoadAdvisor(const std::filesystem::path& artifacts_dir) const;
};

// The model types this build can run, by name. The registry owns them; it is immutable after
// construction and safe to share between threads.
class ModelTypeRegistry {
 public:
  // Every model type compiled into this binary.
  static ModelTypeRegistry BuiltIn();

  void Add(std::unique_ptr<ModelType> type);
  const ModelType* Find(std::string_view name) const;  // nullptr when unknown
  std::vector<const ModelType*> All() const;

 private:
  std::vector<std::shared_ptr<const ModelType>> types_;
};

// Shared validation helpers for model types: read an optional finite number at `field`.
// Returns false and sets *error when present but not a finite number, or outside [lo, hi].
bool ReadOptionalNumber(const nlohmann::json& object, const std::string& key,
                        const std::string& path, double lo, double hi, double* out,
                        FieldError* error);
// Rejects members of `object` not in `allowed` (unknown fields are errors, not ignored).
bool RejectUnknownMembers(const nlohmann::json& object, const std::vector<std::string>& allowed,
                          const std::string& path, FieldError* error);

}  // namespace safetune
