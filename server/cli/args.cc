#include "server/cli/args.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <sstream>

namespace safetune::cli {

namespace {

std::string FlagError(const std::string& name, const std::string& what) {
  return "flag '--" + name + "' " + what;
}

// The whole text as a base-10 integer; std::nullopt on anything else (or out of range).
std::optional<long long> ParseInteger(const std::string& v) {
  errno = 0;
  char* end = nullptr;
  const long long x = std::strtoll(v.c_str(), &end, 10);
  if (errno != 0 || end == v.c_str() || *end != '\0') return std::nullopt;
  return x;
}

// The whole text as a finite number; std::nullopt on anything else.
std::optional<double> ParseFinite(const std::string& v) {
  errno = 0;
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (errno != 0 || end == v.c_str() || *end != '\0' || !std::isfinite(x)) return std::nullopt;
  return x;
}

// "an integer", "an integer >= 1", "an integer in [1, 1000]".
std::string IntegerWanted(IntRange r) {
  constexpr IntRange kAny;
  if (r.min == kAny.min && r.max == kAny.max) return "an integer";
  if (r.max == kAny.max) return "an integer >= " + std::to_string(r.min);
  if (r.min == kAny.min) return "an integer <= " + std::to_string(r.max);
  return "an integer in [" + std::to_string(r.min) + ", " + std::to_string(r.max) + "]";
}

std::string Number(double x) {
  std::ostringstream os;
  os << x;
  return os.str();
}

std::string NumberWanted(DoubleRange r) {
  constexpr DoubleRange kAny;
  if (r.min == kAny.min && r.max == kAny.max) return "a finite number";
  if (r.max == kAny.max) return "a finite number >= " + Number(r.min);
  if (r.min == kAny.min) return "a finite number <= " + Number(r.max);
  return "a finite number in [" + Number(r.min) + ", " + Number(r.max) + "]";
}

// Parses v as an integer within r; *why is the reason without the flag's name.
std::optional<long long> BoundedInteger(const std::string& v, IntRange r, std::string* why) {
  const std::optional<long long> x = ParseInteger(v);
  if (!x || *x < r.min || *x > r.max) {
    *why = "must be " + IntegerWanted(r) + ", got '" + v + "'";
    return std::nullopt;
  }
  return x;
}

}  // namespace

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
    *why = FlagError(name, "is required");
    return std::nullopt;
  }
  const std::optional<long long> x = ParseInteger(v);
  if (!x) *why = FlagError(name, "must be an integer, got '" + v + "'");
  return x;
}

std::optional<double> ParsedArgs::GetDouble(const std::string& name, std::string* why) const {
  const std::string v = Get(name);
  if (v.empty()) {
    *why = FlagError(name, "is required");
    return std::nullopt;
  }
  const std::optional<double> x = ParseFinite(v);
  if (!x) *why = FlagError(name, "must be a finite number, got '" + v + "'");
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

FlagBinding BindInt(std::string flag, long long* field, IntRange range) {
  return {std::move(flag), [field, range](const std::string& v, std::string* why) {
            const std::optional<long long> x = BoundedInteger(v, range, why);
            if (x) *field = *x;
            return x.has_value();
          }};
}

FlagBinding BindInt(std::string flag, int* field, IntRange range) {
  return {std::move(flag), [field, range](const std::string& v, std::string* why) {
            constexpr IntRange kInt = {std::numeric_limits<int>::min(),
                                       std::numeric_limits<int>::max()};
            std::optional<long long> x = BoundedInteger(v, range, why);
            if (x && (*x < kInt.min || *x > kInt.max)) x = BoundedInteger(v, kInt, why);
            if (x) *field = static_cast<int>(*x);
            return x.has_value();
          }};
}

FlagBinding BindInt(std::string flag, std::uint64_t* field, IntRange range) {
  range.min = std::max<long long>(range.min, 0);
  return {std::move(flag), [field, range](const std::string& v, std::string* why) {
            const std::optional<long long> x = BoundedInteger(v, range, why);
            if (x) *field = static_cast<std::uint64_t>(*x);
            return x.has_value();
          }};
}

FlagBinding BindDouble(std::string flag, double* field, DoubleRange range) {
  return {std::move(flag), [field, range](const std::string& v, std::string* why) {
            const std::optional<double> x = ParseFinite(v);
            if (!x || *x < range.min || *x > range.max) {
              *why = "must be " + NumberWanted(range) + ", got '" + v + "'";
              return false;
            }
            *field = *x;
            return true;
          }};
}

FlagBinding BindString(std::string flag, std::string* field) {
  return {std::move(flag), [field](const std::string& v, std::string*) {
            *field = v;
            return true;
          }};
}

FlagBinding BindPath(std::string flag, std::filesystem::path* field) {
  return {std::move(flag), [field](const std::string& v, std::string*) {
            *field = v;
            return true;
          }};
}

FlagBinding BindBool(std::string flag, bool* field) {
  return {std::move(flag), [field](const std::string& v, std::string*) {
            *field = v == "true";
            return true;
          }};
}

FlagBinding BindWith(std::string flag,
                     std::function<bool(const std::string& value, std::string* why)> parse) {
  return {std::move(flag), std::move(parse)};
}

bool BindFlags(const ParsedArgs& args, const std::vector<FlagBinding>& bindings, std::string* why) {
  for (const FlagBinding& b : bindings) {
    if (!args.Has(b.flag)) continue;
    std::string reason;
    if (!b.assign(args.Get(b.flag), &reason)) {
      *why = FlagError(b.flag, reason);
      return false;
    }
  }
  return true;
}

CommandLine::CommandLine(std::string name, std::string usage, const std::vector<FlagSpec>& flags,
                         std::string epilogue, std::size_t max_positional)
    : name_(std::move(name)),
      usage_(std::move(usage)),
      flags_(flags),
      epilogue_(std::move(epilogue)),
      max_positional_(max_positional) {}

std::optional<int> CommandLine::Parse(const std::vector<std::string>& argv,
                                      const std::vector<FlagBinding>& bindings) {
  std::string why;
  args_ = ParsedArgs::Parse(argv, flags_, &why, max_positional_);
  if (!args_) return UsageError(why);
  if (args_->help_requested()) {
    std::cout << usage_ << FlagHelp(flags_) << epilogue_;
    return 0;
  }
  if (!BindFlags(*args_, bindings, &why)) return UsageError(why);
  return std::nullopt;
}

int CommandLine::UsageError(const std::string& why) const {
  std::cerr << "safetune " << name_ << ": " << why << "\n";
  return 2;
}

int CommandLine::Failure(const std::string& why) const {
  std::cerr << "safetune " << name_ << ": " << why << "\n";
  return 1;
}

}  // namespace safetune::cli
