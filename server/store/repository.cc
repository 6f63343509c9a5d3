#include "server/store/repository.h"

#include "server/store/dialect.h"

namespace safetune::store {

PrincipalRow UpsertPrincipal(Connection& db, const std::string& name, const std::string& now) {
  db.Prepare(
        "INSERT INTO principals(name, created_at) VALUES (?1, ?2) "
        "ON CONFLICT(name) DO NOTHING")
      .Bind(1, name)
      .Bind(2, now)
      .Run();
  Statement st = db.Prepare("SELECT id, name, created_at FROM principals WHERE name = ?1");
  st.Bind(1, name);
  st.Step();
  return {st.Int(0), st.Text(1), st.Text(2)};
}

void InsertToken(Connection& db, const NewToken& t, const std::string& now) {
  db.Prepare(
        "INSERT INTO tokens(token_id, principal_id, secret_sha256, created_at, name, scope, "
        "expires_at) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)")
      .Bind(1, t.token_id)
      .Bind(2, t.principal_id)
      .BindBlob(3, t.secret_sha256)
      .Bind(4, now)
      .Bind(5, t.name)
      .Bind(6, t.scope)
      .Bind(7, t.expires_at)
      .Run();
}

namespace {
constexpr const char* kTokenSelect =
    "SELECT t.token_id, t.principal_id, p.name, t.secret_sha256, t.name, t.scope, t.created_at, "
    "t.expires_at, t.last_used_at, t.revoked_at "
    "FROM tokens t JOIN principals p ON p.id = t.principal_id";

TokenRow ReadToken(const Statement& st) {
  TokenRow r;
  r.token_id = st.Text(0);
  r.principal_id = st.Int(1);
  r.principal_name = st.Text(2);
  r.secret_sha256 = st.Blob(3);
  r.name = st.OptionalText(4);
  r.scope = st.Text(5);
  r.created_at = st.Text(6);
  r.expires_at = st.OptionalText(7);
  r.last_used_at = st.OptionalText(8);
  r.revoked_at = st.OptionalText(9);
  r.revoked = r.revoked_at.has_value();
  return r;
}
}  // namespace

std::optional<TokenRow> FindToken(Connection& db, const std::string& token_id) {
  Statement st = db.Prepare(std::string(kTokenSelect) + " WHERE t.token_id = ?1");
  st.Bind(1, token_id);
  if (!st.Step()) return std::nullopt;
  return ReadToken(st);
}

std::vector<TokenRow> ListTokens(Connection& db) {
  Statement st = db.Prepare(std::string(kTokenSelect) + " ORDER BY t.created_at, t.rowid");
  std::vector<TokenRow> out;
  while (st.Step()) out.push_back(ReadToken(st));
  return out;
}

bool RevokeToken(Connection& db, const std::string& token_id, const std::string& now) {
  db.Prepare("UPDATE tokens SET revoked_at = ?2 WHERE token_id = ?1 AND revoked_at IS NULL")
      .Bind(1, token_id)
      .Bind(2, now)
      .Run();
  if (db.Changes() > 0) return true;
  Statement st = db.Prepare("SELECT 1 FROM tokens WHERE token_id = ?1");
  st.Bind(1, token_id);
  return st.Step();
}

void RecordTokenUse(Connection& db, const std::string& token_id, const std::string& at) {
  db.Prepare(
        "UPDATE tokens SET last_used_at = ?2 "
        "WHERE token_id = ?1 AND (last_used_at IS NULL OR last_used_at < ?2)")
      .Bind(1, token_id)
      .Bind(2, at)
      .Run();
}

namespace {
constexpr const char* kSessionColumns =
    "id, principal_id, model_type, subject_id, name, space, safety, lambda, seed, state, "
    "create_sha256, observation_count, created_at, updated_at, rowid, policy";

SessionRow ReadSession(const Statement& st) {
  SessionRow r;
  r.id = st.Text(0);
  r.principal_id = st.Int(1);
  r.model_type = st.Text(2);
  r.subject_id = st.Text(3);
  r.name = st.OptionalText(4);
  r.space_json = st.Text(5);
  r.safety_json = st.Text(6);
  r.lambda = st.Double(7);
  r.seed = st.Int(8);
  r.state = st.Text(9);
  r.create_sha256 = st.Blob(10);
  r.observation_count = st.Int(11);
  r.created_at = st.Text(12);
  r.updated_at = st.Text(13);
  r.rowid = st.Int(14);
  r.policy = st.Text(15);
  return r;
}

constexpr const char* kObservationColumns =
    "id, session_id, seq, setting, outcome, status, suggestion_id, idempotency_key, "
    "request_sha256, created_at";

ObservationRow ReadObservation(const Statement& st) {
  ObservationRow r;
  r.id = st.Text(0);
  r.session_id = st.Text(1);
  r.seq = st.Int(2);
  r.setting_json = st.Text(3);
  r.outcome_json = st.OptionalText(4);
  r.status = st.Text(5);
  r.suggestion_id = st.OptionalText(6);
  r.idempotency_key = st.OptionalText(7);
  r.request_sha256 = st.Blob(8);
  r.created_at = st.Text(9);
  return r;
}
}  // namespace

void InsertSession(Connection& db, const SessionRow& r) {
  db.Prepare(
        "INSERT INTO sessions(id, principal_id, model_type, subject_id, name, space, safety, "
        "lambda, seed, state, create_sha256, observation_count, created_at, updated_at, "
        "policy) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, 0, ?12, ?12, ?13)")
      .Bind(1, r.id)
      .Bind(2, r.principal_id)
      .Bind(3, r.model_type)
      .Bind(4, r.subject_id)
      .Bind(5, r.name)
      .Bind(6, r.space_json)
      .Bind(7, r.safety_json)
      .Bind(8, r.lambda)
      .Bind(9, r.seed)
      .Bind(10, r.state)
      .BindBlob(11, r.create_sha256)
      .Bind(12, r.created_at)
      .Bind(13, r.policy)
      .Run();
}

namespace {
// One of the principal's sessions by a unique key column (`id` or `name`).
std::optional<SessionRow> FindSessionBy(Connection& db, std::int64_t principal_id,
                                        const char* column, const std::string& value,
                                        RowLock lock = RowLock::kNone) {
  Statement st = db.Prepare(std::string("SELECT ") + kSessionColumns + " FROM sessions WHERE " +
                            column + " = ?1 AND principal_id = ?2" +
                            (lock == RowLock::kForUpdate ? SqlForUpdate(db.dialect()) : ""));
  st.Bind(1, value).Bind(2, principal_id);
  if (!st.Step()) return std::nullopt;
  return ReadSession(st);
}
}  // namespace

std::optional<SessionRow> FindSession(Connection& db, std::int64_t principal_id,
                                      const std::string& id, RowLock lock) {
  return FindSessionBy(db, principal_id, "id", id, lock);
}

std::optional<SessionRow> FindSessionByName(Connection& db, std::int64_t principal_id,
                                            const std::string& name) {
  return FindSessionBy(db, principal_id, "name", name);
}

std::vector<SessionRow> ListSessions(Connection& db, std::int64_t principal_id,
                                     const std::optional<std::string>& subject_id,
                                     std::int64_t after_rowid, int limit) {
  Statement st =
      db.Prepare(std::string("SELECT ") + kSessionColumns +
                 " FROM sessions WHERE principal_id = ?1 AND rowid > ?2 "
                 "AND (CAST(?3 AS TEXT) IS NULL OR subject_id = ?3) ORDER BY rowid LIMIT ?4");
  st.Bind(1, principal_id).Bind(2, after_rowid).Bind(3, subject_id).Bind(4, limit);
  std::vector<SessionRow> out;
  while (st.Step()) out.push_back(ReadSession(st));
  return out;
}

void UpdateSessionSafety(Connection& db, const std::string& id, const std::string& safety_json,
                         const std::string& now) {
  db.Prepare("UPDATE sessions SET safety = ?2, updated_at = ?3 WHERE id = ?1")
      .Bind(1, id)
      .Bind(2, safety_json)
      .Bind(3, now)
      .Run();
}

void ArchiveSession(Connection& db, const std::string& id, const std::string& now) {
  db.Prepare("UPDATE sessions SET state = 'archived', updated_at = ?2 WHERE id = ?1")
      .Bind(1, id)
      .Bind(2, now)
      .Run();
}

std::int64_t CountActiveSessions(Connection& db) {
  Statement st = db.Prepare("SELECT count(*) FROM sessions WHERE state = 'active'");
  st.Step();
  return st.Int(0);
}

ObservationRow InsertObservation(Connection& db, ObservationRow row, const std::string& now) {
  Statement next = db.Prepare(
      "UPDATE sessions SET observation_count = observation_count + 1, updated_at = ?2 "
      "WHERE id = ?1 RETURNING observation_count");
  next.Bind(1, row.session_id).Bind(2, now);
  if (!next.Step()) throw StoreError(0, "session " + row.session_id + " vanished");
  row.seq = next.Int(0);
  next.Run();
  row.created_at = now;
  db.Prepare(
        "INSERT INTO observations(id, session_id, seq, setting, outcome, status, "
        "suggestion_id, idempotency_key, request_sha256, created_at) "
        "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)")
      .Bind(1, row.id)
      .Bind(2, row.session_id)
      .Bind(3, row.seq)
      .Bind(4, row.setting_json)
      .Bind(5, row.outcome_json)
      .Bind(6, row.status)
      .Bind(7, row.suggestion_id)
      .Bind(8, row.idempotency_key)
      .BindBlob(9, row.request_sha256)
      .Bind(10, row.created_at)
      .Run();
  return row;
}

std::optional<ObservationRow> FindObservationByKey(Connection& db, const std::string& session_id,
                                                   const std::string& idempotency_key) {
  Statement st = db.Prepare(std::string("SELECT ") + kObservationColumns +
                            " FROM observations WHERE session_id = ?1 AND idempotency_key = ?2");
  st.Bind(1, session_id).Bind(2, idempotency_key);
  if (!st.Step()) return std::nullopt;
  return ReadObservation(st);
}

std::vector<ObservationRow> ListObservations(Connection& db, const std::string& session_id,
                                             std::int64_t after_seq, int limit) {
  Statement st = db.Prepare(std::string("SELECT ") + kObservationColumns +
                            " FROM observations WHERE session_id = ?1 AND seq > ?2 "
                            "ORDER BY seq LIMIT ?3");
  st.Bind(1, session_id).Bind(2, after_seq).Bind(3, limit);
  std::vector<ObservationRow> out;
  while (st.Step()) out.push_back(ReadObservation(st));
  return out;
}

bool SuggestionExists(Connection& db, const std::string& session_id,
                      const std::string& suggestion_id) {
  Statement st = db.Prepare("SELECT 1 FROM suggestions WHERE id = ?1 AND session_id = ?2");
  st.Bind(1, suggestion_id).Bind(2, session_id);
  return st.Step();
}

namespace {
constexpr const char* kSuggestionColumns =
    "id, session_id, seq, state, setting, provenance, idempotency_key, lease_expires_at, "
    "created_at";

SuggestionRow ReadSuggestion(const Statement& st) {
  SuggestionRow r;
  r.id = st.Text(0);
  r.session_id = st.Text(1);
  r.seq = st.Int(2);
  r.state = st.Text(3);
  r.setting_json = st.Text(4);
  r.provenance_json = st.Text(5);
  r.idempotency_key = st.OptionalText(6);
  r.lease_expires_at = st.Text(7);
  r.created_at = st.Text(8);
  return r;
}
}  // namespace

SuggestionRow InsertSuggestion(Connection& db, SuggestionRow row) {
  Statement next =
      db.Prepare("SELECT coalesce(max(seq), 0) + 1 FROM suggestions WHERE session_id = ?1");
  next.Bind(1, row.session_id);
  next.Step();
  row.seq = next.Int(0);
  db.Prepare(
        "INSERT INTO suggestions(id, session_id, seq, state, setting, provenance, milp_lp, "
        "idempotency_key, lease_expires_at, created_at, risk_spends) "
        "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)")
      .Bind(1, row.id)
      .Bind(2, row.session_id)
      .Bind(3, row.seq)
      .Bind(4, row.state)
      .Bind(5, row.setting_json)
      .Bind(6, row.provenance_json)
      .Bind(7, row.milp_lp)
      .Bind(8, row.idempotency_key)
      .Bind(9, row.lease_expires_at)
      .Bind(10, row.created_at)
      .Bind(11, row.risk_spends)
      .Run();
  return row;
}

std::optional<SuggestionRow> FindSuggestion(Connection& db, const std::string& session_id,
                                            const std::string& suggestion_id, bool with_lp) {
  Statement st = db.Prepare(std::string("SELECT ") + kSuggestionColumns +
                            ", milp_lp FROM suggestions WHERE id = ?1 AND session_id = ?2");
  st.Bind(1, suggestion_id).Bind(2, session_id);
  if (!st.Step()) return std::nullopt;
  SuggestionRow r = ReadSuggestion(st);
  if (with_lp) r.milp_lp = st.OptionalText(9);
  return r;
}

std::optional<SuggestionRow> FindPendingSuggestion(Connection& db, const std::string& session_id) {
  Statement st = db.Prepare(std::string("SELECT ") + kSuggestionColumns +
                            " FROM suggestions WHERE session_id = ?1 AND state = 'pending'");
  st.Bind(1, session_id);
  if (!st.Step()) return std::nullopt;
  return ReadSuggestion(st);
}

std::optional<SuggestionRow> FindSuggestionByKey(Connection& db, const std::string& session_id,
                                                 const std::string& idempotency_key) {
  Statement st = db.Prepare(std::string("SELECT ") + kSuggestionColumns +
                            " FROM suggestions WHERE session_id = ?1 AND idempotency_key = ?2");
  st.Bind(1, session_id).Bind(2, idempotency_key);
  if (!st.Step()) return std::nullopt;
  return ReadSuggestion(st);
}

std::vector<SuggestionRow> ListSuggestions(Connection& db, const std::string& session_id,
                                           std::int64_t after_seq, int limit) {
  Statement st = db.Prepare(std::string("SELECT ") + kSuggestionColumns +
                            " FROM suggestions WHERE session_id = ?1 AND seq > ?2 "
                            "ORDER BY seq LIMIT ?3");
  st.Bind(1, session_id).Bind(2, after_seq).Bind(3, limit);
  std::vector<SuggestionRow> out;
  while (st.Step()) out.push_back(ReadSuggestion(st));
  return out;
}

ConsumedRisk SumConsumedRisk(Connection& db, const std::string& session_id) {
  // The inner ORDER BY seq keeps the sum's order that of the suggestions (a float sum depends on
  // its order), so it equals the per-suggestion sum the asks made before the column existed.
  Statement st = db.Prepare("SELECT count(*), " + SqlSumOrZero(db.dialect(), "risk_spends") +
                            " FROM (SELECT risk_spends FROM suggestions "
                            "WHERE session_id = ?1 AND state = 'consumed' ORDER BY seq) AS c");
  st.Bind(1, session_id);
  st.Step();
  return {st.Int(0), st.Double(1)};
}

std::int64_t CountLeasedSuggestions(Connection& db, const std::string& now) {
  Statement st = db.Prepare(
      "SELECT count(*) FROM suggestions WHERE state = 'pending' AND lease_expires_at > ?1");
  st.Bind(1, now);
  st.Step();
  return st.Int(0);
}

std::optional<std::string> ClosePendingSuggestion(Connection& db, const std::string& session_id,
                                                  const std::string& state) {
  Statement st = db.Prepare(
      "UPDATE suggestions SET state = ?2 WHERE session_id = ?1 AND state = 'pending' "
      "RETURNING id");
  st.Bind(1, session_id).Bind(2, state);
  if (!st.Step()) return std::nullopt;
  std::string id = st.Text(0);
  st.Run();
  return id;
}

AuditAppender::AuditAppender(Connection& db)
    : insert_(db.Prepare("INSERT INTO audit_log(at, principal_id, action, resource, request_id, "
                         "detail) VALUES (?1, ?2, ?3, ?4, ?5, ?6)")) {}

void AuditAppender::Append(const AuditEntry& e, const std::string& now) {
  insert_.Reset();
  insert_.Bind(1, now);
  if (e.principal_id) {
    insert_.Bind(2, *e.principal_id);
  } else {
    insert_.BindNull(2);
  }
  insert_.Bind(3, e.action).Bind(4, e.resource).Bind(5, e.request_id).Bind(6, e.detail_json);
  insert_.Run();
}

void AppendAudit(Connection& db, const AuditEntry& e, const std::string& now) {
  AuditAppender(db).Append(e, now);
}

namespace {
constexpr const char* kAuditColumns =
    "a.id, a.at, a.principal_id, p.name, a.action, a.resource, a.request_id, a.detail "
    "FROM audit_log a LEFT JOIN principals p ON p.id = a.principal_id";

AuditRow ReadAudit(const Statement& st) {
  AuditRow r;
  r.id = st.Int(0);
  r.at = st.Text(1);
  if (!st.IsNull(2)) r.principal_id = st.Int(2);
  r.principal_name = st.OptionalText(3);
  r.action = st.Text(4);
  r.resource = st.OptionalText(5);
  r.request_id = st.OptionalText(6);
  r.detail_json = st.OptionalText(7);
  return r;
}
}  // namespace

std::vector<AuditRow> ListAudit(Connection& db, int limit) {
  Statement st = db.Prepare(std::string("SELECT ") + kAuditColumns + " ORDER BY a.id LIMIT ?1");
  st.Bind(1, limit);
  std::vector<AuditRow> out;
  while (st.Step()) out.push_back(ReadAudit(st));
  return out;
}

std::vector<AuditRow> ListSessionAudit(Connection& db, const std::string& session_id,
                                       std::int64_t after, int limit, bool changes_only) {
  // The expression of the index audit_log_session (migration 0006), so a page is an index range.
  Statement st = db.Prepare(std::string("SELECT ") + kAuditColumns + " WHERE coalesce(" +
                            SqlJsonField(db.dialect(), "a.detail", "session_id") +
                            ", a.resource) = ?1 AND a.id > ?2"
                            " AND (?4 = 0 OR a.action NOT LIKE '%.read') ORDER BY a.id LIMIT ?3");
  st.Bind(1, session_id).Bind(2, after).Bind(3, limit).Bind(4, changes_only ? 1 : 0);
  std::vector<AuditRow> out;
  while (st.Step()) out.push_back(ReadAudit(st));
  return out;
}

}  // namespace safetune::store
