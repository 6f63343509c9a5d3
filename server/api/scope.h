// Token scopes: what a bearer token may do. Each route names the scope it needs (Api::AddRoute);
// scopes are ordered, so a token satisfies every route that needs its scope or a lower one.
//
//   read       GET (and HEAD) only: sessions, observations, suggestions, posterior, model types
//   clinician  read, plus creating and changing sessions, observations and suggestions
//   admin      everything, including batch replays
#pragma once

#include <optional>
#include <string>
#include <string_view>

namespace safetune::api {

enum class Scope { kRead = 0, kClinician = 1, kAdmin = 2 };

// "read" | "clinician" | "admin"
const char* ToString(Scope s);
// std::nullopt for anything but the three names above (exact, lower case).
std::optional<Scope> ParseScope(std::string_view text);
// True when a token of scope `held` may call a route that needs `needed`.
inline bool Satisfies(Scope held, Scope needed) {
  return static_cast<int>(held) >= static_cast<int>(needed);
}

}  // namespace safetune::api
