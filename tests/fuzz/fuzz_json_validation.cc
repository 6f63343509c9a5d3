// fuzz_json_validation: the JSON validation of every model type, on bodies as the API decodes
// them (server/api/json_input.cc ParseBody: the same parser, depth limit and finiteness check).
//
// The input is a request body. When ParseBody accepts it, every model type of the built-in
// registry validates its members the way the routes do:
//   - ValidateConfig(space, safety, lambda)          (POST /v1/sessions)
//   - MergeSafetyPatch(config, safety)               (PATCH /v1/sessions/{id})
//   - ValidateSetting(config, setting)               (POST .../observations)
//   - ValidateOutcome(outcome)
// where `config` is the body's own configuration when it is valid (so a fuzzed space is then
// used for the setting) and the defaults otherwise. The same text also goes through the aircraft
// control-schedule reader (models/aircraft/sim_json.h: JSON array or CSV), the other JSON input
// a model type reads.
//
// Invariants (a violation aborts):
//   - a rejection names a field and says why (non-empty field and message);
//   - an accepted configuration is normalized: validating it again accepts it unchanged, and (for
//     ADMETS, whose schema this target knows) its limits are the ones the schema promises (epsilon
//     in (0, 0.5], hard_max inside the space, max_step > 0, a step > 0, finite numbers);
//   - an accepted patch satisfies the same limits;
//   - the setting at the space's min and max is accepted;
//   - an accepted control schedule has one control row per strictly increasing time >= 0.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "models/admets/admets_model_type.h"
#include "models/aircraft/sim_json.h"
#include "models/model_type.h"
#include "server/api/json_input.h"

namespace {

using nlohmann::json;
using safetune::FieldError;
using safetune::ModelType;
using safetune::SessionConfig;
using safetune::admets::AdmetsModelType;
using safetune::admets::SafetySpec;

[[noreturn]] void Fail(const char* what, const ModelType* type, const std::string& detail) {
  std::fprintf(stderr, "fuzz_json_validation invariant violated (%s): %s\n  %.2000s\n",
               type ? std::string(type->name()).c_str() : "-", what, detail.c_str());
  std::abort();
}

void CheckRejection(const FieldError& e, const ModelType* type, const char* call) {
  if (e.field.empty() || e.message.empty())
    Fail(call, type, "a FieldError without field or message");
}

void CheckSafety(const SafetySpec& s, const json& space, const ModelType* type, const char* call) {
  const json& a = space.at("amplitude");
  const double min = a.at("min").get<double>();
  const double max = a.at("max").get<double>();
  const double step = a.at("step").get<double>();
  if (!std::isfinite(min) || !std::isfinite(max) || !std::isfinite(step) || !(step > 0.0) ||
      !(max > min)) {
    Fail(call, type,
         "an accepted space that is not finite with min < max and step > 0: " + space.dump());
  }
  if (!std::isfinite(s.threshold) || !(s.epsilon > 0.0 && s.epsilon <= 0.5) ||
      !(s.hard_max >= min && s.hard_max <= max) || !(s.max_step > 0.0) ||
      !std::isfinite(s.max_step)) {
    Fail(call, type, "accepted limits outside the schema: " + s.ToJson().dump());
  }
}

void ValidateWith(const ModelType& type, const json& body) {
  const json& space = safetune::api::MemberOrNull(body, "space");
  const json& safety = safetune::api::MemberOrNull(body, "safety");
  const json& lambda = safetune::api::MemberOrNull(body, "lambda");
  // ADMETS's documents have a schema this target knows (the amplitude grid, SafetySpec).
  const auto* admets = dynamic_cast<const AdmetsModelType*>(&type);
  FieldError fe;
  std::optional<SessionConfig> config = type.ValidateConfig(space, safety, lambda, &fe);
  if (config) {
    if (admets)
      CheckSafety(AdmetsModelType::SafetyOf(*config), config->space, &type, "ValidateConfig");
    if (!std::isfinite(config->lambda) || config->lambda < 0.0) {
      Fail("ValidateConfig", &type, "an accepted lambda that is negative or not finite");
    }
    FieldError again_error;
    std::optional<SessionConfig> again =
        type.ValidateConfig(config->space, config->safety, json(config->lambda), &again_error);
    if (!again || again->space != config->space || again->safety != config->safety ||
        again->lambda != config->lambda) {
      Fail("ValidateConfig", &type,
           "an accepted configuration is not accepted unchanged again: " + body.dump());
    }
  } else {
    CheckRejection(fe, &type, "ValidateConfig");
    FieldError defaults_error;
    config = type.ValidateConfig(json(), json(), json(), &defaults_error);
    if (!config) Fail("ValidateConfig", &type, "the defaults are rejected");
  }

  if (body.contains("safety")) {
    FieldError pe;
    std::optional<json> merged = type.MergeSafetyPatch(*config, body.at("safety"), &pe);
    if (merged) {
      if (admets) {
        CheckSafety(SafetySpec::FromStored(*merged), config->space, &type, "MergeSafetyPatch");
      }
    } else {
      CheckRejection(pe, &type, "MergeSafetyPatch");
    }
  }

  FieldError se;
  if (body.contains("setting") && !type.ValidateSetting(*config, body.at("setting"), &se)) {
    CheckRejection(se, &type, "ValidateSetting");
  }
  if (admets) {
    const json& a = config->space.at("amplitude");
    for (const char* end : {"min", "max"}) {
      FieldError ee;
      if (!type.ValidateSetting(*config, {{"amplitude", a.at(end)}}, &ee)) {
        Fail("ValidateSetting", &type,
             std::string("the space's ") + end + " is rejected: " + ee.message);
      }
    }
  }

  FieldError oe;
  if (body.contains("outcome") && !type.ValidateOutcome(body.at("outcome"), &oe)) {
    CheckRejection(oe, &type, "ValidateOutcome");
  }
}

void CheckControlSchedule(const std::string& text) {
  std::string why;
  std::optional<safetune::aircraft::ControlSchedule> s =
      safetune::aircraft::ParseControlSchedule(text, &why);
  if (!s) {
    if (why.empty()) Fail("ParseControlSchedule", nullptr, "a rejection without a reason");
    return;
  }
  if (s->times_s.size() != s->controls.size()) {
    Fail("ParseControlSchedule", nullptr, "times and controls differ in length");
  }
  for (std::size_t i = 0; i < s->times_s.size(); ++i) {
    const double t = s->times_s[i];
    if (!std::isfinite(t) || t < 0.0 || (i > 0 && !(t > s->times_s[i - 1]))) {
      Fail("ParseControlSchedule", nullptr, "times not finite, >= 0 and strictly increasing");
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const safetune::ModelTypeRegistry registry = safetune::ModelTypeRegistry::BuiltIn();
  const std::string text(reinterpret_cast<const char*>(data), size);
  safetune::api::Decoded<json> body = safetune::api::ParseBody(text);
  if (body.ok()) {
    for (const ModelType* type : registry.All()) ValidateWith(*type, *body.value);
  }
  CheckControlSchedule(text);
  return 0;
}
