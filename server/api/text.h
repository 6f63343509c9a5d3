// Text rules for what clients send: UTF-8 validity, and the identifier rules of the contract
// (subject ids, names): no C0/C1 controls, no bidirectional overrides, not invisible-only,
// length counted in code points.
//
//   if (!IsValidUtf8(target)) reject 400 invalid_encoding;
//   if (auto why = CheckIdentifierText(s, 128)) reject 422 with *why;
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace safetune::api {

// Well-formed UTF-8 (RFC 3629): no overlong forms, no surrogates, nothing above U+10FFFF.
bool IsValidUtf8(std::string_view s);

// The code points of well-formed UTF-8; std::nullopt when it is not.
std::optional<std::vector<char32_t>> DecodeUtf8(std::string_view s);

// Why `s` is not an acceptable identifier of 1 to `max_code_points` code points, or std::nullopt.
// The reason reads after the field name: "must not contain control characters".
std::optional<std::string> CheckIdentifierText(std::string_view s, std::size_t max_code_points);

}  // namespace safetune::api
