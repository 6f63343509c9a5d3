#include "server/cli/sim_flags.h"

#include <fstream>
#include <optional>
#include <sstream>

#include <nlohmann/json.hpp>

#include "models/model_type.h"

namespace safetune::cli {

bool ReadTextFile(const std::string& path, std::string* text, std::string* why) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    *why = "cannot read '" + path + "'";
    return false;
  }
  std::ostringstream os;
  os << in.rdbuf();
  *text = os.str();
  return true;
}

bool ParseDamageFlag(const ParsedArgs& args, const std::string& name,
                     aircraft::DamageVector* damage, std::string* why) {
  if (!args.Has(name)) return true;
  std::string text = args.Get(name);
  if (!text.empty() && text[0] == '@' && !ReadTextFile(text.substr(1), &text, why)) return false;
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded()) {
    *why = "--" + name + " is not valid JSON";
    return false;
  }
  FieldError error;
  std::optional<aircraft::DamageVector> d = aircraft::DamageFromJson(j, &error);
  if (!d) {
    *why = error.field + ": " + error.message;
    return false;
  }
  *damage = *d;
  return true;
}

bool ReadSecretFlag(const ParsedArgs& args, const std::string& name, std::string* value,
                    std::string* why) {
  std::string text = args.Get(name);
  if (!text.empty() && text[0] == '@') {
    if (!ReadTextFile(text.substr(1), &text, why)) return false;
    text = text.substr(0, text.find('\n'));
  }
  while (!text.empty() && (text.back() == '\r' || text.back() == ' ' || text.back() == '\t')) {
    text.pop_back();
  }
  if (text.empty()) {
    *why = "--" + name + " is empty";
    return false;
  }
  *value = text;
  return true;
}

}  // namespace safetune::cli
