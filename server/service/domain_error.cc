#include "server/service/domain_error.h"

#include <utility>

namespace safetune::service {

namespace {
DomainError Make(DomainError::Kind kind, std::string code, std::string message, std::string field) {
  DomainError e;
  e.kind = kind;
  e.code = std::move(code);
  e.message = std::move(message);
  e.field = std::move(field);
  return e;
}
}  // namespace

DomainError DomainError::Malformed(std::string code, std::string message, std::string field) {
  return Make(Kind::kMalformed, std::move(code), std::move(message), std::move(field));
}

DomainError DomainError::Invalid(std::string message, std::string field, std::string code) {
  return Make(Kind::kInvalid, code.empty() ? std::string("invalid_value") : std::move(code),
              std::move(message), std::move(field));
}

DomainError DomainError::NotFound(std::string message, std::string code) {
  return Make(Kind::kNotFound, code.empty() ? std::string("not_found") : std::move(code),
              std::move(message), "");
}

DomainError DomainError::Conflict(std::string code, std::string message, std::string field) {
  return Make(Kind::kConflict, std::move(code), std::move(message), std::move(field));
}

DomainError DomainError::TooLarge(std::string code, std::string message, std::string field) {
  return Make(Kind::kTooLarge, std::move(code), std::move(message), std::move(field));
}

DomainError DomainError::Unavailable(std::string code, std::string message, std::string field,
                                     int retry_after_seconds) {
  DomainError e = Make(Kind::kUnavailable, std::move(code), std::move(message), std::move(field));
  e.retry_after_seconds = retry_after_seconds;
  return e;
}

DomainError DomainError::Internal() {
  return Make(Kind::kInternal, "internal", "internal error (see the server log)", "");
}

DomainError DomainError::FromField(const FieldError& fe) {
  if (fe.kind == FieldError::Kind::kMalformed) {
    return Malformed(fe.code.empty() ? "invalid_argument" : fe.code, fe.field + " " + fe.message,
                     fe.field);
  }
  return Invalid(fe.field + " " + fe.message, fe.field, fe.code);
}

}  // namespace safetune::service
