// The engine's one way to report why a Read/Validate call failed: `return Fail(why, "...")`.
// Engine functions that can fail on their input return false (or std::nullopt) and, when the
// caller passed a non-null `why`, say why in it; see docs/style.md (error results).
#pragma once

#include <string>
#include <utility>

namespace safetune {

// Sets *why to `message` when `why` is not null; returns false, so a check reads
// `if (bad) return Fail(why, "...");`.
inline bool Fail(std::string* why, std::string message) {
  if (why != nullptr) *why = std::move(message);
  return false;
}

}  // namespace safetune
