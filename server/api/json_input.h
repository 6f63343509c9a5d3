// Decoding untrusted JSON request bodies (style.md anti-patterns 5 and 6).
//
// ParseBody() never throws: malformed text is `invalid_json`, a non-object top level is
// `invalid_argument`, and any non-finite number anywhere (1e999 parses to infinity) is
// `non_finite_number` with the JSON path of the value. Nesting deeper than kMaxJsonDepth is
// `json_too_deep` and a key repeated in one object is `duplicate_key`, both found while parsing
// (a SAX handler with an explicit stack: nothing recurses per level of the input). The Field*
// readers use contains()/at() only, so a missing key can never reach nlohmann's const operator[]
// assertion.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/api/api_types.h"

namespace safetune::api {

template <typename T>
struct Decoded {
  std::optional<T> value;
  ApiError error;
  bool ok() const { return value.has_value(); }
};

// Containers nested in a request body, at most (the deepest real body has 4).
inline constexpr int kMaxJsonDepth = 64;

// Parses a JSON object body.
Decoded<nlohmann::json> ParseBody(const std::string& body);

// Unknown members are errors (so typos are not silently ignored).
std::optional<ApiError> RejectUnknown(const nlohmann::json& object,
                                      const std::vector<std::string>& allowed,
                                      const std::string& path = "");

// Required / optional string members of 1 to `max_len` code points, following the identifier
// rules of server/api/text.h (no controls, no bidi overrides, not invisible-only); errors name
// the field.
std::optional<ApiError> RequireString(const nlohmann::json& object, const std::string& key,
                                      std::size_t max_len, std::string* out);
std::optional<ApiError> OptionalString(const nlohmann::json& object, const std::string& key,
                                       std::size_t max_len, std::optional<std::string>* out);
// Optional integer in [lo, hi]; rejects 1.5, "1", true.
std::optional<ApiError> OptionalInteger(const nlohmann::json& object, const std::string& key,
                                        long long lo, long long hi, std::optional<long long>* out);
// The member or null.
const nlohmann::json& MemberOrNull(const nlohmann::json& object, const std::string& key);

}  // namespace safetune::api
