#include "server/api/api_types.h"

namespace safetune::api {

std::string ApiRequest::Header(const std::string& lower_name) const {
  auto it = headers.find(lower_name);
  return it == headers.end() ? std::string() : it->second;
}

ApiResponse ApiResponse::Json(int status, const nlohmann::json& body) {
  ApiResponse r;
  r.status = status;
  r.body = body.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  return r;
}

ApiError ApiError::BadRequest(std::string code, std::string message, std::string field) {
  return {400, std::move(code), std::move(message), std::move(field), {}};
}
ApiError ApiError::Unprocessable(std::string message, std::string field) {
  return {422, "invalid_value", std::move(message), std::move(field), {}};
}
ApiError ApiError::NotFound(std::string message) {
  return {404, "not_found", std::move(message), "", {}};
}
ApiError ApiError::Conflict(std::string code, std::string message, std::string field) {
  return {409, std::move(code), std::move(message), std::move(field), {}};
}
ApiError ApiError::Unauthorized(std::string message) {
  return {401, "unauthenticated", std::move(message), "", {{"WWW-Authenticate", "Bearer"}}};
}
ApiError ApiError::Unavailable(std::string message, int retry_after_seconds) {
  return {503,
          "unavailable",
          std::move(message),
          "",
          {{"Retry-After", std::to_string(retry_after_seconds)}}};
}

ApiResponse ApiError::ToResponse(const std::string& request_id) const {
  nlohmann::json e = {{"code", code}, {"message", message}};
  if (!field.empty()) e["field"] = field;
  if (!details.is_null()) e["details"] = details;
  if (!request_id.empty()) e["request_id"] = request_id;
  ApiResponse r = ApiResponse::Json(status, {{"error", e}});
  r.headers = headers;
  return r;
}

}  // namespace safetune::api
