// Transport-neutral request and response types, and the API's error model.
//
// The HTTP layer converts Beast messages to ApiRequest and ApiResponse back; handlers never see
// sockets, so they are tested directly. Every error body has the one shape
//   {"error": {"code": "invalid_argument", "message": "...", "field": "safety.epsilon",
//              "request_id": "..."}}
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

namespace safetune::api {

struct ApiRequest {
  std::string method;                          // "GET", "POST", ...
  std::string target;                          // path and query, e.g. "/v1/sessions?subject=r1"
  std::map<std::string, std::string> headers;  // lower-case names
  std::string body;
  std::string request_id;
  // The client's address ("127.0.0.1" or "::1", no port), set by the HTTP layer; empty in tests
  // that build requests by hand. Per-address limits key on it.
  std::string peer_address;

  // Header value or empty.
  std::string Header(const std::string& lower_name) const;
};

struct ApiResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
  // The authenticated principal's id, 0 when the request was not authenticated (for the access
  // log; never sent to the client).
  std::int64_t principal_id = 0;

  // Serializes `body`; invalid UTF-8 in any string is replaced by U+FFFD, so echoing a client's
  // bytes in a message can never throw.
  static ApiResponse Json(int status, const nlohmann::json& body);
};

// Stable, machine-readable error codes (append only).
struct ApiError {
  int status = 400;
  std::string code;
  std::string message;
  std::string field;  // empty when not about one field
  std::vector<std::pair<std::string, std::string>> headers;
  // Optional machine-readable detail rendered as error.details (null: absent).
  nlohmann::json details = nullptr;

  static ApiError BadRequest(std::string code, std::string message, std::string field = "");
  static ApiError Unprocessable(std::string message, std::string field);
  static ApiError NotFound(std::string message);
  static ApiError Conflict(std::string code, std::string message, std::string field = "");
  static ApiError Unauthorized(std::string message);
  static ApiError Unavailable(std::string message, int retry_after_seconds);

  ApiResponse ToResponse(const std::string& request_id) const;
};

}  // namespace safetune::api
