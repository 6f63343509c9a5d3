#include "server/api/page_token.h"

#include <cstdio>
#include <limits>

#include "server/service/crypto.h"

namespace safetune::api {

std::string EncodePageToken(char kind, std::int64_t position) {
  const std::string raw = std::string(1, kind) + ":" + std::to_string(position);
  return service::ToHex(service::Digest(raw.begin(), raw.end()));
}

std::optional<std::int64_t> ParsePageToken(std::string_view token, char kind) {
  const std::string hex(token);
  if (hex.size() % 2 != 0 || hex.size() > 64) return std::nullopt;
  std::string raw;
  for (std::size_t i = 0; i < hex.size(); i += 2) {
    unsigned int byte = 0;
    if (std::sscanf(hex.substr(i, 2).c_str(), "%2x", &byte) != 1) return std::nullopt;
    raw.push_back(static_cast<char>(byte));
  }
  if (raw.size() < 3 || raw[0] != kind || raw[1] != ':') return std::nullopt;
  std::int64_t pos = 0;
  for (std::size_t i = 2; i < raw.size(); ++i) {
    if (raw[i] < '0' || raw[i] > '9' || pos > std::numeric_limits<std::int64_t>::max() / 10)
      return std::nullopt;
    pos = pos * 10 + (raw[i] - '0');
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
