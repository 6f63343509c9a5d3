#include "server/api/json_input.h"

#include <gtest/gtest.h>

namespace safetune::api {
namespace {

TEST(ParseBody, AcceptsObjectsAndRejectsEverythingElseWithACode) {
  EXPECT_TRUE(ParseBody(R"({"a": 1})").ok());
  auto bad = ParseBody("{\"a\": ");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error.code, "invalid_json");
  EXPECT_EQ(bad.error.status, 400);
  EXPECT_EQ(ParseBody("[1, 2]").error.code, "invalid_argument");
  EXPECT_EQ(ParseBody("").error.code, "invalid_json");
  EXPECT_EQ(ParseBody("NaN").error.code, "invalid_json");
}

TEST(ParseBody, RejectsOverflowingNumbersWhereverTheyAre) {
  auto r = ParseBody(R"({"a": {"b": [1, 1e999]}})");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error.status, 400);
  EXPECT_EQ(r.error.code, "non_finite_number");
  EXPECT_EQ(ParseBody(R"({"a": -1e400})").error.code, "non_finite_number");
}

TEST(Fields, ReadersNameTheFieldAndNeverAssert) {
  const nlohmann::json j = nlohmann::json::parse(R"({"s": 3, "i": 1.5, "ok": "x", "big": 99})");
  std::string s;
  auto e = RequireString(j, "missing", 10, &s);
  ASSERT_TRUE(e);
  EXPECT_EQ(e->field, "missing");
  EXPECT_EQ(e->code, "missing_field");
  e = RequireString(j, "s", 10, &s);
  ASSERT_TRUE(e);
  EXPECT_EQ(e->code, "invalid_type");
  EXPECT_FALSE(RequireString(j, "ok", 10, &s));
  EXPECT_EQ(s, "x");
  std::optional<long long> i;
  e = OptionalInteger(j, "i", 0, 10, &i);
  ASSERT_TRUE(e);
  EXPECT_EQ(e->code, "invalid_type");
  e = OptionalInteger(j, "big", 0, 10, &i);
  ASSERT_TRUE(e);
  EXPECT_EQ(e->status, 422);
  e = RejectUnknown(j, {"s", "i", "ok"});
  ASSERT_TRUE(e);
  EXPECT_EQ(e->field, "big");
  EXPECT_TRUE(MemberOrNull(j, "nothing").is_null());
}

TEST(Fields, StringsRejectControlCharacters) {
  const nlohmann::json j = {{"name", std::string("a\x01z")}};
  std::optional<std::string> v;
  auto e = OptionalString(j, "name", 10, &v);
  ASSERT_TRUE(e);
  EXPECT_EQ(e->status, 422);
}

}  // namespace
}  // namespace safetune::api
