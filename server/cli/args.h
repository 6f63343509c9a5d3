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

#include <cstdint>
#include <filesystem>
#include <functional>
#include <limits>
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

// ---- the flag binder: a table of flag -> option field, one row per flag ----
//
//   aircraft::AircraftTrainingOptions o;
//   CommandLine cl("train", "usage: safetune train --out FILE [FLAGS]\n\n", kFlags);
//   if (const std::optional<int> exit = cl.Parse(argv, {
//           BindInt("episodes", &o.episodes, {.min = 1}),
//           BindDouble("gamma", &o.dqn.gamma),
//           BindString("out", &out_path),
//           BindBool("quiet", &quiet)}))
//     return *exit;  // --help printed (0), or a usage error naming the flag printed (2)
//
// A row assigns its field when the flag has a value (given, or its FlagSpec default); a flag
// without either leaves the field as the options struct initialised it. The value is parsed in
// full (no trailing characters, finite numbers) and range-checked; the error names the flag:
// "flag '--episodes' must be an integer >= 1, got '0'".

// Integer bounds of a bound flag (inclusive).
struct IntRange {
  long long min = std::numeric_limits<long long>::min();
  long long max = std::numeric_limits<long long>::max();
};
struct DoubleRange {
  double min = -std::numeric_limits<double>::infinity();
  double max = std::numeric_limits<double>::infinity();
};

struct FlagBinding {
  std::string flag;
  // Parses the flag's text into the bound field; false and *why naming the flag when it cannot.
  std::function<bool(const std::string& value, std::string* why)> assign;
};

FlagBinding BindInt(std::string flag, int* field, IntRange range = {});
FlagBinding BindInt(std::string flag, long long* field, IntRange range = {});
FlagBinding BindInt(std::string flag, std::uint64_t* field, IntRange range = {.min = 0});
FlagBinding BindDouble(std::string flag, double* field, DoubleRange range = {});
FlagBinding BindString(std::string flag, std::string* field);
FlagBinding BindPath(std::string flag, std::filesystem::path* field);
// A boolean flag (FlagSpec with an empty value_name): true when given.
FlagBinding BindBool(std::string flag, bool* field);
// Any other conversion: `parse` sets the field from the text, or returns false with *why (the
// reason only; the binder prefixes "flag '--NAME' ").
FlagBinding BindWith(std::string flag,
                     std::function<bool(const std::string& value, std::string* why)> parse);

// Applies every row whose flag has a value; false and *why at the first that fails.
bool BindFlags(const ParsedArgs& args, const std::vector<FlagBinding>& bindings, std::string* why);

// The preamble every command shares: parse, --help, usage errors, the binder table.
class CommandLine {
 public:
  // `name` is the command path ("bench milp"); --help prints `usage`, FlagHelp(flags), then
  // `epilogue`. Up to `max_positional` arguments that are not flags are kept (ParsedArgs).
  CommandLine(std::string name, std::string usage, const std::vector<FlagSpec>& flags,
              std::string epilogue = "", std::size_t max_positional = 0);

  // Parses argv and applies `bindings`. std::nullopt: go on (args() is set). Otherwise the
  // exit code, already reported: 0 after printing the help on stdout, 2 after a usage error
  // ("safetune NAME: why") on stderr.
  std::optional<int> Parse(const std::vector<std::string>& argv,
                           const std::vector<FlagBinding>& bindings = {});

  // Precondition: Parse returned std::nullopt.
  const ParsedArgs& args() const { return *args_; }
  // Prints "safetune NAME: why" on stderr and returns 2 (bad usage).
  int UsageError(const std::string& why) const;
  // Prints "safetune NAME: why" on stderr and returns 1 (a failure while running).
  int Failure(const std::string& why) const;

 private:
  std::string name_;
  std::string usage_;
  const std::vector<FlagSpec>& flags_;
  std::string epilogue_;
  std::size_t max_positional_;
  std::optional<ParsedArgs> args_;
};

}  // namespace safetune::cli
