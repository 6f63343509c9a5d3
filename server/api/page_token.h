// Page tokens of the list routes (GET /v1/sessions, .../observations, .../suggestions, .../audit).
//
// A token is opaque to clients: lowercase hex of "<kind>:<position>", where `kind` names the list
// ('s' sessions, 'o' observations, 'g' suggestions, 'a' a session's audit trail) and `position`
// is the last row of the page (a rowid, seq or audit id, >= 0). The decoder accepts exactly what
// the encoder produces (hex digits in either case): a token of another list, a negative or
// overflowing position, or anything else is not one this server issued.
//
//   std::string t = EncodePageToken('s', 42);           // "733a3432"
//   std::optional<std::int64_t> p = ParsePageToken(t, 's');   // 42
//   std::int64_t after = DecodePageToken(params, 's');  // the query's page_token, or 0
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "server/api/router.h"

namespace safetune::api {

// `position` must be >= 0.
std::string EncodePageToken(char kind, std::int64_t position);

// The position `token` carries; std::nullopt when it is not a token of `kind` that
// EncodePageToken could have produced.
std::optional<std::int64_t> ParsePageToken(std::string_view token, char kind);

// The `page_token` query parameter of a list route: 0 when absent or empty; otherwise its
// position, or throws ApiError 400 `invalid_page_token` (field page_token).
std::int64_t DecodePageToken(const RouteParams& params, char kind);

}  // namespace safetune::api
