// The parts of a request every route reads the same way, written once: the body's media type
// and JSON, the query string's allowed keys, pagination, the Idempotency-Key header, and the
// mapping of a service's DomainError to the API's error shape.
//
// The route layer's one error style: a route raises ApiError (api_types.h) and Api::Handle
// renders it. Everything here throws ApiError for what the request got wrong; Unwrap() turns a
// service's Expected<T, DomainError> into its value or that ApiError.
//
//   RejectUnknownQuery(call.params, {"page_size", "page_token"});
//   const PageRequest page = ReadPage(call.params, 'o', limits);
//   std::vector<Row> rows = Unwrap(service.List(..., page.after, page.size + 1));
//   return PageResponse(std::move(rows), page, 'o', [](const Row& r) { return r.seq; }, render);
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/api/api_types.h"
#include "server/api/router.h"
#include "server/service/expected.h"

namespace safetune::api {

// The media type of a Content-Type value, lower case, without parameters ("" when absent).
std::string MediaType(const std::string& content_type);
bool IsJsonContentType(const std::string& content_type);
bool IsCsvContentType(const std::string& content_type);

// The body as a JSON object (json_input.h ParseBody), or its ApiError.
nlohmann::json DecodeBody(const ApiRequest& request);

// 400 unknown_parameter for a query key not in `allowed`.
void RejectUnknownQuery(const RouteParams& params, const std::vector<std::string>& allowed);

// The Idempotency-Key header: empty when absent; otherwise 1 to 128 visible ASCII characters, or
// 400 invalid_idempotency_key.
std::string IdempotencyKey(const ApiRequest& request);

// page_size (default and maximum from the options) and page_token of a list route.
struct PageLimits {
  int default_size = 50;
  int max_size = 200;
};
struct PageRequest {
  int size = 0;
  std::int64_t after = 0;  // the position the page starts after (0: the first page)
};
// 400 invalid_argument (page_size) or invalid_page_token.
PageRequest ReadPage(const RouteParams& params, char kind, const PageLimits& limits);

// A boolean query parameter: false when absent; "true" or "false", or 400 invalid_argument.
bool BoolQuery(const RouteParams& params, const std::string& name);

// {"items": [...], "next_page_token": token | null} from `rows` fetched with limit
// page.size + 1: the extra row only says that there is a next page.
template <typename Row>
ApiResponse PageResponse(std::vector<Row> rows, const PageRequest& page, char kind,
                         const std::function<std::int64_t(const Row&)>& position,
                         const std::function<nlohmann::json(const Row&)>& render);
nlohmann::json PageBody(nlohmann::json items, bool more, char kind, std::int64_t last_position);

// The API error of a service's domain error (DomainError::Kind -> HTTP status, Retry-After).
ApiError ToApiError(const service::DomainError& error);
// The route layer's one error style: raise `error` (Api::Handle renders it).
inline void ThrowIf(const std::optional<ApiError>& error) {
  if (error) throw *error;
}
template <typename T>
T Unwrap(service::Expected<T> result) {
  if (!result) throw ToApiError(result.error());
  return std::move(*result);
}
// A DTO's decoding error is already the API's.
template <typename T>
T Unwrap(service::Expected<T, ApiError> result) {
  if (!result) throw result.error();
  return std::move(*result);
}
inline void Unwrap(service::Expected<void> result) {
  if (!result) throw ToApiError(result.error());
}

template <typename Row>
ApiResponse PageResponse(std::vector<Row> rows, const PageRequest& page, char kind,
                         const std::function<std::int64_t(const Row&)>& position,
                         const std::function<nlohmann::json(const Row&)>& render) {
  const bool more = static_cast<int>(rows.size()) > page.size;
  if (more) rows.pop_back();
  nlohmann::json items = nlohmann::json::array();
  for (const Row& r : rows) items.push_back(render(r));
  return ApiResponse::Json(
      200, PageBody(std::move(items), more, kind, more ? position(rows.back()) : 0));
}

}  // namespace safetune::api
