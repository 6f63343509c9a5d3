#include "server/cli/args.h"

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace safetune::cli
