#include "server/api/text.h"

#include <gtest/gtest.h>

namespace safetune::api {
namespace {

TEST(Utf8, AcceptsWellFormedAndRejectsEveryMalformedClass) {
  EXPECT_TRUE(IsValidUtf8(""));
  EXPECT_TRUE(IsValidUtf8("/v1/sessions?subject=rat-07"));
  EXPECT_TRUE(IsValidUtf8("Ratte M\xc3\xbcller \xe2\x82\xac \xf0\x9f\x90\x80"));
  EXPECT_FALSE(IsValidUtf8("/\xff"));             // never valid
  EXPECT_FALSE(IsValidUtf8("\x80"));              // lone continuation
  EXPECT_FALSE(IsValidUtf8("\xc3"));              // truncated
  EXPECT_FALSE(IsValidUtf8("\xc0\xaf"));          // overlong '/'
  EXPECT_FALSE(IsValidUtf8("\xe0\x80\xaf"));      // overlong, 3 bytes
  EXPECT_FALSE(IsValidUtf8("\xed\xa0\x80"));      // a UTF-16 surrogate
  EXPECT_FALSE(IsValidUtf8("\xf4\x90\x80\x80"));  // above U+10FFFF
  EXPECT_FALSE(IsValidUtf8("\xe2\x82"));          // truncated at the end
  EXPECT_FALSE(IsValidUtf8("a\xe2(\xa1"));        // bad continuation
}

TEST(Utf8, DecodesCodePoints) {
  const auto cps = DecodeUtf8("a\xc3\xbc\xe2\x82\xac\xf0\x9f\x90\x80");
  ASSERT_TRUE(cps);
  EXPECT_EQ(*cps, (std::vector<char32_t>{U'a', 0xfc, 0x20ac, 0x1f400}));
}

TEST(IdentifierText, LengthIsCountedInCodePoints) {
  std::string four_byte_chars;
  for (int i = 0; i < 128; ++i) four_byte_chars += "\xf0\x9f\x90\x80";  // 512 bytes, 128 chars
  EXPECT_FALSE(CheckIdentifierText(four_byte_chars, 128));
  EXPECT_TRUE(CheckIdentifierText(four_byte_chars + "a", 128));
  EXPECT_TRUE(CheckIdentifierText("", 128));
}

TEST(IdentifierText, RejectsControlsBidiOverridesAndInvisibleOnly) {
  EXPECT_FALSE(CheckIdentifierText("ARN052", 128));
  EXPECT_FALSE(CheckIdentifierText("rat 07 (left STN)", 128));
  EXPECT_FALSE(CheckIdentifierText("Ratte M\xc3\xbcller", 128));
  EXPECT_EQ(*CheckIdentifierText("a\x01z", 128), "must not contain control characters");
  EXPECT_EQ(*CheckIdentifierText("a\x7fz", 128), "must not contain control characters");
  EXPECT_EQ(*CheckIdentifierText("a\xc2\x85z", 128), "must not contain control characters");  // NEL
  EXPECT_EQ(*CheckIdentifierText("a\xc2\x9bz", 128), "must not contain control characters");  // CSI
  EXPECT_EQ(*CheckIdentifierText("rat\xe2\x80\xae"
                                 "70",
                                 128),  // RLO
            "must not contain bidirectional control characters");
  EXPECT_EQ(*CheckIdentifierText("rat\xe2\x81\xa6x", 128),  // LRI
            "must not contain bidirectional control characters");
  EXPECT_EQ(*CheckIdentifierText(" ", 128), "must contain a visible character");
  EXPECT_EQ(*CheckIdentifierText("\xe2\x80\x8b\xe2\x80\x8b", 128),  // zero-width spaces
            "must contain a visible character");
  EXPECT_EQ(*CheckIdentifierText("\xef\xbb\xbf\xc2\xa0", 128), "must contain a visible character");
  EXPECT_EQ(*CheckIdentifierText("\xff", 128), "must be valid UTF-8");
}

}  // namespace
}  // namespace safetune::api
