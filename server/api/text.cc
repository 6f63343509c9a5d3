#include "server/api/text.h"

#include <algorithm>

namespace safetune::api {

namespace {

bool IsControl(char32_t c) { return c < 0x20 || (c >= 0x7f && c <= 0x9f); }

// Explicit directional formatting characters (Unicode UAX #9): embeddings, overrides, isolates
// and marks. They reorder what a clinician reads ("Trojan Source").
bool IsBidiControl(char32_t c) {
  return (c >= 0x202a && c <= 0x202e) || (c >= 0x2066 && c <= 0x2069) || c == 0x200e ||
         c == 0x200f || c == 0x061c;
}

// Whitespace and characters that render as nothing: an id made only of these looks empty.
bool IsInvisible(char32_t c) {
  switch (c) {
    case 0x20:
    case 0xa0:
    case 0xad:
    case 0x34f:
    case 0x115f:
    case 0x1160:
    case 0x1680:
    case 0x17b4:
    case 0x17b5:
    case 0x180e:
    case 0x2028:
    case 0x2029:
    case 0x202f:
    case 0x205f:
    case 0x3000:
    case 0x3164:
    case 0xfeff:
    case 0xffa0: return true;
    default: break;
  }
  return (c >= 0x2000 && c <= 0x200f) || (c >= 0x2060 && c <= 0x2064) ||
         (c >= 0xfe00 && c <= 0xfe0f) || (c >= 0xe0000 && c <= 0xe0fff) || IsBidiControl(c);
}

}  // namespace

std::optional<std::vector<char32_t>> DecodeUtf8(std::string_view s) {
  std::vector<char32_t> out;
  out.reserve(s.size());
  std::size_t i = 0;
  while (i < s.size()) {
    const auto b0 = static_cast<unsigned char>(s[i]);
    if (b0 < 0x80) {
      out.push_back(b0);
      ++i;
      continue;
    }
    int len = 0;
    char32_t cp = 0;
    char32_t min = 0;
    if (b0 >= 0xc2 && b0 <= 0xdf) {
      len = 2;
      cp = b0 & 0x1f;
      min = 0x80;
    } else if (b0 >= 0xe0 && b0 <= 0xef) {
      len = 3;
      cp = b0 & 0x0f;
      min = 0x800;
    } else if (b0 >= 0xf0 && b0 <= 0xf4) {
      len = 4;
      cp = b0 & 0x07;
      min = 0x10000;
    } else {
      return std::nullopt;  // a continuation byte, 0xc0/0xc1 (overlong) or 0xf5-0xff
    }
    if (i + static_cast<std::size_t>(len) > s.size()) return std::nullopt;
    for (int k = 1; k < len; ++k) {
      const auto b = static_cast<unsigned char>(s[i + static_cast<std::size_t>(k)]);
      if ((b & 0xc0) != 0x80) return std::nullopt;
      cp = (cp << 6) | (b & 0x3f);
    }
    if (cp < min || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff)) return std::nullopt;
    out.push_back(cp);
    i += static_cast<std::size_t>(len);
  }
  return out;
}

bool IsValidUtf8(std::string_view s) {
  // The ASCII fast path covers nearly every request target.
  if (std::all_of(s.begin(), s.end(), [](char c) { return static_cast<unsigned char>(c) < 0x80; }))
    return true;
  return DecodeUtf8(s).has_value();
}

std::optional<std::string> CheckIdentifierText(std::string_view s, std::size_t max_code_points) {
  const std::optional<std::vector<char32_t>> cps = DecodeUtf8(s);
  if (!cps) return "must be valid UTF-8";
  if (cps->empty() || cps->size() > max_code_points) {
    return "must be 1 to " + std::to_string(max_code_points) + " characters";
  }
  if (std::any_of(cps->begin(), cps->end(), IsControl)) {
    return "must not contain control characters";
  }
  if (std::any_of(cps->begin(), cps->end(), IsBidiControl)) {
    return "must not contain bidirectional control characters";
  }
  if (std::all_of(cps->begin(), cps->end(), IsInvisible)) {
    return "must contain a visible character";
  }
  return std::nullopt;
}

}  // namespace safetune::api
