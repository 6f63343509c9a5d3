#include "server/api/scope.h"

namespace safetune::api {

const char* ToString(Scope s) {
  switch (s) {
    case Scope::kRead: return "read";
    case Scope::kClinician: return "clinician";
    case Scope::kAdmin: return "admin";
  }
  return "unknown";
}

std::optional<Scope> ParseScope(std::string_view text) {
  for (Scope s : {Scope::kRead, Scope::kClinician, Scope::kAdmin}) {
    if (text == ToString(s)) return s;
  }
  return std::nullopt;
}

}  // namespace safetune::api
