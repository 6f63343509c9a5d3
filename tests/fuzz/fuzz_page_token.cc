// fuzz_page_token: the page-token decoder of the list routes (server/api/page_token.h), whose
// input is the client's page_token query parameter.
//
// The input's first byte picks the list kind: 's', 'o' or 'g' as such, any other byte one of them
// (modulo 3); the rest is the token text.
//
// Invariants (a violation aborts):
//   - an accepted token carries a position >= 0, and it is exactly what EncodePageToken writes
//     for that position (up to the case of the hex digits): the decoder is the encoder's inverse;
//   - a token is never accepted for another kind;
//   - the first 8 bytes of the input, as a position, round-trip through Encode and Parse.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <optional>
#include <string>
#include <string_view>

#include "server/api/page_token.h"

namespace {

[[noreturn]] void Fail(const char* what, std::string_view token) {
  std::fprintf(stderr, "fuzz_page_token invariant violated: %s\n  token: '%.*s'\n", what,
               static_cast<int>(token.size()), token.data());
  std::abort();
}

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) {
    if (c >= 'A' && c <= 'F') c = static_cast<char>(c - 'A' + 'a');
  }
  return out;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static constexpr char kKinds[] = {'s', 'o', 'g'};
  const char first = static_cast<char>(data[0]);
  const char kind = first == 's' || first == 'o' || first == 'g' ? first : kKinds[data[0] % 3];
  const std::string_view token(reinterpret_cast<const char*>(data + 1), size - 1);

  const std::optional<std::int64_t> pos = safetune::api::ParsePageToken(token, kind);
  if (pos) {
    if (*pos < 0) Fail("a negative position", token);
    if (safetune::api::EncodePageToken(kind, *pos) != Lower(token)) {
      Fail("an accepted token that the encoder would not write", token);
    }
    for (char other : kKinds) {
      if (other != kind && safetune::api::ParsePageToken(token, other)) {
        Fail("a token accepted for two kinds", token);
      }
    }
  }

  std::uint64_t bits = 0;
  std::memcpy(&bits, data + 1, std::min<std::size_t>(size - 1, sizeof(bits)));
  const auto position = static_cast<std::int64_t>(
      bits & static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()));
  const std::string encoded = safetune::api::EncodePageToken(kind, position);
  if (safetune::api::ParsePageToken(encoded, kind) != position)
    Fail("a round trip failed", encoded);
  return 0;
}
