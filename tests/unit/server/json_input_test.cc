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

namespace safetune::api {
namespace {

std::string Nested(int levels) {
  std::string s = "{\"a\":";
  for (int i = 1; i < levels; ++i) s += "[";
  s += "1";
  for (int i = 1; i < levels; ++i) s += "]";
  return s + "}";
}

TEST(ParseBody, AcceptsNestingUpToTheLimit) {
  EXPECT_TRUE(ParseBody(Nested(kMaxJsonDepth)).ok());
  auto r = ParseBody(Nested(kMaxJsonDepth + 1));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error.status, 400);
  EXPECT_EQ(r.error.code, "json_too_deep");
}

// Regression (issue 14): 50,000 levels crashed the server (SIGSEGV in a recursive walk) and
// 30,000 took 2.2 GB. The parser now stops at level 65, so even a 2 MB body of '[' is cheap.
TEST(ParseBody, HostileNestingIsRefusedWithoutRecursionOrMemory) {
  std::string deep = "{\"a\":" + std::string(1'000'000, '[') + std::string(1'000'000, ']') + "}";
  auto r = ParseBody(deep);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error.code, "json_too_deep");
  std::string objects;
  for (int i = 0; i < 200'000; ++i) objects += "{\"a\":";
  auto o = ParseBody(objects);
  ASSERT_FALSE(o.ok());
  EXPECT_EQ(o.error.code, "json_too_deep");
}

TEST(ParseBody, RejectsDuplicateKeysWithTheirPath) {
  auto r = ParseBody(R"({"a": 1, "a": 2})");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error.status, 400);
  EXPECT_EQ(r.error.code, "duplicate_key");
  EXPECT_EQ(r.error.field, "a");
  auto nested = ParseBody(R"({"safety": {"epsilon": 0.1, "hard_max": 3, "epsilon": 0.5}})");
  ASSERT_FALSE(nested.ok());
  EXPECT_EQ(nested.error.code, "duplicate_key");
  EXPECT_EQ(nested.error.field, "safety.epsilon");
  // The same key in sibling objects is not a duplicate.
  EXPECT_TRUE(ParseBody(R"({"rows": [{"s": 1}, {"s": 2}], "x": {"s": 3}})").ok());
}

// Regression (issue 14): a body with a 0xFF byte made the parse error's message (which quotes the
// last token) un-serializable, and the server aborted. The error must render as valid JSON.
TEST(ParseBody, InvalidUtf8IsAnErrorThatStillSerializes) {
  for (const std::string& body : {std::string("{\"a\": \"\xff\"}"), std::string("{\"\xff\": 1}"),
                                  std::string("\xff"), std::string("{\"a\": \"\xc3\"}")}) {
    auto r = ParseBody(body);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error.code, "invalid_json");
    const ApiResponse resp = r.error.ToResponse("rid");
    EXPECT_TRUE(nlohmann::json::accept(resp.body)) << resp.body;
  }
}

TEST(Fields, StringsFollowTheIdentifierRules) {
  std::optional<std::string> v;
  EXPECT_TRUE(OptionalString({{"s",
                               "rat\xe2\x80\xae"
                               "70"}},
                             "s", 10, &v));
  EXPECT_TRUE(OptionalString({{"s", "\xe2\x80\x8b"}}, "s", 10, &v));
  EXPECT_TRUE(OptionalString({{"s", "a\xc2\x85"}}, "s", 10, &v));
  // Ten 2-byte characters are 20 bytes and within a 10-character limit.
  EXPECT_FALSE(OptionalString({{"s",
                                "\xc3\xbc\xc3\xbc\xc3\xbc\xc3\xbc\xc3\xbc\xc3\xbc\xc3\xbc"
                                "\xc3\xbc\xc3\xbc\xc3\xbc"}},
                              "s", 10, &v));
}

}  // namespace
}  // namespace safetune::api
