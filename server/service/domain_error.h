// DomainError: why a service could not do what a request asked, in the domain's terms.
//
// Services (session_service.h, ask_service.h) return Expected<T, DomainError>; they never speak
// HTTP. The route layer maps `kind` to a status (server/api/request_params.h, ToApiError):
//   kMalformed 400, kInvalid 422, kNotFound 404, kConflict 409, kTooLarge 413,
//   kUnavailable 503, kInternal 500.
// `code` is the stable machine-readable code of the API's error shape (append only), `field` the
// request member at fault, `details` optional machine-readable detail.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "models/model_type.h"

namespace safetune::service {

struct DomainError {
  enum class Kind {
    kMalformed,
    kInvalid,
    kNotFound,
    kConflict,
    kTooLarge,
    kUnavailable,
    kInternal,
  };
  Kind kind = Kind::kInternal;
  std::string code;
  std::string message;
  std::string field;
  nlohmann::json details = nullptr;
  int retry_after_seconds = 0;  // > 0: the condition may clear; retry after this long

  static DomainError Malformed(std::string code, std::string message, std::string field = "");
  // Code "invalid_value" unless given.
  static DomainError Invalid(std::string message, std::string field, std::string code = "");
  static DomainError NotFound(std::string message, std::string code = "");
  static DomainError Conflict(std::string code, std::string message, std::string field = "");
  static DomainError TooLarge(std::string code, std::string message, std::string field = "");
  static DomainError Unavailable(std::string code, std::string message, std::string field = "",
                                 int retry_after_seconds = 0);
  // A defect of the server: the message is generic, the detail goes to the log only.
  static DomainError Internal();
  // A model type's validation error: "<field> <message>", malformed (400) or invalid (422).
  static DomainError FromField(const FieldError& error);
};

}  // namespace safetune::service
