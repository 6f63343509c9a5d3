#include "models/admets/admets_model_type.h"

#include <cmath>
#include <limits>

namespace safetune::admets {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kMaxAmplitude = 20.0;  // volts; far beyond any stimulator used in the studies
constexpr double kDefaultEpsilon = 0.05;
constexpr double kDefaultMaxStep = 1.0;
constexpr double kDefaultLambda = 1.0;
constexpr int kMaxGridPoints = 2001;

bool RequireObjectOrNull(const nlohmann::json& j, const std::string& path, FieldError* error) {
  if (j.is_null() || j.is_object()) return true;
  *error = {path, "must be an object", FieldError::Kind::kMalformed, "invalid_type"};
  return false;
}

// Checks a full SafetySpec against the space; shared by create and patch.
bool CheckSafety(const SafetySpec& s, const AmplitudeSpace& space, FieldError* error) {
  if (!(s.epsilon > 0.0 && s.epsilon <= 0.5)) {
    *error = {"safety.epsilon", "must be in (0, 0.5]"};
    return false;
  }
  if (s.hard_max < space.min || s.hard_max > space.max) {
    *error = {"safety.hard_max", "must lie inside the amplitude space [min, max]"};
    return false;
  }
  if (!(s.max_step > 0.0)) {
    *error = {"safety.max_step", "must be > 0"};
    return false;
  }
  return true;
}

}  // namespace

AmplitudeSpace AdmetsModelType::SpaceOf(const SessionConfig& config) {
  const nlohmann::json& a = config.space.at("amplitude");
  return {a.at("min").get<double>(), a.at("max").get<double>(), a.at("step").get<double>()};
}

nlohmann::json AdmetsModelType::Describe() const {
  const AmplitudeSpace d;
  return {
      {"name", kModelTypeName},
      {"description",
       "Deep brain stimulation amplitude tuning: maximize the discrimination area a*DS(a) while "
       "the discrimination score DS stays >= threshold with probability >= 1 - epsilon."},
      {"space",
       {{"amplitude",
         {{"unit", "V"},
          {"min", {{"type", "number"}, {"default", d.min}, {"minimum", 0.0}}},
          {"max", {{"type", "number"}, {"default", d.max}, {"maximum", kMaxAmplitude}}},
          {"step",
           {{"type", "number"},
            {"default", d.step},
            {"exclusiveMinimum", 0.0},
            {"description", "grid spacing; at most " + std::to_string(kMaxGridPoints) +
                                " grid points"}}}}}}},
      {"setting", {{"amplitude", {{"type", "number"}, {"unit", "V"}}}}},
      {"outcome", {{"ds", {{"type", "number"}, {"minimum", -1.0}, {"maximum", 1.0}}}}},
      {"safety",
       {{"threshold", {{"type", "number"}, {"default", 0.0}, {"minimum", -1.0}, {"maximum", 1.0}}},
        {"epsilon",
         {{"type", "number"}, {"default", kDefaultEpsilon}, {"exclusiveMinimum", 0.0},
          {"maximum", 0.5}}},
        {"hard_max", {{"type", "number"}, {"default", "space.amplitude.max"}, {"unit", "V"}}},
        {"max_step",
         {{"type", "number"}, {"default", kDefaultMaxStep}, {"exclusiveMinimum", 0.0},
          {"unit", "V"}}}}},
      {"lambda", {{"type", "number"}, {"default", kDefaultLambda}, {"minimum", 0.0}}},
      {"safe_seed_settings", {{{"amplitude", 0.0}}, {{"amplitude", 0.5}}, {{"amplitude", 1.0}}}},
  };
}

std::optional<SessionConfig> AdmetsModelType::ValidateSessionConfig(const nlohmann::json& space,
                                                                    const nlohmann::json& safety,
                                                                    const nlohmann::json& lambda,
                                                                    FieldError* error) const {
  if (!RequireObjectOrNull(space, "space", error)) return std::nullopt;
  if (!RequireObjectOrNull(safety, "safety", error)) return std::nullopt;
  if (!RejectUnknownMembers(space, {"amplitude"}, "space", error)) return std::nullopt;

  AmplitudeSpace s;
  if (space.is_object() && space.contains("amplitude")) {
    const nlohmann::json& a = space.at("amplitude");
    if (!a.is_object()) {
      *error = {"space.amplitude", "must be an object", FieldError::Kind::kMalformed, "invalid_type"};
      return std::nullopt;
    }
    if (!RejectUnknownMembers(a, {"min", "max", "step"}, "space.amplitude", error) ||
        !ReadOptionalNumber(a, "min", "space.amplitude", 0.0, kMaxAmplitude, &s.min, error) ||
        !ReadOptionalNumber(a, "max", "space.amplitude", 0.0, kMaxAmplitude, &s.max, error) ||
        !ReadOptionalNumber(a, "step", "space.amplitude", 0.0, kMaxAmplitude, &s.step, error)) {
      return std::nullopt;
    }
  }
  if (!(s.max > s.min)) {
    *error = {"space.amplitude.max", "must be greater than space.amplitude.min"};
    return std::nullopt;
  }
  if (!(s.step > 0.0)) {
    *error = {"space.amplitude.step", "must be > 0"};
    return std::nullopt;
  }
  if ((s.max - s.min) / s.step + 1.0 > kMaxGridPoints) {
    *error = {"space.amplitude.step", "gives more than " + std::to_string(kMaxGridPoints) +
                                          " grid points; use a coarser step"};
    return std::nullopt;
  }

  SessionConfig config;
  config.space = {{"amplitude", {{"min", s.min}, {"max", s.max}, {"step", s.step}}}};
  config.safety = {0.0, kDefaultEpsilon, s.max, kDefaultMaxStep};
  if (!RejectUnknownMembers(safety, {"threshold", "epsilon", "hard_max", "max_step"}, "safety",
                            error) ||
      !ReadOptionalNumber(safety, "threshold", "safety", -1.0, 1.0, &config.safety.threshold,
                          error) ||
      !ReadOptionalNumber(safety, "epsilon", "safety", -kInf, kInf, &config.safety.epsilon,
                          error) ||
      !ReadOptionalNumber(safety, "hard_max", "safety", -kInf, kInf, &config.safety.hard_max,
                          error) ||
      !ReadOptionalNumber(safety, "max_step", "safety", -kInf, kInf, &config.safety.max_step,
                          error) ||
      !CheckSafety(config.safety, s, error)) {
    return std::nullopt;
  }
  config.lambda = kDefaultLambda;
  if (!lambda.is_null()) {
    const nlohmann::json holder = {{"lambda", lambda}};
    if (!ReadOptionalNumber(holder, "lambda", "", 0.0, 1e6, &config.lambda, error)) {
      return std::nullopt;
    }
  }
  return config;
}

std::optional<SafetySpec> AdmetsModelType::ValidateSafetyPatch(const SessionConfig& current,
                                                               const nlohmann::json& patch,
                                                               FieldError* error) const {
  if (!patch.is_object()) {
    *error = {"safety", "must be an object", FieldError::Kind::kMalformed, "invalid_type"};
    return std::nullopt;
  }
  SafetySpec s = current.safety;
  if (!RejectUnknownMembers(patch, {"threshold", "epsilon", "hard_max", "max_step"}, "safety",
                            error) ||
      !ReadOptionalNumber(patch, "threshold", "safety", -1.0, 1.0, &s.threshold, error) ||
      !ReadOptionalNumber(patch, "epsilon", "safety", -kInf, kInf, &s.epsilon, error) ||
      !ReadOptionalNumber(patch, "hard_max", "safety", -kInf, kInf, &s.hard_max, error) ||
      !ReadOptionalNumber(patch, "max_step", "safety", -kInf, kInf, &s.max_step, error) ||
      !CheckSafety(s, SpaceOf(current), error)) {
    return std::nullopt;
  }
  return s;
}

bool AdmetsModelType::ValidateSetting(const SessionConfig& config, const nlohmann::json& setting,
                                      FieldError* error) const {
  if (!setting.is_object()) {
    *error = {"setting", "must be an object like {\"amplitude\": 1.5}", FieldError::Kind::kMalformed, "invalid_type"};
    return false;
  }
  if (!RejectUnknownMembers(setting, {"amplitude"}, "setting", error)) return false;
  if (!setting.contains("amplitude")) {
    *error = {"setting.amplitude", "is required", FieldError::Kind::kMalformed, "missing_field"};
    return false;
  }
  const AmplitudeSpace s = SpaceOf(config);
  double a = 0.0;
  return ReadOptionalNumber(setting, "amplitude", "setting", s.min, s.max, &a, error);
}

bool AdmetsModelType::ValidateOutcome(const nlohmann::json& outcome, FieldError* error) const {
  if (!outcome.is_object()) {
    *error = {"outcome", "must be an object like {\"ds\": 0.25}", FieldError::Kind::kMalformed, "invalid_type"};
    return false;
  }
  if (!RejectUnknownMembers(outcome, {"ds"}, "outcome", error)) return false;
  if (!outcome.contains("ds")) {
    *error = {"outcome.ds", "is required", FieldError::Kind::kMalformed, "missing_field"};
    return false;
  }
  double ds = 0.0;
  return ReadOptionalNumber(outcome, "ds", "outcome", -1.0, 1.0, &ds, error);
}

}  // namespace safetune::admets
