// Repositories: SQL only. Rows in, rows out; no validation, no HTTP. Callers own transactions.
//
// JSON columns (space, safety, setting, outcome, provenance) are stored as the compact text the
// API layer produced, so a stored resource renders byte-for-byte the same after a restart.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "server/store/sql.h"

namespace safetune::store {

using Blob = std::vector<unsigned char>;

// ---- principals and tokens ----
struct PrincipalRow {
  std::int64_t id = 0;
  std::string name;
  std::string created_at;
};
// Inserts a principal, or returns the existing one of that name.
PrincipalRow UpsertPrincipal(Connection& db, const std::string& name, const std::string& now);
// A token as stored (0001 + 0004). Times are ISO-8601 UTC text; scope is read | clinician | admin.
struct NewToken {
  std::string token_id;
  std::int64_t principal_id = 0;
  Blob secret_sha256;
  std::optional<std::string> name;  // a human label
  std::string scope;
  std::optional<std::string> expires_at;  // std::nullopt: never
};
void InsertToken(Connection& db, const NewToken& token, const std::string& now);
struct TokenRow {
  std::string token_id;
  std::int64_t principal_id = 0;
  std::string principal_name;
  Blob secret_sha256;
  bool revoked = false;
  std::optional<std::string> name;
  std::string scope;
  std::string created_at;
  std::optional<std::string> expires_at;
  std::optional<std::string> last_used_at;
  std::optional<std::string> revoked_at;
};
std::optional<TokenRow> FindToken(Connection& db, const std::string& token_id);
// Every token, oldest first.
std::vector<TokenRow> ListTokens(Connection& db);
// Sets revoked_at unless already set; false when there is no such token.
bool RevokeToken(Connection& db, const std::string& token_id, const std::string& now);
// last_used_at = `at` unless it is already later.
void RecordTokenUse(Connection& db, const std::string& token_id, const std::string& at);

// ---- sessions ----
struct SessionRow {
  std::string id;
  std::int64_t principal_id = 0;
  std::string model_type;
  std::string subject_id;
  std::optional<std::string> name;
  std::string space_json;
  std::string safety_json;
  double lambda = 1.0;
  std::int64_t seed = 0;
  std::string state;  // active | archived
  Blob create_sha256;
  std::int64_t observation_count = 0;
  std::string created_at;
  std::string updated_at;
  std::int64_t rowid = 0;       // for keyset pagination
  std::string policy = "meta";  // the acquisition policy the session asks with (migration 0002)
};
void InsertSession(Connection& db, const SessionRow& row);
// How a write transaction reads the session it is about to change.
//   kForUpdate: the session's row stays locked until the transaction ends, so the writers of one
//   session (on every replica) go one at a time and each sees what the one before committed
//   (PostgreSQL: SELECT ... FOR UPDATE). On SQLite the write transaction already holds the
//   database's one write lock (BEGIN IMMEDIATE): the same read, no extra lock.
enum class RowLock { kNone, kForUpdate };
// Only the principal's own sessions are visible.
std::optional<SessionRow> FindSession(Connection& db, std::int64_t principal_id,
                                      const std::string& id, RowLock lock = RowLock::kNone);
std::optional<SessionRow> FindSessionByName(Connection& db, std::int64_t principal_id,
                                            const std::string& name);
// Sessions with rowid > after_rowid, oldest first, at most `limit`.
std::vector<SessionRow> ListSessions(Connection& db, std::int64_t principal_id,
                                     const std::optional<std::string>& subject_id,
                                     std::int64_t after_rowid, int limit);
void UpdateSessionSafety(Connection& db, const std::string& id, const std::string& safety_json,
                         const std::string& now);
void ArchiveSession(Connection& db, const std::string& id, const std::string& now);
std::int64_t CountActiveSessions(Connection& db);

// ---- observations ----
struct ObservationRow {
  std::string id;
  std::string session_id;
  std::int64_t seq = 0;
  std::string setting_json;
  std::optional<std::string> outcome_json;
  std::string status;
  std::optional<std::string> suggestion_id;
  std::optional<std::string> idempotency_key;
  Blob request_sha256;
  std::string created_at;
};
// Assigns seq = observation_count + 1 and bumps the session's count; returns the stored row.
ObservationRow InsertObservation(Connection& db, ObservationRow row, const std::string& now);
std::optional<ObservationRow> FindObservationByKey(Connection& db, const std::string& session_id,
                                                   const std::string& idempotency_key);
// Observations with seq > after_seq, in order, at most `limit`.
std::vector<ObservationRow> ListObservations(Connection& db, const std::string& session_id,
                                             std::int64_t after_seq, int limit);

// ---- suggestions ----
bool SuggestionExists(Connection& db, const std::string& session_id,
                      const std::string& suggestion_id);

struct SuggestionRow {
  std::string id;
  std::string session_id;
  std::int64_t seq = 0;  // 1, 2, ... per session (assigned by InsertSuggestion)
  std::string state;     // pending | consumed | expired (as stored)
  std::string setting_json;
  std::string provenance_json;
  std::optional<std::string> milp_lp;  // only read by FindSuggestion(..., with_lp = true)
  double risk_spends = 0.0;            // Advice::risk_spends (written, not read back)
  std::optional<std::string> idempotency_key;
  std::string lease_expires_at;
  std::string created_at;
};
// Assigns seq = the session's largest suggestion seq + 1; returns the stored row.
SuggestionRow InsertSuggestion(Connection& db, SuggestionRow row);
std::optional<SuggestionRow> FindSuggestion(Connection& db, const std::string& session_id,
                                            const std::string& suggestion_id, bool with_lp);
// The session's one suggestion in state 'pending' (whatever its lease says), if any.
std::optional<SuggestionRow> FindPendingSuggestion(Connection& db, const std::string& session_id);
std::optional<SuggestionRow> FindSuggestionByKey(Connection& db, const std::string& session_id,
                                                 const std::string& idempotency_key);
// Suggestions with seq > after_seq, in order, at most `limit`, without their LP text.
std::vector<SuggestionRow> ListSuggestions(Connection& db, const std::string& session_id,
                                           std::int64_t after_seq, int limit);
// What the session's consumed suggestions spent of its risk budget: how many there are and the
// sum of their risk_spends, added in seq order. One aggregate read, whatever the history.
struct ConsumedRisk {
  std::int64_t suggestions = 0;
  double spent = 0.0;
};
ConsumedRisk SumConsumedRisk(Connection& db, const std::string& session_id);
// Pending suggestions whose lease runs after `now` (all sessions).
std::int64_t CountLeasedSuggestions(Connection& db, const std::string& now);
// Moves the session's pending suggestion (if any) to `state` (consumed | expired); returns its id.
std::optional<std::string> ClosePendingSuggestion(Connection& db, const std::string& session_id,
                                                  const std::string& state);

// ---- audit ----
struct AuditEntry {
  std::optional<std::int64_t> principal_id;
  std::string action;  // e.g. "session.create"
  std::optional<std::string> resource;
  std::optional<std::string> request_id;
  std::optional<std::string> detail_json;
};
void AppendAudit(Connection& db, const AuditEntry& entry, const std::string& now);
// Many audit rows through one prepared statement (the batches of the read audit).
class AuditAppender {
 public:
  explicit AuditAppender(Connection& db);
  void Append(const AuditEntry& entry, const std::string& now);

 private:
  Statement insert_;
};
struct AuditRow {
  std::int64_t id = 0;
  std::string at;
  std::optional<std::int64_t> principal_id;
  std::optional<std::string> principal_name;  // null when the row names no principal
  std::string action;
  std::optional<std::string> resource;
  std::optional<std::string> request_id;
  std::optional<std::string> detail_json;
};
std::vector<AuditRow> ListAudit(Connection& db, int limit);
// The audit trail of one session, oldest first: the rows whose detail names it as session_id
// (its observations and suggestions, reads of one suggestion) and, among those without one, the
// rows whose resource is the session (create, patch, archive, reads of it and of its lists),
// with id > `after`, at most `limit`; with `changes_only`, without the reads (actions ending in
// ".read"). One index range (audit_log_session, migration 0006). The caller checks that the
// session is the principal's.
std::vector<AuditRow> ListSessionAudit(Connection& db, const std::string& session_id,
                                       std::int64_t after, int limit, bool changes_only = false);

}  // namespace safetune::store
