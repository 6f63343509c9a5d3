#include "models/model_type.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "models/admets/admets_model_type.h"
#include "models/advisor.h"
#include "models/aircraft/aircraft_model_type.h"

namespace safetune {

SessionConfig ModelType::ParseStoredConfig(const std::string& space_json,
                                           const std::string& safety_json, double lambda) const {
  SessionConfig c;
  c.space = nlohmann::json::parse(space_json);
  c.safety = nlohmann::json::parse(safety_json);
  c.lambda = lambda;
  return c;
}

ModelType::AdvisorLoad ModelType::LoadAdvisor(const std::filesystem::path& artifacts_dir) const {
  AdvisorLoad load;
  load.log_message = "model type '" + std::string(name()) + "' has no advisor on this server";
  load.log_fields = {{"models", artifacts_dir.string()}};
  return load;
}

ModelTypeRegistry ModelTypeRegistry::BuiltIn() {
  ModelTypeRegistry r;
  r.Add(std::make_unique<admets::AdmetsModelType>());
  r.Add(std::make_unique<aircraft::AircraftModelType>());
  return r;
}

void ModelTypeRegistry::Add(std::unique_ptr<ModelType> type) {
  types_.push_back(std::shared_ptr<const ModelType>(std::move(type)));
}

const ModelType* ModelTypeRegistry::Find(std::string_view name) const {
  for (const auto& t : types_) {
    if (t->name() == name) return t.get();
  }
  return nullptr;
}

std::vector<const ModelType*> ModelTypeRegistry::All() const {
  std::vector<const ModelType*> out;
  for (const auto& t : types_) out.push_back(t.get());
  return out;
}

namespace {
std::string FormatNumber(double x) {
  std::ostringstream os;
  os << x;
  return os.str();
}
}  // namespace

bool ReadOptionalNumber(const nlohmann::json& object, const std::string& key,
                        const std::string& path, double lo, double hi, double* out,
                        FieldError* error) {
  if (!object.is_object() || !object.contains(key)) return true;
  const nlohmann::json& v = object.at(key);
  const std::string field = path.empty() ? key : path + "." + key;
  if (!v.is_number()) {
    *error = {field, "must be a number", FieldError::Kind::kMalformed, "invalid_type"};
    return false;
  }
  const double x = v.get<double>();
  if (!std::isfinite(x)) {
    *error = {field, "must be finite"};
    return false;
  }
  if (x < lo || x > hi) {
    *error = {field, "must be in [" + FormatNumber(lo) + ", " + FormatNumber(hi) + "], got " +
                         FormatNumber(x)};
    return false;
  }
  *out = x;
  return true;
}

bool RejectUnknownMembers(const nlohmann::json& object, const std::vector<std::string>& allowed,
                          const std::string& path, FieldError* error) {
  if (!object.is_object()) return true;
  for (auto it = object.begin(); it != object.end(); ++it) {
    if (std::find(allowed.begin(), allowed.end(), it.key()) == allowed.end()) {
      *error = {path.empty() ? it.key() : path + "." + it.key(), "unknown field",
                FieldError::Kind::kMalformed, "unknown_field"};
      return false;
    }
  }
  return true;
}

}  // namespace safetune
