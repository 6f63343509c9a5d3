// Issuing bearer tokens (shared by `safetune token create` and the first start of `serve`).
#pragma once

#include <optional>
#include <string>

#include "server/store/database.h"

namespace safetune::cli {

// Creates the principal if needed and a new token for it, in one transaction with an audit
// entry. Returns the token text (shown once); std::nullopt with *why on a database error.
std::optional<std::string> IssueToken(store::Database& db, const std::string& principal,
                                      std::string* why);

// When the database has no token at all, issues one for `principal` and returns it; otherwise
// std::nullopt with *why empty. Errors set *why.
std::optional<std::string> IssueFirstTokenIfNone(store::Database& db, const std::string& principal,
                                                 std::string* why);

}  // namespace safetune::cli
