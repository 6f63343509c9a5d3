#include "server/service/crypto.h"

#include <set>

#include <gtest/gtest.h>

namespace safetune::service {
namespace {

TEST(Crypto, Sha256MatchesTheKnownVector) {
  EXPECT_EQ(ToHex(Sha256("abc")),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(Crypto, TokensAreRandomParseableAndStoredOnlyAsAHash) {
  std::set<std::string> seen;
  for (int i = 0; i < 100; ++i) {
    IssuedToken t = IssueToken();
    EXPECT_TRUE(seen.insert(t.token).second);
    auto parsed = ParseToken(t.token);
    ASSERT_TRUE(parsed);
    EXPECT_EQ(parsed->token_id, t.token_id);
    EXPECT_TRUE(ConstantTimeEquals(parsed->secret_sha256, t.secret_sha256));
    EXPECT_EQ(t.token.find(ToHex(t.secret_sha256)), std::string::npos);
  }
  // 256-bit secret + 64-bit id, hex: "st_" + 16 + "_" + 64
  EXPECT_EQ(IssueToken().token.size(), 3u + 16u + 1u + 64u);
}

TEST(Crypto, ParseRejectsMalformedTokens) {
  IssuedToken t = IssueToken();
  EXPECT_FALSE(ParseToken(""));
  EXPECT_FALSE(ParseToken(t.token.substr(1)));
  EXPECT_FALSE(ParseToken(t.token + "0"));
  std::string upper = t.token;
  upper[10] = 'G';
  EXPECT_FALSE(ParseToken(upper));
  EXPECT_FALSE(ConstantTimeEquals(Sha256("a"), Sha256("b")));
  EXPECT_FALSE(ConstantTimeEquals(Sha256("a"), Digest(3, 0)));
}

}  // namespace
}  // namespace safetune::service
