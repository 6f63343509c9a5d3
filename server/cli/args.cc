#include "server/cli/args.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <sstream>

namespace safetune::cli {

std::optional<ParsedArgs> ParsedArgs::Parse(const std::vector<std::string>& argv,
                                            const std::vector<FlagSpec>& specs, std::string* why,
                                            std::size_t max_positional) {
  ParsedArgs out;
  for (const FlagSpec& s : specs) {
    if (!s.default_value.empty()) out.values_[s.name] = s.default_value;
  }
  for (std::size_t i = 0; i < argv.size(); ++i) {
    const std::string& a = argv[i];
    if (a == "--help" || a == "-h") {
      out.help_ = true;
      continue;
    }
    if (a.rfind("--", 0) != 0) {
      if (out.positional_.size() < max_positional) {
        out.positional_.push_back(a);
        continue;
      }
      *why = "unexpected argument '" + a + "'";
      return std::nullopt;
    }
    std::string name = a.substr(2);
    std::optional<std::string> inline_value;
    if (auto eq = name.find('='); eq != std::string::npos) {
      inline_value = name.substr(eq + 1);
      name = name.substr(0, eq);
    }
    const FlagSpec* spec = nullptr;
    for (const FlagSpec& s : specs) {
      if (s.name == name) spec = &s;
    }
    if (spec == nullptr) {
      *why = "unknown flag '--" + name + "'";
      return std::nullopt;
    }
    if (spec->value_name.empty()) {
      if (inline_value) {
        *why = "flag '--" + name + "' takes no value";
        return std::nullopt;
      }
      out.values_[name] = "true";
      continue;
    }
    if (inline_value) {
      out.values_[name] = *inline_value;
    } else if (i + 1 < argv.size()) {
      out.values_[name] = argv[++i];
    } else {
      *why = "flag '--" + name + "' needs a value (" + spec->value_name + ")";
      return std::nullopt;
    }
  }
  return out;
}

bool ParsedArgs::Has(const std::string& name) const { return values_.count(name) > 0; }

std::string ParsedArgs::Get(const std::string& name) const {
  auto it = values_.find(name);
  return it == values_.end() ? std::string() : it->second;
}

std::optional<long long> ParsedArgs::GetInt(const std::string& name, std::string* why) const {
  const std::string v = Get(name);
  if (v.empty()) {
    *why = "flag '--" + name + "' is required";
    return std::nullopt;
  }
  errno = 0;
  char* end = nullptr;
  const long long x = std::strtoll(v.c_str(), &end, 10);
  if (errno != 0 || end == v.c_str() || *end != '\0') {
    *why = "flag '--" + name + "' must be an integer, got '" + v + "'";
    return std::nullopt;
  }
  return x;
}

std::optional<double> ParsedArgs::GetDouble(const std::string& name, std::string* why) const {
  const std::string v = Get(name);
  if (v.empty()) {
    *why = "flag '--" + name + "' is required";
    return std::nullopt;
  }
  errno = 0;
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (errno != 0 || end == v.c_str() || *end != '\0' || !std::isfinite(x)) {
    *why = "flag '--" + name + "' must be a finite number, got '" + v + "'";
    return std::nullopt;
  }
  return x;
}

std::string FlagHelp(const std::vector<FlagSpec>& specs) {
  std::ostringstream os;
  for (const FlagSpec& s : specs) {
    std::string left = "  --" + s.name + (s.value_name.empty() ? "" : " " + s.value_name);
    if (left.size() < 28) left.resize(28, ' ');
    os << left << " " << s.help;
    if (!s.default_value.empty()) os << " (default: " << s.default_value << ")";
    os << "\n";
  }
  return os.str();
}

}  // namespace safetune::cli
