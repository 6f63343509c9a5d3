// Randomness, hashing and constant-time comparison for tokens and idempotency (OpenSSL libcrypto).
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace safetune::service {

using Digest = std::vector<unsigned char>;  // 32 bytes

// `bytes` bytes from the OS CSPRNG (RAND_bytes), as lowercase hex. Throws std::runtime_error
// if the generator fails (never silently weaker randomness).
std::string RandomHex(int bytes);
Digest Sha256(std::string_view data);
std::string ToHex(const Digest& d);
// The value of one hex digit (either case), -1 for anything else.
int HexDigitValue(char c);
bool ConstantTimeEquals(const Digest& a, const Digest& b);

// A bearer token: "st_<token_id>_<secret>", token_id 64 random bits (public, the lookup key),
// secret 256 random bits (only its SHA-256 is stored).
struct IssuedToken {
  std::string token;  // shown once to the user
  std::string token_id;
  Digest secret_sha256;
};
IssuedToken IssueToken();

struct ParsedToken {
  std::string token_id;
  Digest secret_sha256;
};
// std::nullopt when the text is not of the token's shape.
std::optional<ParsedToken> ParseToken(std::string_view token);

}  // namespace safetune::service
