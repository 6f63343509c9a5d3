#include "models/admets/admets_model_type.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

#include "models/admets/admets_advisor.h"
#include "models/admets/admets_policies.h"
#include "models/admets/admets_surrogate.h"

namespace safetune::admets {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kMaxAmplitude = 20.0;  // volts; far beyond any stimulator used in the studies
constexpr double kDefaultEpsilon = 0.05;
constexpr double kDefaultMaxStep = 1.0;
constexpr double kDefaultLambda = 1.0;
constexpr int kMaxGridPoints = 2001;
// The SAFE-OPT seed amplitudes (algorithm.md §5), and the default declared-safe settings.
constexpr double kSafeSeedAmplitudes[] = {0.0, 0.5, 1.0};
const std::vector<std::string> kSafetyMembers = {"threshold",    "epsilon",       "hard_max",
                                                 "max_step",     "safe_settings", "safe_below",
                                                 "session_risk", "planned_steps", "confidence"};
constexpr int kDefaultPlannedSteps = 15;  // SAFE-OPT's 15 samples per rat (algorithm.md §4)
constexpr int kMaxPlannedSteps = 100000;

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

std::string Num(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.10g", x);
  return buf;
}

// Amplitudes closer than this to a grid point are that grid point (the engine's tolerance,
// policy::kDeclaredTolerance).
constexpr double kGridTolerance = 1e-9;

// The grid index of `a` in the space, or -1 when a is not a grid point.
long GridIndex(const AmplitudeSpace& space, double a) {
  const long count = static_cast<long>(std::floor((space.max - space.min) / space.step + 0.5)) + 1;
  const long k = std::lround((a - space.min) / space.step);
  if (k < 0 || k >= count) return -1;
  return std::abs(space.min + static_cast<double>(k) * space.step - a) <= kGridTolerance ? k : -1;
}

// The default declared-safe settings: those of the SAFE-OPT seed amplitudes that are grid points
// of the space.
std::vector<double> DefaultSafeSettings(const AmplitudeSpace& space) {
  std::vector<double> out;
  for (double a : kSafeSeedAmplitudes)
    if (a >= space.min && a <= space.max && GridIndex(space, a) >= 0) out.push_back(a);
  return out;
}

// Reads safety.safe_settings and safety.safe_below when present in `object` (create or patch):
// safe_settings is an array of amplitudes, each a grid point of the space (not snapped: a
// declaration names exactly what the clinician declared), stored increasing without duplicates;
// [] declares none. safe_below is an amplitude inside the space, or null for none.
bool ReadDeclaredSafe(const nlohmann::json& object, const AmplitudeSpace& space, SafetySpec* s,
                      FieldError* error) {
  if (!object.is_object()) return true;
  if (object.contains("safe_settings")) {
    const nlohmann::json& list = object.at("safe_settings");
    if (!list.is_array()) {
      *error = {"safety.safe_settings", "must be an array of amplitudes like [0, 0.5, 1]",
                FieldError::Kind::kMalformed, "invalid_type"};
      return false;
    }
    std::vector<double> settings;
    for (std::size_t i = 0; i < list.size(); ++i) {
      const std::string field = "safety.safe_settings[" + std::to_string(i) + "]";
      const nlohmann::json& v = list[i];
      if (!v.is_number()) {
        *error = {field, "must be a number", FieldError::Kind::kMalformed, "invalid_type"};
        return false;
      }
      const double a = v.get<double>();
      if (!std::isfinite(a)) {
        *error = {field, "must be finite"};
        return false;
      }
      if (a < space.min || a > space.max) {
        *error = {field, "must lie inside the amplitude space [" + Num(space.min) + ", " +
                             Num(space.max) + "], got " + Num(a)};
        return false;
      }
      if (GridIndex(space, a) < 0) {
        const double below = space.min + std::floor((a - space.min) / space.step) * space.step;
        *error = {field, "must be a grid point of space.amplitude (min + k * step); " + Num(a) +
                             " is not one, the nearest are " + Num(below) + " and " +
                             Num(below + space.step)};
        return false;
      }
      settings.push_back(a);
    }
    std::sort(settings.begin(), settings.end());
    settings.erase(
        std::unique(settings.begin(), settings.end(),
                    [](double x, double y) { return std::abs(x - y) <= kGridTolerance; }),
        settings.end());
    s->safe_settings = std::move(settings);
  }
  if (object.contains("safe_below")) {
    if (object.at("safe_below").is_null()) {
      s->safe_below.reset();
    } else {
      double below = 0.0;
      if (!ReadOptionalNumber(object, "safe_below", "safety", space.min, space.max, &below, error))
        return false;
      s->safe_below = below;
    }
  }
  return true;
}

// Reads safety.session_risk (δ in (0, 0.5], or null: no budget) and safety.planned_steps (an
// integer >= 1) when present.
bool ReadRiskBudget(const nlohmann::json& object, SafetySpec* s, FieldError* error) {
  if (!object.is_object()) return true;
  if (object.contains("session_risk")) {
    if (object.at("session_risk").is_null()) {
      s->session_risk.reset();
    } else {
      double delta = 0.0;
      if (!ReadOptionalNumber(object, "session_risk", "safety", -kInf, kInf, &delta, error))
        return false;
      if (!(delta > 0.0 && delta <= 0.5)) {
        *error = {"safety.session_risk", "must be in (0, 0.5] (or null: no risk budget)"};
        return false;
      }
      s->session_risk = delta;
    }
  }
  if (object.contains("planned_steps")) {
    const nlohmann::json& v = object.at("planned_steps");
    if (!v.is_number_integer()) {
      *error = {"safety.planned_steps", "must be an integer", FieldError::Kind::kMalformed,
                "invalid_type"};
      return false;
    }
    const long long m = v.get<long long>();
    if (m < 1 || m > kMaxPlannedSteps) {
      *error = {"safety.planned_steps", "must be in [1, " + std::to_string(kMaxPlannedSteps) + "]"};
      return false;
    }
    s->planned_steps = static_cast<int>(m);
  }
  return true;
}

// Reads safety.confidence when present (create or patch): an object replaces the session's whole
// rule (admets::ReadConfidence; stored normalized), null clears it (the model type's default).
bool ReadConfidenceMember(const nlohmann::json& object, SafetySpec* s, FieldError* error) {
  if (!object.is_object() || !object.contains("confidence")) return true;
  const nlohmann::json& c = object.at("confidence");
  if (c.is_null()) {
    s->confidence = nullptr;
    return true;
  }
  const std::optional<policy::ConfidenceOptions> rule = ReadConfidence(c, error);
  if (!rule) return false;
  s->confidence = ConfidenceJson(*rule);
  return true;
}

}  // namespace

nlohmann::json SafetySpec::ToJson() const {
  nlohmann::json j = {
      {"threshold", threshold},
      {"epsilon", epsilon},
      {"hard_max", hard_max},
      {"max_step", max_step},
      {"safe_settings", safe_settings},
      {"safe_below", safe_below ? nlohmann::json(*safe_below) : nlohmann::json(nullptr)},
      {"session_risk", session_risk ? nlohmann::json(*session_risk) : nlohmann::json(nullptr)},
      {"planned_steps", planned_steps}};
  if (!confidence.is_null()) j["confidence"] = confidence;
  return j;
}

SafetySpec SafetySpec::FromStored(const nlohmann::json& j) {
  SafetySpec s;
  s.threshold = j.at("threshold").get<double>();
  s.epsilon = j.at("epsilon").get<double>();
  s.hard_max = j.at("hard_max").get<double>();
  s.max_step = j.at("max_step").get<double>();
  if (j.contains("safe_settings"))
    s.safe_settings = j.at("safe_settings").get<std::vector<double>>();
  if (j.contains("safe_below") && !j.at("safe_below").is_null())
    s.safe_below = j.at("safe_below").get<double>();
  if (j.contains("session_risk") && !j.at("session_risk").is_null())
    s.session_risk = j.at("session_risk").get<double>();
  if (j.contains("planned_steps")) s.planned_steps = j.at("planned_steps").get<int>();
  if (j.contains("confidence")) s.confidence = j.at("confidence");
  return s;
}

AdmetsConfig::operator SessionConfig() const { return {space, safety.ToJson(), lambda}; }

AdmetsConfig AdmetsConfig::Of(const SessionConfig& config) {
  return {config.space, SafetySpec::FromStored(config.safety), config.lambda};
}

SafetySpec AdmetsModelType::SafetyOf(const SessionConfig& config) {
  return SafetySpec::FromStored(config.safety);
}

std::optional<SessionConfig> AdmetsModelType::ValidateConfig(const nlohmann::json& space,
                                                             const nlohmann::json& safety,
                                                             const nlohmann::json& lambda,
                                                             FieldError* error) const {
  std::optional<AdmetsConfig> c = ValidateSessionConfig(space, safety, lambda, error);
  if (!c) return std::nullopt;
  return SessionConfig(*c);
}

std::optional<nlohmann::json> AdmetsModelType::MergeSafetyPatch(const SessionConfig& current,
                                                                const nlohmann::json& patch,
                                                                FieldError* error) const {
  std::optional<SafetySpec> s = ValidateSafetyPatch(current, patch, error);
  if (!s) return std::nullopt;
  return s->ToJson();
}

SessionConfig AdmetsModelType::ParseStoredConfig(const std::string& space_json,
                                                 const std::string& safety_json,
                                                 double lambda) const {
  return {nlohmann::json::parse(space_json),
          SafetySpec::FromStored(nlohmann::json::parse(safety_json)).ToJson(), lambda};
}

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
            {"description",
             "grid spacing; at most " + std::to_string(kMaxGridPoints) + " grid points"}}}}}}},
      {"setting", {{"amplitude", {{"type", "number"}, {"unit", "V"}}}}},
      {"outcome", {{"ds", {{"type", "number"}, {"minimum", -1.0}, {"maximum", 1.0}}}}},
      {"safety",
       {{"threshold", {{"type", "number"}, {"default", 0.0}, {"minimum", -1.0}, {"maximum", 1.0}}},
        {"epsilon",
         {{"type", "number"},
          {"default", kDefaultEpsilon},
          {"exclusiveMinimum", 0.0},
          {"maximum", 0.5}}},
        {"hard_max", {{"type", "number"}, {"default", "space.amplitude.max"}, {"unit", "V"}}},
        {"max_step",
         {{"type", "number"},
          {"default", kDefaultMaxStep},
          {"exclusiveMinimum", 0.0},
          {"unit", "V"}}},
        {"safe_settings",
         {{"type", "array"},
          {"items", {{"type", "number"}, {"unit", "V"}}},
          {"default",
           std::vector<double>(std::begin(kSafeSeedAmplitudes), std::end(kSafeSeedAmplitudes))},
          {"description",
           "declared-safe amplitudes (grid points of the space; the default keeps those of "
           "0, 0.5, 1 V that are grid points): always allowed within hard_max and max_step, "
           "without the chance constraint"}}},
        {"safe_below",
         {{"type", {"number", "null"}},
          {"default", nullptr},
          {"unit", "V"},
          {"description", "every amplitude up to this one is declared safe too; null: none"}}},
        {"session_risk",
         {{"type", {"number", "null"}},
          {"default", nullptr},
          {"exclusiveMinimum", 0.0},
          {"maximum", 0.5},
          {"description",
           "per-session risk budget: total probability of an unsafe certified suggestion over "
           "planned_steps suggestions; each certified one spends "
           "min(epsilon, left / (planned_steps - made)), a declared-safe one nothing; null: no "
           "budget (epsilon per decision)"}}},
        {"planned_steps", {{"type", "integer"}, {"default", kDefaultPlannedSteps}, {"minimum", 1}}},
        {"confidence",
         {{"type", {"object", "null"}},
          {"default", ConfidenceJson(AdmetsConfidence())},
          {"rule", {{"type", "string"}, {"enum", {"gaussian", "student_t", "growing_beta"}}}},
          {"scale",
           {{"type", {"number", "null"}},
            {"exclusiveMinimum", 0.0},
            {"maximum", kMaxConfidenceScale},
            {"description", "growing_beta only: the beta scale"}}},
          {"monotone", {{"type", "boolean"}}},
          {"description",
           "how epsilon becomes the chance constraint's multiplier z for a history of n "
           "observations: gaussian z = Phi^-1(1 - epsilon); student_t the t quantile with n "
           "degrees of freedom; growing_beta z = max(Phi^-1(1 - epsilon), sqrt(scale * 2 "
           "log(n^2 pi^2 / (6 epsilon)))); monotone keeps every point certified on a prefix of "
           "the history. An object replaces the whole rule (members left out take the "
           "default's values); absent or null: the default"}}}}},
      {"lambda", {{"type", "number"}, {"default", kDefaultLambda}, {"minimum", 0.0}}},
      {"safe_seed_settings", {{{"amplitude", 0.0}}, {{"amplitude", 0.5}}, {{"amplitude", 1.0}}}},
  };
}

std::optional<AdmetsConfig> AdmetsModelType::ValidateSessionConfig(const nlohmann::json& space,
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
      *error = {"space.amplitude", "must be an object", FieldError::Kind::kMalformed,
                "invalid_type"};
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

  AdmetsConfig config;
  config.space = {{"amplitude", {{"min", s.min}, {"max", s.max}, {"step", s.step}}}};
  config.safety.threshold = 0.0;
  config.safety.epsilon = kDefaultEpsilon;
  config.safety.hard_max = s.max;
  config.safety.max_step = kDefaultMaxStep;
  config.safety.safe_settings = DefaultSafeSettings(s);
  config.safety.planned_steps = kDefaultPlannedSteps;
  if (!RejectUnknownMembers(safety, kSafetyMembers, "safety", error) ||
      !ReadOptionalNumber(safety, "threshold", "safety", -1.0, 1.0, &config.safety.threshold,
                          error) ||
      !ReadOptionalNumber(safety, "epsilon", "safety", -kInf, kInf, &config.safety.epsilon,
                          error) ||
      !ReadOptionalNumber(safety, "hard_max", "safety", -kInf, kInf, &config.safety.hard_max,
                          error) ||
      !ReadOptionalNumber(safety, "max_step", "safety", -kInf, kInf, &config.safety.max_step,
                          error) ||
      !ReadDeclaredSafe(safety, s, &config.safety, error) ||
      !ReadRiskBudget(safety, &config.safety, error) ||
      !ReadConfidenceMember(safety, &config.safety, error) ||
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
  SafetySpec s = SafetyOf(current);
  if (!RejectUnknownMembers(patch, kSafetyMembers, "safety", error) ||
      !ReadOptionalNumber(patch, "threshold", "safety", -1.0, 1.0, &s.threshold, error) ||
      !ReadOptionalNumber(patch, "epsilon", "safety", -kInf, kInf, &s.epsilon, error) ||
      !ReadOptionalNumber(patch, "hard_max", "safety", -kInf, kInf, &s.hard_max, error) ||
      !ReadOptionalNumber(patch, "max_step", "safety", -kInf, kInf, &s.max_step, error) ||
      !ReadDeclaredSafe(patch, SpaceOf(current), &s, error) || !ReadRiskBudget(patch, &s, error) ||
      !ReadConfidenceMember(patch, &s, error) || !CheckSafety(s, SpaceOf(current), error)) {
    return std::nullopt;
  }
  return s;
}

bool AdmetsModelType::ValidateSetting(const SessionConfig& config, const nlohmann::json& setting,
                                      FieldError* error) const {
  if (!setting.is_object()) {
    *error = {"setting", "must be an object like {\"amplitude\": 1.5}",
              FieldError::Kind::kMalformed, "invalid_type"};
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
    *error = {"outcome", "must be an object like {\"ds\": 0.25}", FieldError::Kind::kMalformed,
              "invalid_type"};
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

std::vector<std::string> AdmetsModelType::PolicyNames() const {
  std::vector<std::string> names;
  for (std::string_view n : AdmetsPolicyNames()) names.emplace_back(n);
  return names;
}

std::string AdmetsModelType::DefaultPolicy() const { return std::string(kDefaultAdmetsPolicy); }

ModelType::AdvisorLoad AdmetsModelType::LoadAdvisor(
    const std::filesystem::path& artifacts_dir) const {
  AdvisorLoad load;
  std::string why;
  std::optional<AdmetsArtifacts> artifacts = LoadAdmetsArtifacts(artifacts_dir, &why);
  if (!artifacts) {
    load.warning = true;
    load.log_message = "ADMETS models not loaded: suggestions need them";
    load.log_fields = {{"models", artifacts_dir.parent_path().string()}, {"error", why}};
  } else if (artifacts->acquisition == nullptr) {
    load.warning = true;
    load.log_message = "no acquisition artifact: policy 'meta' is unavailable";
    load.log_fields = {{"models", artifacts_dir.string()}};
  } else {
    load.log_message = "models loaded";
    load.log_fields = {{"models", artifacts_dir.string()},
                       {"acquisition_sha256", artifacts->acquisition_sha256}};
  }
  load.advisor = std::make_unique<AdmetsAdvisor>(std::move(artifacts), why);
  return load;
}

}  // namespace safetune::admets
