#include "server/service/crypto.h"

#include <stdexcept>

#include <openssl/crypto.h>
#include <openssl/rand.h>
#include <openssl/sha.h>

namespace safetune::service {

namespace {
constexpr int kTokenIdBytes = 8;
constexpr int kSecretBytes = 32;
bool IsLowerHex(std::string_view s) {
  for (char c : s) {
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  }
  return true;
}
}  // namespace

std::string RandomHex(int bytes) {
  std::vector<unsigned char> buf(static_cast<std::size_t>(bytes));
  if (RAND_bytes(buf.data(), bytes) != 1) {
    throw std::runtime_error("the system random number generator failed");
  }
  return ToHex(buf);
}

Digest Sha256(std::string_view data) {
  Digest d(SHA256_DIGEST_LENGTH);
  SHA256(reinterpret_cast<const unsigned char*>(data.data()), data.size(), d.data());
  return d;
}

std::string ToHex(const Digest& d) {
  static const char* kHex = "0123456789abcdef";
  std::string out;
  out.reserve(d.size() * 2);
  for (unsigned char c : d) {
    out.push_back(kHex[c >> 4]);
    out.push_back(kHex[c & 15]);
  }
  return out;
}

bool ConstantTimeEquals(const Digest& a, const Digest& b) {
  if (a.size() != b.size()) return false;
  return CRYPTO_memcmp(a.data(), b.data(), a.size()) == 0;
}

IssuedToken IssueToken() {
  IssuedToken t;
  t.token_id = RandomHex(kTokenIdBytes);
  const std::string secret = RandomHex(kSecretBytes);
  t.token = "st_" + t.token_id + "_" + secret;
  t.secret_sha256 = Sha256(secret);
  return t;
}

std::optional<ParsedToken> ParseToken(std::string_view token) {
  constexpr std::size_t kIdLen = 2 * kTokenIdBytes;
  constexpr std::size_t kSecretLen = 2 * kSecretBytes;
  if (token.size() != 3 + kIdLen + 1 + kSecretLen || token.substr(0, 3) != "st_" ||
      token[3 + kIdLen] != '_') {
    return std::nullopt;
  }
  const std::string_view id = token.substr(3, kIdLen);
  const std::string_view secret = token.substr(3 + kIdLen + 1);
  if (!IsLowerHex(id) || !IsLowerHex(secret)) return std::nullopt;
  return ParsedToken{std::string(id), Sha256(secret)};
}

int HexDigitValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

}  // namespace safetune::service
