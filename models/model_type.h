// ModelType: what the service needs to know about one kind of system it can tune.
//
// A model type (ADMETS, aircraft) owns the schemas of its parameter space, safety specification,
// settings and outcomes, with their defaults. The server validates every request body against it
// before anything is stored, and lists the registered types at GET /v1/model-types.
//
// Validation never asserts: a bad request yields a FieldError naming the JSON path
// ("space.amplitude.max", "safety.epsilon", "setting.amplitude") and saying what is wrong.
// The server never reads inside these documents: it stores and renders what the type validated.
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

// A session's validated, normalized configuration (defaults filled in). The space and the safety
// specification are documents in the model type's own schemas (ADMETS: an amplitude grid and a
// scalar chance constraint; aircraft: a plant and a sphere of safe flight): the type validates,
// normalizes and reads them; the server stores and renders them as they are.
struct SessionConfig {
  nlohmann::json space;   // the model type's parameter space, normalized
  nlohmann::json safety;  // the model type's safety specification, normalized
  double lambda = 1.0;    // trade-off between information (Q) and probability of safety
};

class ModelType {
 public:
  virtual ~ModelType() = default;

  virtual std::string_view name() const = 0;
  // GET /v1/model-types entry: name, description, parameter schema and defaults.
  virtual nlohmann::json Describe() const = 0;

  // Validates the optional `space`, `safety` and `lambda` members of a session-create body and
  // fills in defaults. `space` / `safety` may be null (absent): defaults apply.
  virtual std::optional<SessionConfig> ValidateConfig(const nlohmann::json& space,
                                                      const nlohmann::json& safety,
                                                      const nlohmann::json& lambda,
                                                      FieldError* error) const = 0;

  // Validates new limits for an existing session (PATCH); `patch` holds any members of the
  // type's safety specification. Returns the merged, normalized specification.
  virtual std::optional<nlohmann::json> MergeSafetyPatch(const SessionConfig& current,
                                                         const nlohmann::json& patch,
                                                         FieldError* error) const = 0;

  // A setting actually applied to the subject, e.g. {"amplitude": 1.5}; must lie in the space.
  virtual bool ValidateSetting(const SessionConfig& config, const nlohmann::json& setting,
                               FieldError* error) const = 0;
  // A measured outcome, e.g. {"ds": 0.3}.
  virtual bool ValidateOutcome(const nlohmann::json& outcome, FieldError* error) const = 0;
  // The outcome of one observation of a session. Default: ValidateOutcome (a type whose outcome
  // depends on the session, e.g. the aircraft's horizon of T + 1 states, overrides it).
  virtual bool ValidateSessionOutcome(const SessionConfig& config, const nlohmann::json& outcome,
                                      FieldError* error) const {
    return ValidateOutcome(outcome, error);
  }

  // Whether an ask carries the system's current state (the request member "state", required
  // then), and its validation. Default: no state; a request that sends one is refused.
  virtual bool TakesAskState() const { return false; }
  virtual bool ValidateAskState(const SessionConfig& config, const nlohmann::json& state,
                                FieldError* error) const {
    return true;
  }

  // The configuration of a stored session (space and safety as ValidateConfig normalized
  // them, and lambda), in the type's current schema (a type whose schema gained members fills
  // them in for older sessions). Default: both documents as stored. Throws
  // nlohmann::json::exception on a malformed document (stored data is written by the server).
  virtual SessionConfig ParseStoredConfig(const std::string& space_json,
                                          const std::string& safety_json, double lambda) const;

  // The policies a session may name (empty: none is selectable), and the one it gets otherwise.
  // Known without any trained artifact, so sessions are validated on a server without models.
  virtual std::vector<std::string> PolicyNames() const { return {}; }
  virtual std::string DefaultPolicy() const { return ""; }

  // What the server derives from a session's configuration that a client needs to draw it and
  // cannot compute itself (the aircraft: the trim its sphere of safety is centred on, the
  // sphere's radii and the control box), rendered as the session's `derived` member. Default:
  // null (the configuration says everything).
  virtual nlohmann::json Derived(const SessionConfig& config) const { return nullptr; }

  // The type's advisor over the trained artifacts in `artifacts_dir` (models/<name>), with what
  // the operator should be told about them.
  struct AdvisorLoad {
    std::unique_ptr<const Advisor> advisor;  // null: this type has no advisor on this server
    bool warning = false;                    // log_message is a warning, not information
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
