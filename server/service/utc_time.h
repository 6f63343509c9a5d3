// Wall-clock timestamps as the API and the database store them: "2026-12-13T07:20:00.123Z"
// (ISO-8601 UTC, milliseconds; strings of this one format compare as times).
#pragma once

#include <string>

namespace safetune::service {

std::string NowUtc();
// The same format for now + `seconds`.
std::string UtcAfter(int seconds);

}  // namespace safetune::service
