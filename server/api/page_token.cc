#include "server/api/page_token.h"

#include <cassert>
#include <limits>

#include "server/service/crypto.h"

namespace safetune::api {

namespace {

// The value of one hex digit, -1 for anything else.
int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

}  // namespace

std::string EncodePageToken(char kind, std::int64_t position) {
  assert(position >= 0);
  const std::string raw = std::string(1, kind) + ":" + std::to_string(position);
  return service::ToHex(service::Digest(raw.begin(), raw.end()));
}

std::optional<std::int64_t> ParsePageToken(std::string_view token, char kind) {
  // "<kind>:" and at most 19 digits (INT64_MAX has 19) is at most 21 bytes, 42 hex digits.
  if (token.size() % 2 != 0 || token.size() > 64) return std::nullopt;
  std::string raw;
  for (std::size_t i = 0; i < token.size(); i += 2) {
    const int hi = HexValue(token[i]);
    const int lo = HexValue(token[i + 1]);
    if (hi < 0 || lo < 0) return std::nullopt;
    raw.push_back(static_cast<char>(hi * 16 + lo));
  }
  if (raw.size() < 3 || raw[0] != kind || raw[1] != ':') return std::nullopt;
  // std::to_string never writes a leading zero (but "0" itself).
  if (raw[2] == '0' && raw.size() > 3) return std::nullopt;
  constexpr std::int64_t kMax = std::numeric_limits<std::int64_t>::max();
  std::int64_t pos = 0;
  for (std::size_t i = 2; i < raw.size(); ++i) {
    if (raw[i] < '0' || raw[i] > '9') return std::nullopt;
    const int digit = raw[i] - '0';
    if (pos > (kMax - digit) / 10) return std::nullopt;
    pos = pos * 10 + digit;
  }
  return pos;
}

std::int64_t DecodePageToken(const RouteParams& params, char kind) {
  auto it = params.query.find("page_token");
  if (it == params.query.end() || it->second.empty()) return 0;
  std::optional<std::int64_t> pos = ParsePageToken(it->second, kind);
  if (!pos) {
    throw ApiError::BadRequest("invalid_page_token", "page_token is not one this server issued",
                               "page_token");
  }
  return *pos;
}

}  // namespace safetune::api
