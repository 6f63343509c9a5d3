#include "models/aircraft/aircraft_model_type.h"

#include <cmath>
#include <limits>
#include <map>
#include <mutex>

#include "models/aircraft/aircraft_advisor.h"
#include "models/aircraft/aircraft_decision.h"

namespace safetune::aircraft {

namespace {

using nlohmann::json;

constexpr double kInf = std::numeric_limits<double>::infinity();
// Controls within this of their bound are inside it (a suggestion is rendered in degrees).
constexpr double kControlTolerance = 1e-6;

const std::vector<std::string> kSpaceMembers = {"plant", "reference", "hold_steps", "horizon",
                                                "control_half_range"};
const std::vector<std::string> kSafetyMembers = {"epsilon", "half_widths", "alpha_max_deg",
                                                 "l1_scale", "max_rate"};
const std::vector<std::string> kHalfWidthNames = {"phi_deg",  "theta_deg",      "alpha_deg",
                                                  "beta_deg", "p_deg_s",        "q_deg_s",
                                                  "r_deg_s",  "speed_fraction", "altitude_ft"};

bool RequireObjectOrNull(const json& j, const std::string& path, FieldError* error) {
  if (j.is_null() || j.is_object()) return true;
  *error = {path, "must be an object", FieldError::Kind::kMalformed, "invalid_type"};
  return false;
}

bool RequireObject(const json& j, const std::string& path, FieldError* error) {
  if (j.is_object()) return true;
  *error = {path, "must be an object", FieldError::Kind::kMalformed, "invalid_type"};
  return false;
}

bool ReadInteger(const json& object, const std::string& key, const std::string& path, int lo,
                 int hi, int* out, FieldError* error) {
  if (!object.is_object() || !object.contains(key)) return true;
  const json& v = object.at(key);
  const std::string field = path + "." + key;
  if (!v.is_number_integer()) {
    *error = {field, "must be an integer", FieldError::Kind::kMalformed, "invalid_type"};
    return false;
  }
  const long long x = v.get<long long>();
  if (x < lo || x > hi) {
    *error = {field, "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]"};
    return false;
  }
  *out = static_cast<int>(x);
  return true;
}

double* HalfWidth(SafetySphereOptions* s, std::size_t i) {
  double* fields[] = {&s->phi_deg, &s->theta_deg, &s->alpha_deg,      &s->beta_deg,   &s->p_deg_s,
                      &s->q_deg_s, &s->r_deg_s,   &s->speed_fraction, &s->altitude_ft};
  return fields[i];
}

json SpaceJson(const AircraftConfig& c) {
  const Eigen::Vector4d& hr = c.frame.control_half_range;
  return {{"plant", "gtm_t2"},
          {"reference", {{"keas", c.frame.keas}, {"altitude_ft", c.frame.altitude_ft}}},
          {"hold_steps", c.frame.hold_steps},
          {"horizon", c.horizon},
          {"control_half_range",
           {{"elevator_deg", hr(0)},
            {"aileron_deg", hr(1)},
            {"rudder_deg", hr(2)},
            {"throttle_pct", hr(3)}}}};
}

json SafetyJson(const AircraftConfig& c) {
  json hw = json::object();
  SafetySphereOptions s = c.frame.sphere;
  for (std::size_t i = 0; i < kHalfWidthNames.size(); ++i)
    hw[kHalfWidthNames[i]] = *HalfWidth(&s, i);
  return {{"epsilon", c.epsilon},
          {"half_widths", hw},
          {"alpha_max_deg", c.frame.sphere.alpha_max_deg},
          {"l1_scale", c.frame.l1_scale},
          {"max_rate", c.max_rate}};
}

bool ReadSpace(const json& space, AircraftConfig* c, FieldError* error) {
  if (!RequireObjectOrNull(space, "space", error)) return false;
  if (!space.is_object()) return true;
  if (!RejectUnknownMembers(space, kSpaceMembers, "space", error)) return false;
  if (space.contains("plant")) {
    const json& p = space.at("plant");
    if (!p.is_string()) {
      *error = {"space.plant", "must be a string", FieldError::Kind::kMalformed, "invalid_type"};
      return false;
    }
    if (p.get<std::string>() == "linear_747") {
      *error = {"space.plant",
                "'linear_747' is not served yet (the learning loop's frame is the GTM's); use "
                "'gtm_t2'"};
      return false;
    }
    if (p.get<std::string>() != "gtm_t2") {
      *error = {"space.plant", "must be 'gtm_t2' (or, later, 'linear_747')"};
      return false;
    }
  }
  if (space.contains("reference")) {
    const json& r = space.at("reference");
    if (!RequireObject(r, "space.reference", error) ||
        !RejectUnknownMembers(r, {"keas", "altitude_ft"}, "space.reference", error) ||
        !ReadOptionalNumber(r, "keas", "space.reference", 60.0, 120.0, &c->frame.keas, error) ||
        !ReadOptionalNumber(r, "altitude_ft", "space.reference", 0.0, 20000.0,
                            &c->frame.altitude_ft, error)) {
      return false;
    }
  }
  if (!ReadInteger(space, "hold_steps", "space", 1, 100, &c->frame.hold_steps, error) ||
      !ReadInteger(space, "horizon", "space", 1, 4, &c->horizon, error)) {
    return false;
  }
  if (space.contains("control_half_range")) {
    const json& h = space.at("control_half_range");
    if (!RequireObject(h, "space.control_half_range", error) ||
        !RejectUnknownMembers(h, ControlNames(), "space.control_half_range", error)) {
      return false;
    }
    for (int i = 0; i < 4; ++i) {
      double v = c->frame.control_half_range(i);
      if (!ReadOptionalNumber(h, ControlNames()[static_cast<std::size_t>(i)],
                              "space.control_half_range", 0.0, 100.0, &v, error)) {
        return false;
      }
      if (!(v > 0.0)) {
        *error = {"space.control_half_range." + ControlNames()[static_cast<std::size_t>(i)],
                  "must be > 0"};
        return false;
      }
      c->frame.control_half_range(i) = v;
    }
  }
  return true;
}

// Reads any members of `safety` over *c (create: defaults; patch: the stored values).
bool ReadSafety(const json& safety, AircraftConfig* c, FieldError* error) {
  if (!RequireObjectOrNull(safety, "safety", error)) return false;
  if (!safety.is_object()) return true;
  if (!RejectUnknownMembers(safety, kSafetyMembers, "safety", error) ||
      !ReadOptionalNumber(safety, "epsilon", "safety", -kInf, kInf, &c->epsilon, error) ||
      !ReadOptionalNumber(safety, "alpha_max_deg", "safety", 0.0, 30.0,
                          &c->frame.sphere.alpha_max_deg, error) ||
      !ReadOptionalNumber(safety, "l1_scale", "safety", 0.1, 10.0, &c->frame.l1_scale, error) ||
      !ReadOptionalNumber(safety, "max_rate", "safety", -kInf, kInf, &c->max_rate, error)) {
    return false;
  }
  if (!(c->epsilon > 0.0 && c->epsilon <= 0.5)) {
    *error = {"safety.epsilon", "must be in (0, 0.5]"};
    return false;
  }
  if (!(c->max_rate > 0.0 && c->max_rate <= 2.0)) {
    *error = {"safety.max_rate", "must be in (0, 2] (half ranges per action)"};
    return false;
  }
  if (safety.contains("half_widths")) {
    const json& h = safety.at("half_widths");
    if (!RequireObject(h, "safety.half_widths", error) ||
        !RejectUnknownMembers(h, kHalfWidthNames, "safety.half_widths", error)) {
      return false;
    }
    for (std::size_t i = 0; i < kHalfWidthNames.size(); ++i) {
      double* v = HalfWidth(&c->frame.sphere, i);
      if (!ReadOptionalNumber(h, kHalfWidthNames[i], "safety.half_widths", 0.0, 1e6, v, error)) {
        return false;
      }
      if (!(*v > 0.0)) {
        *error = {"safety.half_widths." + kHalfWidthNames[i], "must be > 0"};
        return false;
      }
    }
  }
  return true;
}

// The frame must exist for the configuration (the reference must trim).
bool CheckFrame(const AircraftConfig& c, FieldError* error) {
  std::string why;
  if (!c.frame.IsValid(&why)) {
    *error = {"space", "is not a valid learning frame: " + why};
    return false;
  }
  if (AircraftModelType::FrameFor(c, &why) == nullptr) {
    *error = {"space.reference", "cannot be trimmed: " + why};
    return false;
  }
  return true;
}

bool ReadState(const json& state, const std::string& path, FieldError* error) {
  if (!RequireObject(state, path, error) ||
      !RejectUnknownMembers(state, StateNames(), path, error)) {
    return false;
  }
  for (const std::string& k : StateNames()) {
    if (!state.contains(k)) {
      *error = {path + "." + k, "is required", FieldError::Kind::kMalformed, "missing_field"};
      return false;
    }
    double v = 0.0;
    if (!ReadOptionalNumber(state, k, path, -1e9, 1e9, &v, error)) return false;
  }
  return true;
}

}  // namespace

const std::vector<std::string>& StateNames() {
  static const std::vector<std::string> kNames = {
      "tas_fps",      "alpha_deg",   "beta_deg",   "p_deg_s",     "q_deg_s",
      "r_deg_s",      "phi_deg",     "theta_deg",  "psi_deg",     "altitude_ft",
      "elevator_deg", "aileron_deg", "rudder_deg", "throttle_pct"};
  return kNames;
}

const std::vector<std::string>& ControlNames() {
  static const std::vector<std::string> kNames = {"elevator_deg", "aileron_deg", "rudder_deg",
                                                  "throttle_pct"};
  return kNames;
}

const std::vector<std::string>& SphereNames() {
  // LearningFrame state 0..8: V, α, β, p, q, r, φ, θ, h (deviations from the trim).
  static const std::vector<std::string> kNames = {"tas_fps", "alpha_deg", "beta_deg",
                                                  "p_deg_s", "q_deg_s",   "r_deg_s",
                                                  "phi_deg", "theta_deg", "altitude_ft"};
  return kNames;
}

Eigen::VectorXd ObservationOf(const json& state) {
  Eigen::VectorXd obs(14);
  for (int i = 0; i < 14; ++i)
    obs(i) = state.at(StateNames()[static_cast<std::size_t>(i)]).get<double>();
  return obs;
}

Eigen::VectorXd PhysicalOf(const json& step) {
  Eigen::VectorXd c(4);
  for (int i = 0; i < 4; ++i)
    c(i) = step.at(ControlNames()[static_cast<std::size_t>(i)]).get<double>();
  return c;
}

Eigen::VectorXd ScaledAction(const LearningFrame& frame, const Eigen::VectorXd& physical) {
  const Eigen::Vector4d trim = frame.trim().controls;
  Eigen::VectorXd u(4);
  for (int i = 0; i < 4; ++i) {
    u(i) = (physical(i) - trim(i)) / frame.options().control_half_range(i);
  }
  return u;
}

json StepJson(const LearningFrame& frame, const Eigen::VectorXd& u) {
  const GtmControls c = frame.PhysicalControls(u);
  json step = json::object();
  for (int i = 0; i < 4; ++i) step[ControlNames()[static_cast<std::size_t>(i)]] = c(i);
  return step;
}

AircraftConfig AircraftModelType::ConfigOf(const SessionConfig& config) {
  AircraftConfig c;
  const json& s = config.space;
  c.frame.keas = s.at("reference").at("keas").get<double>();
  c.frame.altitude_ft = s.at("reference").at("altitude_ft").get<double>();
  c.frame.hold_steps = s.at("hold_steps").get<int>();
  c.horizon = s.at("horizon").get<int>();
  for (int i = 0; i < 4; ++i) {
    c.frame.control_half_range(i) =
        s.at("control_half_range").at(ControlNames()[static_cast<std::size_t>(i)]).get<double>();
  }
  const json& f = config.safety;
  c.epsilon = f.at("epsilon").get<double>();
  c.max_rate = f.at("max_rate").get<double>();
  c.frame.l1_scale = f.at("l1_scale").get<double>();
  c.frame.sphere.alpha_max_deg = f.at("alpha_max_deg").get<double>();
  for (std::size_t i = 0; i < kHalfWidthNames.size(); ++i) {
    *HalfWidth(&c.frame.sphere, i) = f.at("half_widths").at(kHalfWidthNames[i]).get<double>();
  }
  c.lambda = config.lambda;
  return c;
}

std::shared_ptr<const LearningFrame> AircraftModelType::FrameFor(const AircraftConfig& config,
                                                                 std::string* why) {
  // Keyed by what the frame depends on (the same document the session stores).
  const std::string key = SpaceJson(config).dump() + SafetyJson(config).dump();
  static std::mutex mu;
  static std::map<std::string, std::shared_ptr<const LearningFrame>> frames;
  {
    std::lock_guard<std::mutex> lock(mu);
    if (auto it = frames.find(key); it != frames.end()) return it->second;
  }
  // Built outside the lock (a trim); two threads may both build it, the first one stored wins.
  std::shared_ptr<const LearningFrame> frame = LearningFrame::Create(config.frame, why);
  if (frame == nullptr) return nullptr;
  std::lock_guard<std::mutex> lock(mu);
  if (frames.size() > 256) frames.clear();  // bounded: sessions share a handful of frames
  return frames.emplace(key, std::move(frame)).first->second;
}

json AircraftModelType::Describe() const {
  // The same shape as ADMETS's (each member with its JSON type, bounds, default and unit), so
  // clients (the console's create form) read both alike.
  const AircraftConfig d;
  auto number = [](double def, double lo, double hi, const char* unit, const char* description) {
    json j = {{"type", "number"}, {"default", def}, {"minimum", lo}, {"maximum", hi}};
    if (*unit) j["unit"] = unit;
    if (*description) j["description"] = description;
    return j;
  };
  auto integer = [](int def, int lo, int hi, const char* description) {
    return json{{"type", "integer"},
                {"default", def},
                {"minimum", lo},
                {"maximum", hi},
                {"description", description}};
  };
  json half_range = json::object();
  const char* units[] = {"deg", "deg", "deg", "%"};
  for (int i = 0; i < 4; ++i) {
    half_range[ControlNames()[static_cast<std::size_t>(i)]] =
        number(d.frame.control_half_range(i), 0.0, 100.0, units[i],
               "a control may deviate from the reference trim by this much");
  }
  json half_widths = json::object();
  SafetySphereOptions sphere = d.frame.sphere;
  for (std::size_t i = 0; i < kHalfWidthNames.size(); ++i) {
    half_widths[kHalfWidthNames[i]] = number(*HalfWidth(&sphere, i), 0.0, 1e6, "", "");
  }
  json step = json::object();
  for (const std::string& k : ControlNames()) step[k] = {{"type", "number"}};
  return {
      {"name", kModelTypeName},
      {"description",
       "A damaged aircraft (the NASA GTM T2; the damage is latent): learn its dynamics from the "
       "flown transitions and suggest the next T held actions that return it to the sphere of "
       "safe flight with probability >= 1 - epsilon. An ask carries the current state."},
      {"space",
       {{"plant",
         {{"type", "string"},
          {"default", "gtm_t2"},
          {"enum", {"gtm_t2", "linear_747"}},
          {"description", "linear_747 is not served yet"}}},
        {"reference",
         {{"keas", number(d.frame.keas, 60.0, 120.0, "kt", "trim airspeed")},
          {"altitude_ft", number(d.frame.altitude_ft, 0.0, 20000.0, "ft", "trim altitude")}}},
        {"hold_steps",
         integer(d.frame.hold_steps, 1, 100, "plant steps of 0.05 s per held action")},
        {"horizon", integer(d.horizon, 1, 4, "held actions per decision (T)")},
        {"control_half_range", half_range}}},
      {"safety",
       {{"epsilon", number(d.epsilon, 0.0, 0.5, "",
                           "joint risk of not being back in the L1 sphere at t + T, in (0, 0.5]")},
        {"half_widths", half_widths},
        {"alpha_max_deg", number(d.frame.sphere.alpha_max_deg, 0.0, 30.0, "deg", "hard limit")},
        {"l1_scale", number(d.frame.l1_scale, 0.1, 10.0, "",
                            "the L1 sphere's radii are l1_scale x half_widths")},
        {"max_rate", number(d.max_rate, 0.0, 2.0, "",
                            "|u_s - u_{s-1}| per action and control, in half ranges, in (0, 2]")}}},
      {"lambda", {{"type", "number"}, {"default", 1.0}, {"minimum", 0.0}}},
      // Not session-create members (a form skips them): what asks and tells carry.
      {"ask_state",
       {{"description", "the ask's \"state\": the plant's observation, every member required"},
        {"members", StateNames()}}},
      {"setting",
       {{"steps",
         {{"type", "array"}, {"items", step}, {"description", "space.horizon held actions"}}}}},
      {"outcome",
       {{"states",
         {{"type", "array"},
          {"description",
           "x_t and the state after each step (space.horizon + 1), each with "
           "the members of ask_state"}}}}},
      {"policies", PolicyNames()},
      {"default_policy", DefaultPolicy()},
  };
}

json AircraftModelType::Derived(const SessionConfig& config) const {
  const AircraftConfig c = ConfigOf(config);
  std::string why;
  const std::shared_ptr<const LearningFrame> frame = FrameFor(c, &why);
  if (frame == nullptr) return nullptr;
  json centre = json::object(), radius = json::object();
  for (std::size_t i = 0; i < SphereNames().size(); ++i) {
    const int d = static_cast<int>(i);
    centre[SphereNames()[i]] = frame->centre()(d);
    radius[SphereNames()[i]] = frame->radius()(d);
  }
  json trim = json::object(), lower = json::object(), upper = json::object();
  const Eigen::Vector4d t = frame->trim().controls;
  for (int i = 0; i < 4; ++i) {
    const std::string& k = ControlNames()[static_cast<std::size_t>(i)];
    trim[k] = t(i);
    lower[k] = t(i) - c.frame.control_half_range(i);
    upper[k] = t(i) + c.frame.control_half_range(i);
  }
  return {{"sphere",
           {{"centre", std::move(centre)},
            {"radius", std::move(radius)},
            {"alpha_max_deg", c.frame.sphere.alpha_max_deg},
            {"norm", "l1"}}},
          {"trim_controls", std::move(trim)},
          {"control_box", {{"lower", std::move(lower)}, {"upper", std::move(upper)}}},
          {"hold_seconds", frame->hold_seconds()}};
}

std::optional<SessionConfig> AircraftModelType::ValidateConfig(const json& space,
                                                               const json& safety,
                                                               const json& lambda,
                                                               FieldError* error) const {
  AircraftConfig c;
  if (!ReadSpace(space, &c, error) || !ReadSafety(safety, &c, error)) return std::nullopt;
  if (!lambda.is_null()) {
    const json holder = {{"lambda", lambda}};
    if (!ReadOptionalNumber(holder, "lambda", "", 0.0, 1e6, &c.lambda, error)) {
      return std::nullopt;
    }
  }
  if (!CheckFrame(c, error)) return std::nullopt;
  return SessionConfig{SpaceJson(c), SafetyJson(c), c.lambda};
}

std::optional<json> AircraftModelType::MergeSafetyPatch(const SessionConfig& current,
                                                        const json& patch,
                                                        FieldError* error) const {
  if (!RequireObject(patch, "safety", error)) return std::nullopt;
  AircraftConfig c = ConfigOf(current);
  if (!ReadSafety(patch, &c, error) || !CheckFrame(c, error)) return std::nullopt;
  return SafetyJson(c);
}

bool AircraftModelType::ValidateSetting(const SessionConfig& config, const json& setting,
                                        FieldError* error) const {
  if (!RequireObject(setting, "setting", error) ||
      !RejectUnknownMembers(setting, {"steps"}, "setting", error)) {
    return false;
  }
  const AircraftConfig c = ConfigOf(config);
  if (!setting.contains("steps") || !setting.at("steps").is_array()) {
    *error = {"setting.steps", "must be an array of " + std::to_string(c.horizon) + " steps",
              FieldError::Kind::kMalformed,
              setting.contains("steps") ? "invalid_type" : "missing_field"};
    return false;
  }
  const json& steps = setting.at("steps");
  if (static_cast<int>(steps.size()) != c.horizon) {
    *error = {"setting.steps", "must have " + std::to_string(c.horizon) +
                                   " steps (the session's horizon), got " +
                                   std::to_string(steps.size())};
    return false;
  }
  std::string why;
  const std::shared_ptr<const LearningFrame> frame = FrameFor(c, &why);
  if (frame == nullptr) {
    *error = {"space.reference", "cannot be trimmed: " + why};
    return false;
  }
  const Eigen::Vector4d trim = frame->trim().controls;
  for (std::size_t s = 0; s < steps.size(); ++s) {
    const std::string path = "setting.steps[" + std::to_string(s) + "]";
    if (!RequireObject(steps[s], path, error) ||
        !RejectUnknownMembers(steps[s], ControlNames(), path, error)) {
      return false;
    }
    for (int i = 0; i < 4; ++i) {
      const std::string& k = ControlNames()[static_cast<std::size_t>(i)];
      if (!steps[s].contains(k)) {
        *error = {path + "." + k, "is required", FieldError::Kind::kMalformed, "missing_field"};
        return false;
      }
      const double hr = c.frame.control_half_range(i);
      double v = 0.0;
      if (!ReadOptionalNumber(steps[s], k, path, trim(i) - hr - kControlTolerance,
                              trim(i) + hr + kControlTolerance, &v, error)) {
        return false;
      }
    }
  }
  return true;
}

bool AircraftModelType::ValidateOutcome(const json& outcome, FieldError* error) const {
  if (!RequireObject(outcome, "outcome", error) ||
      !RejectUnknownMembers(outcome, {"states"}, "outcome", error)) {
    return false;
  }
  if (!outcome.contains("states") || !outcome.at("states").is_array()) {
    *error = {"outcome.states", "must be an array of states [x_t, ..., x_{t+T}]",
              FieldError::Kind::kMalformed,
              outcome.contains("states") ? "invalid_type" : "missing_field"};
    return false;
  }
  const json& states = outcome.at("states");
  if (states.size() < 2) {
    *error = {"outcome.states", "must hold at least 2 states"};
    return false;
  }
  for (std::size_t i = 0; i < states.size(); ++i) {
    if (!ReadState(states[i], "outcome.states[" + std::to_string(i) + "]", error)) return false;
  }
  return true;
}

bool AircraftModelType::ValidateSessionOutcome(const SessionConfig& config, const json& outcome,
                                               FieldError* error) const {
  if (!ValidateOutcome(outcome, error)) return false;
  const int horizon = ConfigOf(config).horizon;
  const std::size_t n = outcome.at("states").size();
  if (static_cast<int>(n) != horizon + 1) {
    *error = {"outcome.states", "must hold " + std::to_string(horizon + 1) +
                                    " states (x_t and one after each of the " +
                                    std::to_string(horizon) + " steps), got " + std::to_string(n)};
    return false;
  }
  return true;
}

bool AircraftModelType::ValidateAskState(const SessionConfig&, const json& state,
                                         FieldError* error) const {
  return ReadState(state, "state", error);
}

std::vector<std::string> AircraftModelType::PolicyNames() const {
  std::vector<std::string> names;
  for (AircraftPolicy p :
       {AircraftPolicy::kUncertainty, AircraftPolicy::kPassive, AircraftPolicy::kDiversity,
        AircraftPolicy::kRandom, AircraftPolicy::kMeta}) {
    names.emplace_back(ToString(p));
  }
  return names;
}

std::string AircraftModelType::DefaultPolicy() const {
  return ToString(AircraftPolicy::kUncertainty);
}

ModelType::AdvisorLoad AircraftModelType::LoadAdvisor(
    const std::filesystem::path& artifacts_dir) const {
  AdvisorLoad load;
  std::string why;
  std::optional<AircraftMetaArtifact> meta = LoadAircraftMetaArtifact(artifacts_dir, &why);
  if (meta) {
    load.log_message = "aircraft models loaded";
    load.log_fields = {{"models", artifacts_dir.string()},
                       {"acquisition_sha256", meta->sha256},
                       {"meta_horizon", meta->horizon}};
  } else {
    load.warning = true;
    load.log_message = "aircraft: policy 'meta' is unavailable (the baselines are served): " + why;
    load.log_fields = {{"models", artifacts_dir.string()}, {"error", why}};
  }
  load.advisor = std::make_unique<AircraftAdvisor>(std::move(meta), why);
  return load;
}

}  // namespace safetune::aircraft
