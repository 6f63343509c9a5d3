#include "server/api/request_params.h"

#include <algorithm>
#include <cctype>

#include "server/api/json_input.h"
#include "server/api/page_token.h"

namespace safetune::api {

namespace {
constexpr std::size_t kMaxIdempotencyKeyLength = 128;
}  // namespace

std::string MediaType(const std::string& content_type) {
  std::string ct;
  for (char c : content_type) ct.push_back(static_cast<char>(std::tolower(c)));
  const std::string base = ct.substr(0, ct.find(';'));
  std::size_t b = base.find_first_not_of(' ');
  std::size_t e = base.find_last_not_of(' ');
  return b == std::string::npos ? std::string() : base.substr(b, e - b + 1);
}

bool IsJsonContentType(const std::string& content_type) {
  return MediaType(content_type) == "application/json";
}

bool IsCsvContentType(const std::string& content_type) {
  return MediaType(content_type) == "text/csv";
}

nlohmann::json DecodeBody(const ApiRequest& request) {
  Decoded<nlohmann::json> d = ParseBody(request.body);
  if (!d.ok()) throw d.error;
  return *std::move(d.value);
}

void RejectUnknownQuery(const RouteParams& params, const std::vector<std::string>& allowed) {
  for (const auto& [key, value] : params.query) {
    if (std::find(allowed.begin(), allowed.end(), key) == allowed.end()) {
      throw ApiError::BadRequest("unknown_parameter", "unknown query parameter '" + key + "'", key);
    }
  }
}

std::string IdempotencyKey(const ApiRequest& request) {
  const std::string key = request.Header("idempotency-key");
  if (key.empty()) return key;
  bool ok = key.size() <= kMaxIdempotencyKeyLength;
  for (unsigned char c : key) ok = ok && c > 0x20 && c < 0x7f;
  if (!ok) {
    throw ApiError::BadRequest("invalid_idempotency_key",
                               "Idempotency-Key must be 1 to 128 visible ASCII characters",
                               "Idempotency-Key");
  }
  return key;
}

PageRequest ReadPage(const RouteParams& params, char kind, const PageLimits& limits) {
  PageRequest page;
  page.size = limits.default_size;
  if (auto it = params.query.find("page_size"); it != params.query.end()) {
    const std::string& s = it->second;
    int n = 0;
    bool ok = !s.empty() && s.size() <= 4;
    for (char c : s) {
      ok = ok && c >= '0' && c <= '9';
      if (ok) n = n * 10 + (c - '0');
    }
    if (!ok || n < 1 || n > limits.max_size) {
      throw ApiError::BadRequest(
          "invalid_argument",
          "page_size must be an integer in [1, " + std::to_string(limits.max_size) + "]",
          "page_size");
    }
    page.size = n;
  }
  page.after = DecodePageToken(params, kind);
  return page;
}

bool BoolQuery(const RouteParams& params, const std::string& name) {
  const auto it = params.query.find(name);
  if (it == params.query.end() || it->second == "false") return false;
  if (it->second == "true") return true;
  throw ApiError::BadRequest("invalid_argument", name + " must be true or false", name);
}

nlohmann::json PageBody(nlohmann::json items, bool more, char kind, std::int64_t last_position) {
  return {{"items", std::move(items)},
          {"next_page_token",
           more ? nlohmann::json(EncodePageToken(kind, last_position)) : nlohmann::json(nullptr)}};
}

ApiError ToApiError(const service::DomainError& e) {
  using K = service::DomainError::Kind;
  int status = 500;
  switch (e.kind) {
    case K::kMalformed: status = 400; break;
    case K::kInvalid: status = 422; break;
    case K::kNotFound: status = 404; break;
    case K::kConflict: status = 409; break;
    case K::kTooLarge: status = 413; break;
    case K::kUnavailable: status = 503; break;
    case K::kInternal: status = 500; break;
  }
  ApiError a{status, e.code, e.message, e.field, {}};
  a.details = e.details;
  if (e.retry_after_seconds > 0) {
    a.headers.push_back({"Retry-After", std::to_string(e.retry_after_seconds)});
  }
  return a;
}

}  // namespace safetune::api
