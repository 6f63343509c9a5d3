// Flag parsing for the `safetune` subcommands.
//
// Each command declares its flags as FlagSpec rows; Parse() accepts `--name value`,
// `--name=value` and boolean `--name`, rejects unknown flags and missing values with a message
// that names the flag, fills in defaults, and renders a help text from the same rows.
//
//   const std::vector<FlagSpec> kFlags = {
//       {"db", "PATH", "./safetune.db", "SQLite database file"},
//       {"json", "", "", "print JSON"}};              // empty value_name: a boolean flag
//   std::string why;
//   auto args = ParsedArgs::Parse(argv, kFlags, &why);
//   if (!args) { std::cerr << why; return 2; }
//   std::string db = args->Get("db");
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

namespace safetune::cli {

struct FlagSpec {
  std::string name;           // without the leading dashes
  std::string value_name;     // shown in help; empty means a boolean flag that takes no value
  std::string default_value;  // used when the flag is absent; empty means "not set"
  std::string help;
};

class ParsedArgs {
 public:
  // Returns std::nullopt and sets *why on an unknown flag, a missing value or a stray argument.
  // `--help` is always accepted and reported by help_requested(). Up to `max_positional`
  // arguments that are not flags (e.g. `token revoke ID`) are kept, in order, in positional().
  static std::optional<ParsedArgs> Parse(const std::vector<std::string>& argv,
                                         const std::vector<FlagSpec>& specs, std::string* why,
                                         std::size_t max_positional = 0);

  bool help_requested() const { return help_; }
  // True when the flag was given on the command line or has a non-empty default.
  bool Has(const std::string& name) const;
  // The value or the default (empty when neither). Boolean flags read "true" when present.
  std::string Get(const std::string& name) const;
  // Numeric accessors: std::nullopt and *why set when the value is absent or not a number.
  std::optional<long long> GetInt(const std::string& name, std::string* why) const;
  std::optional<double> GetDouble(const std::string& name, std::string* why) const;
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  std::map<std::string, std::string> values_;
  std::vector<std::string> positional_;
  bool help_ = false;
};

// Renders "  --name VALUE   help (default: x)" lines.
std::string FlagHelp(const std::vector<FlagSpec>& specs);

}  // namespace safetune::cli
