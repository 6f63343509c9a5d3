#include "server/service/session_service.h"

#include "server/service/crypto.h"
#include "server/service/utc_time.h"

namespace safetune::service {

namespace {

using nlohmann::json;

std::uint64_t RandomSeed() {
  const std::string hex = RandomHex(6);  // 48 bits: exact in every JSON parser
  return std::stoull(hex, nullptr, 16);
}

std::string PolicyList(const std::vector<std::string>& names) {
  std::string out;
  for (const std::string& n : names) out += " " + n;
  return out;
}

}  // namespace

SessionService::SessionService(store::Database& db, const ModelTypeRegistry& types,
                               store::GroupCommitter& committer)
    : db_(db), types_(types), committer_(committer) {}

Expected<store::SessionRow> SessionService::Load(store::Connection& conn, const Actor& actor,
                                                 const std::string& id, store::RowLock lock) {
  std::optional<store::SessionRow> row = store::FindSession(conn, actor.principal_id, id, lock);
  if (!row) return Unexpected(DomainError::NotFound("no session '" + id + "'"));
  return *std::move(row);
}

Expected<void> SessionService::RequireActive(const store::SessionRow& session) {
  if (session.state != "active") {
    return Unexpected(
        DomainError::Conflict("session_archived", "session '" + session.id + "' is archived"));
  }
  return {};
}

Expected<const ModelType*> SessionService::TypeOf(const ModelTypeRegistry& types,
                                                  const store::SessionRow& session) {
  const ModelType* type = types.Find(session.model_type);
  if (type == nullptr) {
    return Unexpected(DomainError::Invalid(
        "this server cannot run model type '" + session.model_type + "'", "model_type"));
  }
  return type;
}

Expected<SessionService::Created> SessionService::Create(const Actor& actor,
                                                         const api::CreateSessionDto& dto) const {
  const ModelType* type = types_.Find(dto.model_type);
  if (type == nullptr) {
    return Unexpected(DomainError::Invalid(
        "unknown model type '" + dto.model_type + "' (see GET /v1/model-types)", "model_type"));
  }
  FieldError fe;
  std::optional<SessionConfig> config =
      type->ValidateConfig(dto.space, dto.safety, dto.lambda, &fe);
  if (!config) return Unexpected(DomainError::FromField(fe));
  const std::vector<std::string> policies = type->PolicyNames();
  if (dto.policy && std::find(policies.begin(), policies.end(), *dto.policy) == policies.end()) {
    return Unexpected(DomainError::Invalid(
        policies.empty()
            ? "model type '" + dto.model_type + "' has no selectable policy"
            : "unknown policy '" + *dto.policy + "' (one of:" + PolicyList(policies) + ")",
        "policy"));
  }

  store::SessionRow row;
  row.id = "ses_" + RandomHex(12);
  row.principal_id = actor.principal_id;
  row.model_type = dto.model_type;
  row.subject_id = dto.subject_id;
  row.name = dto.name;
  row.space_json = config->space.dump();
  row.safety_json = config->safety.dump();
  row.lambda = config->lambda;
  row.seed = dto.seed ? *dto.seed : static_cast<std::int64_t>(RandomSeed());
  row.policy = dto.policy ? *dto.policy : type->DefaultPolicy();
  row.state = "active";
  row.create_sha256 = dto.body_sha256;
  row.created_at = row.updated_at = NowUtc();

  store::Database::Lease conn = db_.Acquire();
  store::WriteTransaction tx(conn);
  if (dto.name) {
    if (std::optional<store::SessionRow> existing =
            store::FindSessionByName(*conn, actor.principal_id, *dto.name)) {
      if (!ConstantTimeEquals(existing->create_sha256, row.create_sha256)) {
        return Unexpected(DomainError::Conflict(
            "name_conflict", "a session named '" + *dto.name + "' exists with a different body",
            "name"));
      }
      return Created{*std::move(existing), false};
    }
  }
  store::InsertSession(*conn, row);
  store::AppendAudit(*conn,
                     {actor.principal_id, "session.create", row.id, actor.request_id,
                      json{{"model_type", dto.model_type}, {"subject_id", dto.subject_id}}.dump()},
                     row.created_at);
  tx.Commit();
  row.observation_count = 0;
  return Created{std::move(row), true};
}

std::vector<store::SessionRow> SessionService::List(const Actor& actor,
                                                    const std::optional<std::string>& subject,
                                                    std::int64_t after, int limit) const {
  store::Database::Lease conn = db_.Acquire();
  return store::ListSessions(*conn, actor.principal_id, subject, after, limit);
}

Expected<store::SessionRow> SessionService::Get(const Actor& actor, const std::string& id) const {
  store::Database::Lease conn = db_.Acquire();
  return Load(*conn, actor, id);
}

Expected<store::SessionRow> SessionService::PatchSafety(const Actor& actor, const std::string& id,
                                                        const api::PatchSessionDto& dto) const {
  store::Database::Lease conn = db_.Acquire();
  store::WriteTransaction tx(conn);
  Expected<store::SessionRow> loaded = Load(*conn, actor, id, store::RowLock::kForUpdate);
  if (!loaded) return loaded;
  store::SessionRow row = *std::move(loaded);
  if (Expected<void> active = RequireActive(row); !active) return Unexpected(active.error());
  Expected<const ModelType*> type = TypeOf(types_, row);
  if (!type) return Unexpected(type.error());
  FieldError fe;
  std::optional<json> merged = (*type)->MergeSafetyPatch(
      (*type)->ParseStoredConfig(row.space_json, row.safety_json, row.lambda), dto.safety, &fe);
  if (!merged) return Unexpected(DomainError::FromField(fe));
  const std::string now = NowUtc();
  const std::string before = row.safety_json;
  row.safety_json = merged->dump();
  row.updated_at = now;
  store::UpdateSessionSafety(*conn, row.id, row.safety_json, now);
  // A pending suggestion was computed under the old limits: it no longer stands.
  store::ClosePendingSuggestion(*conn, row.id, "expired");
  store::AppendAudit(*conn,
                     {actor.principal_id, "session.patch", row.id, actor.request_id,
                      json{{"before", json::parse(before)}, {"after", *merged}}.dump()},
                     now);
  tx.Commit();
  return row;
}

Expected<store::SessionRow> SessionService::Archive(const Actor& actor,
                                                    const std::string& id) const {
  store::Database::Lease conn = db_.Acquire();
  store::WriteTransaction tx(conn);
  Expected<store::SessionRow> loaded = Load(*conn, actor, id, store::RowLock::kForUpdate);
  if (!loaded) return loaded;
  store::SessionRow row = *std::move(loaded);
  if (row.state == "active") {
    const std::string now = NowUtc();
    store::ArchiveSession(*conn, row.id, now);
    store::ClosePendingSuggestion(*conn, row.id, "expired");
    store::AppendAudit(
        *conn, {actor.principal_id, "session.archive", row.id, actor.request_id, std::nullopt},
        now);
    tx.Commit();
    row.state = "archived";
    row.updated_at = now;
  }
  return row;
}

Expected<SessionService::Recorded> SessionService::Observe(const Actor& actor,
                                                           const std::string& id,
                                                           const api::CreateObservationDto& dto,
                                                           const std::string& key) const {
  // The write is one job of a group commit: its answer waits for the COMMIT (one fsync shared
  // by every observation written meanwhile), so a success still means durable. A job that
  // returns an error has written nothing.
  return committer_.Run<Expected<Recorded>>([&](store::Connection& conn) -> Expected<Recorded> {
    Expected<store::SessionRow> loaded = Load(conn, actor, id, store::RowLock::kForUpdate);
    if (!loaded) return Unexpected(loaded.error());
    const store::SessionRow& session = *loaded;
    if (!key.empty()) {
      if (std::optional<store::ObservationRow> existing =
              store::FindObservationByKey(conn, session.id, key)) {
        if (!ConstantTimeEquals(existing->request_sha256, dto.body_sha256)) {
          return Unexpected(DomainError::Conflict(
              "idempotency_conflict",
              "Idempotency-Key '" + key + "' was already used with a different body",
              "Idempotency-Key"));
        }
        return Recorded{*std::move(existing), false};
      }
    }
    if (Expected<void> active = RequireActive(session); !active) {
      return Unexpected(active.error());
    }
    Expected<const ModelType*> type = TypeOf(types_, session);
    if (!type) return Unexpected(type.error());
    const SessionConfig config =
        (*type)->ParseStoredConfig(session.space_json, session.safety_json, session.lambda);
    FieldError fe;
    if (!(*type)->ValidateSetting(config, dto.setting, &fe)) {
      return Unexpected(DomainError::FromField(fe));
    }
    if (dto.has_data && !(*type)->ValidateSessionOutcome(config, dto.outcome, &fe)) {
      return Unexpected(DomainError::FromField(fe));
    }
    if (dto.suggestion_id && !store::SuggestionExists(conn, session.id, *dto.suggestion_id)) {
      return Unexpected(DomainError::Invalid(
          "no suggestion '" + *dto.suggestion_id + "' in this session", "suggestion_id"));
    }
    store::ObservationRow row;
    row.id = "obs_" + RandomHex(12);
    row.session_id = session.id;
    row.setting_json = dto.setting.dump();
    if (dto.has_data) row.outcome_json = dto.outcome.dump();
    row.status = dto.status;
    row.suggestion_id = dto.suggestion_id;
    if (!key.empty()) row.idempotency_key = key;
    row.request_sha256 = dto.body_sha256;
    const std::string now = NowUtc();
    row = store::InsertObservation(conn, std::move(row), now);
    // Any outcome but `failed` (retryable: the same suggestion may be delivered again) ends the
    // pending suggestion: consumed when this observation answers it (whatever setting was
    // actually applied), expired otherwise (the history it was computed from has changed).
    if (dto.status != "failed") {
      std::optional<store::SuggestionRow> pending = store::FindPendingSuggestion(conn, session.id);
      if (pending) {
        store::ClosePendingSuggestion(
            conn, session.id,
            dto.suggestion_id && *dto.suggestion_id == pending->id ? "consumed" : "expired");
      }
    }
    store::AppendAudit(
        conn,
        {actor.principal_id, "observation.create", row.id, actor.request_id,
         json{{"session_id", session.id}, {"seq", row.seq}, {"status", dto.status}}.dump()},
        now);
    return Recorded{std::move(row), true};
  });
}

Expected<std::vector<store::ObservationRow>> SessionService::ListObservations(const Actor& actor,
                                                                              const std::string& id,
                                                                              std::int64_t after,
                                                                              int limit) const {
  store::Database::Lease conn = db_.Acquire();
  store::Transaction tx(*conn, store::TxMode::kDeferred);  // one consistent snapshot
  Expected<store::SessionRow> session = Load(*conn, actor, id);
  if (!session) return Unexpected(session.error());
  std::vector<store::ObservationRow> rows =
      store::ListObservations(*conn, session->id, after, limit);
  tx.Commit();
  return rows;
}

Expected<std::vector<store::AuditRow>> SessionService::ListAudit(const Actor& actor,
                                                                 const std::string& id,
                                                                 std::int64_t after, int limit,
                                                                 bool changes_only) const {
  store::Database::Lease conn = db_.Acquire();
  store::Transaction tx(*conn, store::TxMode::kDeferred);  // one consistent snapshot
  Expected<store::SessionRow> session = Load(*conn, actor, id);
  if (!session) return Unexpected(session.error());
  std::vector<store::AuditRow> rows =
      store::ListSessionAudit(*conn, session->id, after, limit, changes_only);
  tx.Commit();
  return rows;
}

}  // namespace safetune::service
