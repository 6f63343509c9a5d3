// Issuing bearer tokens (shared by `safetune token create` and the first start of `serve`).
#pragma once

#include <chrono>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>

#include "server/api/scope.h"
#include "server/store/database.h"

namespace safetune::cli {

struct TokenSpec {
  std::string principal;             // created if new
  std::optional<std::string> label;  // the token's human name (tokens.name)
  api::Scope scope = api::Scope::kClinician;
  std::optional<std::string> expires_at;  // ISO-8601 UTC; std::nullopt: never expires
};

// Creates the principal if needed and a new token for it, in one transaction with an audit
// entry. Returns the token text (shown once); std::nullopt with *why on a database error.
std::optional<std::string> IssueToken(store::Database& db, const TokenSpec& spec, std::string* why);
// A token with scope admin that never expires (what every token was before scopes existed).
std::optional<std::string> IssueToken(store::Database& db, const std::string& principal,
                                      std::string* why);

// "90d", "12h" -> that many seconds; "never" -> a lifetime of std::nullopt. The outer
// std::nullopt (and *why) for anything else, zero, or more than 3650 days.
std::optional<std::optional<std::chrono::seconds>> ParseLifetime(const std::string& text,
                                                                 std::string* why);

// The first token of an empty database. `deliver` hands the token to the operator (writes the
// file, or prints it) inside the issuing transaction: when it fails, nothing is stored, so there
// is never a token that nobody holds.
enum class FirstTokenStatus { kNotNeeded, kIssued, kFailed };
struct FirstTokenSummary {
  FirstTokenStatus status = FirstTokenStatus::kFailed;
  std::string message;  // why, for kFailed
};
using TokenDelivery = std::function<bool(const std::string& token, std::string* why)>;
// Issues an admin token for `principal` when the database has no token at all (revoked and
// expired ones count: an operator who revoked every token recovers with `safetune token create`).
FirstTokenSummary IssueFirstTokenIfNone(store::Database& db, const std::string& principal,
                                        const TokenDelivery& deliver);

// Writes `text` to `path` readable by the owner only (0600) whatever the umask: a new file in
// the same directory, fsynced, then renamed over `path` (a symlink at `path` is replaced, never
// followed). false and *why on any error, with nothing left behind.
bool WriteSecretFile(const std::filesystem::path& path, const std::string& text, std::string* why);

}  // namespace safetune::cli
