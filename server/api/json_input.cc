#include "server/api/json_input.h"

#include <algorithm>
#include <cmath>

namespace safetune::api {

namespace {

// Depth-first search for a non-finite number; returns its path.
std::optional<std::string> FindNonFinite(const nlohmann::json& j, const std::string& path) {
  if (j.is_number_float() && !std::isfinite(j.get<double>())) return path.empty() ? "$" : path;
  if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it) {
      auto found = FindNonFinite(it.value(), path.empty() ? it.key() : path + "." + it.key());
      if (found) return found;
    }
  } else if (j.is_array()) {
    for (std::size_t i = 0; i < j.size(); ++i) {
      auto found = FindNonFinite(j[i], path + "[" + std::to_string(i) + "]");
      if (found) return found;
    }
  }
  return std::nullopt;
}

}  // namespace

Decoded<nlohmann::json> ParseBody(const std::string& body) {
  Decoded<nlohmann::json> out;
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(body);
  } catch (const nlohmann::json::parse_error& e) {
    // e.what() names the byte offset and the token; it never echoes more than the token.
    std::string what = e.what();
    if (const auto pos = what.find("parse error"); pos != std::string::npos) what = what.substr(pos);
    out.error = ApiError::BadRequest("invalid_json", "the request body is not valid JSON: " + what);
    return out;
  } catch (const nlohmann::json::out_of_range&) {
    // 1e999 and friends: the parser refuses numbers that overflow a double.
    out.error = ApiError::BadRequest("non_finite_number",
                                     "numbers must be finite; a literal overflows a double");
    return out;
  } catch (const nlohmann::json::exception&) {
    out.error = ApiError::BadRequest("invalid_json", "the request body is not valid JSON");
    return out;
  }
  if (!j.is_object()) {
    out.error = ApiError::BadRequest("invalid_argument", "the request body must be a JSON object");
    return out;
  }
  if (auto path = FindNonFinite(j, "")) {
    out.error = ApiError::BadRequest("non_finite_number",
                                     "numbers must be finite (no overflowing literals)", *path);
    return out;
  }
  out.value = std::move(j);
  return out;
}

std::optional<ApiError> RejectUnknown(const nlohmann::json& object,
                                      const std::vector<std::string>& allowed,
                                      const std::string& path) {
  for (auto it = object.begin(); it != object.end(); ++it) {
    if (std::find(allowed.begin(), allowed.end(), it.key()) == allowed.end()) {
      return ApiError::BadRequest("unknown_field", "unknown field '" + it.key() + "'",
                                  path.empty() ? it.key() : path + "." + it.key());
    }
  }
  return std::nullopt;
}

std::optional<ApiError> RequireString(const nlohmann::json& object, const std::string& key,
                                      std::size_t max_len, std::string* out) {
  if (!object.contains(key) || object.at(key).is_null()) {
    return ApiError::BadRequest("missing_field", "'" + key + "' is required", key);
  }
  std::optional<std::string> v;
  if (auto e = OptionalString(object, key, max_len, &v)) return e;
  *out = *v;
  return std::nullopt;
}

std::optional<ApiError> OptionalString(const nlohmann::json& object, const std::string& key,
                                       std::size_t max_len, std::optional<std::string>* out) {
  if (!object.contains(key) || object.at(key).is_null()) return std::nullopt;
  const nlohmann::json& v = object.at(key);
  if (!v.is_string()) {
    return ApiError::BadRequest("invalid_type", "'" + key + "' must be a string", key);
  }
  const std::string& s = v.get_ref<const std::string&>();
  if (s.empty() || s.size() > max_len) {
    return ApiError::Unprocessable(
        "'" + key + "' must be 1 to " + std::to_string(max_len) + " characters", key);
  }
  for (unsigned char c : s) {
    if (c < 0x20 || c == 0x7f) {
      return ApiError::Unprocessable("'" + key + "' must not contain control characters", key);
    }
  }
  *out = s;
  return std::nullopt;
}

std::optional<ApiError> OptionalInteger(const nlohmann::json& object, const std::string& key,
                                        long long lo, long long hi,
                                        std::optional<long long>* out) {
  if (!object.contains(key) || object.at(key).is_null()) return std::nullopt;
  const nlohmann::json& v = object.at(key);
  if (!v.is_number_integer()) {
    return ApiError::BadRequest("invalid_type", "'" + key + "' must be an integer", key);
  }
  if (v.is_number_unsigned() && v.get<unsigned long long>() > static_cast<unsigned long long>(hi)) {
    return ApiError::Unprocessable("'" + key + "' is out of range", key);
  }
  const long long x = v.get<long long>();
  if (x < lo || x > hi) {
    return ApiError::Unprocessable("'" + key + "' must be in [" + std::to_string(lo) + ", " +
                                       std::to_string(hi) + "]",
                                   key);
  }
  *out = x;
  return std::nullopt;
}

const nlohmann::json& MemberOrNull(const nlohmann::json& object, const std::string& key) {
  static const nlohmann::json kNull;
  if (!object.is_object() || !object.contains(key)) return kNull;
  return object.at(key);
}

}  // namespace safetune::api
