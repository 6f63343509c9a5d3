#include "server/api/json_input.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <utility>

#include "server/api/text.h"

namespace safetune::api {

namespace {

using DomParser = nlohmann::detail::json_sax_dom_parser<nlohmann::json>;

// The DOM builder with two checks that must happen while parsing, not after: a depth limit
// (so hostile nesting is refused after kMaxJsonDepth levels, before it costs memory or stack)
// and duplicate keys (nlohmann keeps the last one silently). sax_parse() dispatches statically,
// so these members hide DomParser's. Returning false stops the parser at once.
class CheckedDomParser : public DomParser {
 public:
  explicit CheckedDomParser(nlohmann::json& root) : DomParser(root, /*allow_exceptions=*/true) {}

  bool start_object(std::size_t len) {
    if (!Enter()) return false;
    keys_.emplace_back();
    return DomParser::start_object(len);
  }
  bool end_object() {
    keys_.pop_back();
    path_.pop_back();
    return DomParser::end_object();
  }
  bool start_array(std::size_t len) {
    if (!Enter()) return false;
    return DomParser::start_array(len);
  }
  bool end_array() {
    path_.pop_back();
    return DomParser::end_array();
  }
  bool key(std::string& k) {
    if (!keys_.back().insert(k).second) {
      path_.back() = k;
      error_ = ApiError::BadRequest("duplicate_key",
                                    "the key '" + k + "' appears twice in one object", Path());
      return false;
    }
    path_.back() = k;
    return DomParser::key(k);
  }

  const std::optional<ApiError>& error() const { return error_; }

 private:
  bool Enter() {
    if (static_cast<int>(path_.size()) >= kMaxJsonDepth) {
      error_ = ApiError::BadRequest("json_too_deep", "the request body nests deeper than " +
                                                         std::to_string(kMaxJsonDepth) + " levels");
      return false;
    }
    path_.emplace_back();
    return true;
  }
  // The dotted path of the current key (array elements are not indexed here).
  std::string Path() const {
    std::string p;
    for (const std::string& k : path_) {
      if (k.empty()) continue;
      p += (p.empty() ? "" : ".") + k;
    }
    return p;
  }

  std::vector<std::set<std::string>> keys_;
  std::vector<std::string> path_;  // one entry per open container: its current key, or ""
  std::optional<ApiError> error_;
};

// Search for a non-finite number, with an explicit stack; returns its path. (The parser already
// refuses overflowing literals; this guards documents built by other means.)
std::optional<std::string> FindNonFinite(const nlohmann::json& root) {
  std::vector<std::pair<const nlohmann::json*, std::string>> todo = {{&root, ""}};
  while (!todo.empty()) {
    auto [j, path] = std::move(todo.back());
    todo.pop_back();
    if (j->is_number_float() && !std::isfinite(j->get<double>())) return path.empty() ? "$" : path;
    if (j->is_object()) {
      for (auto it = j->begin(); it != j->end(); ++it) {
        todo.emplace_back(&it.value(), path.empty() ? it.key() : path + "." + it.key());
      }
    } else if (j->is_array()) {
      for (std::size_t i = 0; i < j->size(); ++i) {
        todo.emplace_back(&(*j)[i], path + "[" + std::to_string(i) + "]");
      }
    }
  }
  return std::nullopt;
}

}  // namespace

Decoded<nlohmann::json> ParseBody(const std::string& body) {
  Decoded<nlohmann::json> out;
  nlohmann::json j;
  CheckedDomParser sax(j);
  try {
    const bool complete = nlohmann::json::sax_parse(body, &sax);
    if (sax.error()) {
      out.error = *sax.error();
      return out;
    }
    if (!complete) {
      out.error = ApiError::BadRequest("invalid_json", "the request body is not valid JSON");
      return out;
    }
  } catch (const nlohmann::json::parse_error& e) {
    // e.what() names the byte offset and the token; it never echoes more than the token.
    std::string what = e.what();
    if (const auto pos = what.find("parse error"); pos != std::string::npos)
      what = what.substr(pos);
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
  if (auto path = FindNonFinite(j)) {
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
  if (std::optional<std::string> why = CheckIdentifierText(s, max_len)) {
    return ApiError::Unprocessable("'" + key + "' " + *why, key);
  }
  *out = s;
  return std::nullopt;
}

std::optional<ApiError> OptionalInteger(const nlohmann::json& object, const std::string& key,
                                        long long lo, long long hi, std::optional<long long>* out) {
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
    return ApiError::Unprocessable(
        "'" + key + "' must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]", key);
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
