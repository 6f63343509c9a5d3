// Page tokens: what EncodePageToken writes, ParsePageToken reads back, and nothing else.
#include "server/api/page_token.h"

#include <limits>

#include <gtest/gtest.h>

namespace safetune::api {
namespace {

TEST(PageTokenTest, EncodesLowercaseHexOfKindAndPosition) {
  EXPECT_EQ(EncodePageToken('s', 42), "733a3432");  // "s:42"
  EXPECT_EQ(EncodePageToken('o', 0), "6f3a30");     // "o:0"
}

TEST(PageTokenTest, RoundTripsEveryKindAndPosition) {
  for (char kind : {'s', 'o', 'g'}) {
    for (std::int64_t pos : {std::int64_t{0}, std::int64_t{1}, std::int64_t{9}, std::int64_t{10},
                             std::int64_t{123456789}, std::numeric_limits<std::int64_t>::max()}) {
      EXPECT_EQ(ParsePageToken(EncodePageToken(kind, pos), kind), pos) << kind << pos;
    }
  }
}

TEST(PageTokenTest, AcceptsUppercaseHexDigits) { EXPECT_EQ(ParsePageToken("733A3432", 's'), 42); }

TEST(PageTokenTest, RejectsTokensThisServerDidNotIssue) {
  const std::string s42 = EncodePageToken('s', 42);
  for (const std::string& bad : {
           std::string("733a343"),   // odd length
           std::string("zz3a3432"),  // not hex
           std::string("733a"),      // no position
           std::string("7334"),      // no ':'
           std::string("733b3432"),  // ';' instead of ':'
           std::string("733a3478"),  // "s:4x"
           std::string("733a2d31"),  // "s:-1"
           std::string(66, '3'),     // longer than any token
           // Found by fuzz_page_token (regressions):
           std::string("733a3032"),  // "s:02": a leading zero, never written
           std::string("733a3030"),  // "s:00"
           std::string("733a39323233333732303336383534373735383038"),    // INT64_MAX + 1
           std::string("733a39323233333732303336383534373735383039"),    // INT64_MAX + 2
           std::string("733a3939393939393939393939393939393939393939"),  // 20 nines
           std::string("733a 4"),  // sscanf took " 4" for 0x04
           std::string("733a+4"),  // and "+4" for 0x04
       }) {
    EXPECT_EQ(ParsePageToken(bad, 's'), std::nullopt) << bad;
  }
  EXPECT_EQ(ParsePageToken(s42, 'o'), std::nullopt) << "a sessions token is no observations token";
}

TEST(PageTokenTest, DecodeReadsTheQueryParameter) {
  RouteParams params;
  EXPECT_EQ(DecodePageToken(params, 's'), 0) << "absent: the first page";
  params.query["page_token"] = "";
  EXPECT_EQ(DecodePageToken(params, 's'), 0) << "empty: the first page";
  params.query["page_token"] = EncodePageToken('s', 42);
  EXPECT_EQ(DecodePageToken(params, 's'), 42);
  params.query["page_token"] = "nope";
  try {
    DecodePageToken(params, 's');
    ADD_FAILURE() << "no ApiError";
  } catch (const ApiError& e) {
    EXPECT_EQ(e.status, 400);
    EXPECT_EQ(e.code, "invalid_page_token");
    EXPECT_EQ(e.field, "page_token");
  }
}

}  // namespace
}  // namespace safetune::api
