#include "server/cli/args.h"

#include <gtest/gtest.h>

#include "server/cli/commands.h"

namespace safetune::cli {
namespace {

const std::vector<FlagSpec> kSpecs = {
    {"db", "PATH", "./x.db", "db"}, {"workers", "N", "2", "workers"}, {"json", "", "", "json"}};

TEST(Args, ParsesValuesDefaultsAndBooleans) {
  std::string why;
  auto a = ParsedArgs::Parse({"--db", "/tmp/a.db", "--json", "--workers=4"}, kSpecs, &why);
  ASSERT_TRUE(a) << why;
  EXPECT_EQ(a->Get("db"), "/tmp/a.db");
  EXPECT_TRUE(a->Has("json"));
  EXPECT_EQ(a->GetInt("workers", &why).value(), 4);
  auto b = ParsedArgs::Parse({}, kSpecs, &why);
  ASSERT_TRUE(b);
  EXPECT_EQ(b->Get("db"), "./x.db");
  EXPECT_FALSE(b->Has("json"));
}

TEST(Args, RejectsUnknownFlagsMissingValuesAndBadNumbers) {
  std::string why;
  EXPECT_FALSE(ParsedArgs::Parse({"--nope"}, kSpecs, &why));
  EXPECT_NE(why.find("--nope"), std::string::npos);
  EXPECT_FALSE(ParsedArgs::Parse({"--db"}, kSpecs, &why));
  EXPECT_NE(why.find("needs a value"), std::string::npos);
  EXPECT_FALSE(ParsedArgs::Parse({"stray"}, kSpecs, &why));
  EXPECT_FALSE(ParsedArgs::Parse({"--json=1"}, kSpecs, &why));
  auto a = ParsedArgs::Parse({"--workers", "two"}, kSpecs, &why);
  ASSERT_TRUE(a);
  EXPECT_FALSE(a->GetInt("workers", &why));
  EXPECT_NE(why.find("integer"), std::string::npos);
}

// The binder's table: every row assigns its field from the flag's value or its default, and an
// absent flag without a default leaves the field alone.
const std::vector<FlagSpec> kBound = {{"episodes", "N", "400", "episodes"},
                                      {"rate", "X", "", "rate"},
                                      {"seed", "S", "0", "seed"},
                                      {"out", "FILE", "", "out"},
                                      {"quiet", "", "", "quiet"}};

struct BoundOptions {
  int episodes = 1;
  double rate = 0.25;
  std::uint64_t seed = 9;
  std::string out = "unset";
  bool quiet = false;
};

std::vector<FlagBinding> Table(BoundOptions* o) {
  return {BindInt("episodes", &o->episodes, {.min = 1, .max = 1000}),
          BindDouble("rate", &o->rate, {.min = 0}), BindInt("seed", &o->seed),
          BindString("out", &o->out), BindBool("quiet", &o->quiet)};
}

// Parses argv against kBound and binds o; the error on failure.
std::optional<std::string> Bind(const std::vector<std::string>& argv, BoundOptions* o) {
  std::string why;
  const std::optional<ParsedArgs> args = ParsedArgs::Parse(argv, kBound, &why);
  if (!args) return why;
  if (!BindFlags(*args, Table(o), &why)) return why;
  return std::nullopt;
}

TEST(FlagBinder, AssignsGivenValuesAndDefaultsAndLeavesTheRest) {
  BoundOptions o;
  ASSERT_EQ(Bind({"--rate=0.5", "--out", "a.json", "--quiet"}, &o), std::nullopt);
  EXPECT_EQ(o.episodes, 400);  // the FlagSpec default
  EXPECT_EQ(o.rate, 0.5);
  EXPECT_EQ(o.seed, 0u);
  EXPECT_EQ(o.out, "a.json");
  EXPECT_TRUE(o.quiet);
  BoundOptions d;
  ASSERT_EQ(Bind({}, &d), std::nullopt);
  EXPECT_EQ(d.rate, 0.25);  // no value, no default: the struct's own
  EXPECT_EQ(d.out, "unset");
  EXPECT_FALSE(d.quiet);
}

TEST(FlagBinder, BadNumbersNameTheFlagAndTheRange) {
  BoundOptions o;
  EXPECT_EQ(Bind({"--episodes", "ten"}, &o),
            "flag '--episodes' must be an integer in [1, 1000], got 'ten'");
  EXPECT_EQ(Bind({"--episodes", "0"}, &o),
            "flag '--episodes' must be an integer in [1, 1000], got '0'");
  EXPECT_EQ(Bind({"--episodes", "12x"}, &o),
            "flag '--episodes' must be an integer in [1, 1000], got '12x'");
  EXPECT_EQ(Bind({"--rate", "-0.1"}, &o), "flag '--rate' must be a finite number >= 0, got '-0.1'");
  EXPECT_EQ(Bind({"--rate", "inf"}, &o), "flag '--rate' must be a finite number >= 0, got 'inf'");
  EXPECT_EQ(Bind({"--seed", "-1"}, &o), "flag '--seed' must be an integer >= 0, got '-1'");
  EXPECT_EQ(Bind({"--seed", "99999999999999999999"}, &o),
            "flag '--seed' must be an integer >= 0, got '99999999999999999999'");
  BoundOptions fresh;
  EXPECT_NE(Bind({"--episodes", "0"}, &fresh), std::nullopt);
  EXPECT_EQ(fresh.episodes, 1);  // nothing assigned from a refused value
}

TEST(FlagBinder, UnknownFlagAndMissingValueNameTheFlag) {
  BoundOptions o;
  EXPECT_EQ(Bind({"--episode", "3"}, &o), "unknown flag '--episode'");
  EXPECT_EQ(Bind({"--out"}, &o), "flag '--out' needs a value (FILE)");
  EXPECT_EQ(Bind({"--quiet=yes"}, &o), "flag '--quiet' takes no value");
}

TEST(FlagBinder, AnIntFieldRefusesWhatDoesNotFitIt) {
  int narrow = 0;
  const std::vector<FlagSpec> specs = {{"n", "N", "", "n"}};
  std::string why;
  const std::optional<ParsedArgs> args = ParsedArgs::Parse({"--n", "4294967296"}, specs, &why);
  ASSERT_TRUE(args) << why;
  EXPECT_FALSE(BindFlags(*args, {BindInt("n", &narrow)}, &why));
  EXPECT_NE(why.find("--n"), std::string::npos) << why;
  EXPECT_EQ(narrow, 0);
}

TEST(FlagBinder, BindWithPrefixesTheFlagToItsReason) {
  const std::vector<FlagSpec> specs = {{"members", "KIND", "mlp", "members"}};
  std::string kind;
  const FlagBinding members = BindWith("members", [&](const std::string& v, std::string* why) {
    if (v != "mlp" && v != "linear") {
      *why = "must be mlp or linear";
      return false;
    }
    kind = v;
    return true;
  });
  std::string why;
  EXPECT_TRUE(BindFlags(*ParsedArgs::Parse({}, specs, &why), {members}, &why));
  EXPECT_EQ(kind, "mlp");
  EXPECT_FALSE(BindFlags(*ParsedArgs::Parse({"--members", "tree"}, specs, &why), {members}, &why));
  EXPECT_EQ(why, "flag '--members' must be mlp or linear");
}

TEST(CommandLine, HelpIsExitZeroAndAUsageErrorIsExitTwoNamingTheCommand) {
  BoundOptions o;
  CommandLine help("demo", "usage: safetune demo\n\n", kBound);
  testing::internal::CaptureStdout();
  EXPECT_EQ(help.Parse({"--help"}, Table(&o)), 0);
  const std::string out = testing::internal::GetCapturedStdout();
  EXPECT_EQ(out, "usage: safetune demo\n\n" + FlagHelp(kBound));
  CommandLine bad("demo", "", kBound);
  testing::internal::CaptureStderr();
  EXPECT_EQ(bad.Parse({"--episodes", "-3"}, Table(&o)), 2);
  EXPECT_EQ(testing::internal::GetCapturedStderr(),
            "safetune demo: flag '--episodes' must be an integer in [1, 1000], got '-3'\n");
  CommandLine good("demo", "", kBound);
  EXPECT_EQ(good.Parse({"--episodes", "7"}, Table(&o)), std::nullopt);
  EXPECT_EQ(o.episodes, 7);
  EXPECT_EQ(good.args().Get("episodes"), "7");
}

std::string PathOf(const Command& c) {
  std::string name;
  for (std::string_view p : c.path) name += (name.empty() ? "" : " ") + std::string(p);
  return name;
}

// Every command shares the preamble: --help prints its usage on stdout (exit 0), an unknown flag
// is a usage error naming the command and the flag on stderr (exit 2), and nothing runs.
TEST(CommandLine, EveryCommandHasHelpAndRefusesAnUnknownFlag) {
  for (const Command& c : AllCommands()) {
    const std::string name = PathOf(c);
    if (name == "token") continue;  // the group's usage, not a command
    testing::internal::CaptureStdout();
    const int help = c.run({"--help"});
    const std::string out = testing::internal::GetCapturedStdout();
    EXPECT_EQ(help, 0) << name;
    EXPECT_EQ(out.rfind("usage: safetune " + name, 0), 0u) << name << ": " << out;
    EXPECT_NE(out.find("\n  --"), std::string::npos) << name << ": no flag list";
    testing::internal::CaptureStderr();
    const int bad = c.run({"--no-such-flag"});
    const std::string err = testing::internal::GetCapturedStderr();
    EXPECT_EQ(bad, 2) << name;
    EXPECT_EQ(err, "safetune " + name + ": unknown flag '--no-such-flag'\n") << name;
  }
}

// A bound number that does not parse is refused before anything runs, naming the flag.
TEST(CommandLine, CommandsNameTheFlagOfABadNumber) {
  const struct {
    CommandFn run;
    std::vector<std::string> argv;
    std::string error;
  } cases[] = {
      {&RunBenchMilp,
       {"--solves", "many"},
       "safetune bench milp: flag '--solves' must be an integer, got 'many'\n"},
      {&RunBenchMilp,
       {"--seed=-1"},
       "safetune bench milp: flag '--seed' must be an integer >= 0, got '-1'\n"},
      {&RunReplay,
       {"--steps", "0"},
       "safetune replay: flag '--steps' must be an integer in [1, 1000], got '0'\n"},
      {&RunTrainLal,
       {"--out", "x", "--workers", "2.5"},
       "safetune train lal: flag '--workers' must be an integer in [1, 100000000], got '2.5'\n"},
      {&RunSimAircraftRun,
       {"--seconds", "nan"},
       "safetune sim aircraft run: flag '--seconds' must be a finite number, got 'nan'\n"},
      {&RunSimAircraftTrim,
       {"--keas"},
       "safetune sim aircraft trim: flag '--keas' needs a value (K)\n"},
      {&RunBenchAircraft,
       {"--members", "tree"},
       "safetune bench aircraft: flag '--members' must be mlp or linear\n"},
      {&RunBenchAdmets,
       {"--workers", "65"},
       "safetune bench admets: flag '--workers' must be an integer in [1, 64], got '65'\n"},
      {&RunTrain,
       {"--out", "x", "--episodes", "0"},
       "safetune train: flag '--episodes' must be an integer >= 1, got '0'\n"},
      {&RunTrain,
       {"--out", "x", "--query-inputs", "4"},
       "safetune train: flag '--query-inputs' must be 1, 3 or 5\n"},
      {&RunTrain,
       {"--model-type", "aircraft", "--out", "x", "--q-hidden", "8,,8"},
       "safetune train: flag '--q-hidden' must be comma-separated widths in [1, 256]\n"},
      {&RunTrain,
       {"--model-type=aircraft", "--out", "x", "--held-out", "1"},
       "safetune train: flag '--held-out' must be an integer >= 2, got '1'\n"},
      {&RunSimAdmetsFly,
       {"--timeout-ms", "soon"},
       "safetune sim admets fly: flag '--timeout-ms' must be an integer, got 'soon'\n"},
  };
  for (const auto& c : cases) {
    testing::internal::CaptureStderr();
    EXPECT_EQ(c.run(c.argv), 2) << c.error;
    EXPECT_EQ(testing::internal::GetCapturedStderr(), c.error);
  }
}

}  // namespace
}  // namespace safetune::cli
