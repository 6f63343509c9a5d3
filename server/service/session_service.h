// SessionService: the rules and transactions of sessions and their observations.
//
// Every method checks what the request may do against the stored state (the session exists
// and is the principal's, it is active, the body fits the session's model type), writes in one
// transaction with its audit row, and returns the stored rows or a DomainError; it never speaks
// HTTP (the routes in server/api/ do). Observation writes share commits (GroupCommitter).
// Thread-safe: the service holds no mutable state; each call takes its own connection.
//
//   SessionService sessions(db, types, committer);
//   Expected<SessionService::Created> c = sessions.Create(actor, dto);
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "models/model_type.h"
#include "server/api/dto.h"
#include "server/service/expected.h"
#include "server/store/database.h"
#include "server/store/group_commit.h"
#include "server/store/repository.h"

namespace safetune::service {

// Who asks: the principal whose sessions are visible, and the request the audit names.
struct Actor {
  std::int64_t principal_id = 0;
  std::string request_id;
};

class SessionService {
 public:
  // Does NOT take ownership; all three must outlive the service.
  SessionService(store::Database& db, const ModelTypeRegistry& types,
                 store::GroupCommitter& committer);

  struct Created {
    store::SessionRow row;
    bool created = false;  // false: a named session with the same body already existed
  };
  Expected<Created> Create(const Actor& actor, const api::CreateSessionDto& dto) const;
  // The actor's sessions after `after` (rowid), at most `limit`.
  std::vector<store::SessionRow> List(const Actor& actor, const std::optional<std::string>& subject,
                                      std::int64_t after, int limit) const;
  Expected<store::SessionRow> Get(const Actor& actor, const std::string& id) const;
  // New limits (the model type merges and validates them); a pending suggestion expires.
  Expected<store::SessionRow> PatchSafety(const Actor& actor, const std::string& id,
                                          const api::PatchSessionDto& dto) const;
  // Idempotent: an archived session is returned as it is.
  Expected<store::SessionRow> Archive(const Actor& actor, const std::string& id) const;

  struct Recorded {
    store::ObservationRow row;
    bool created = false;  // false: the Idempotency-Key's earlier observation, returned again
  };
  // `idempotency_key` may be empty. The answer waits for the commit (durable).
  Expected<Recorded> Observe(const Actor& actor, const std::string& id,
                             const api::CreateObservationDto& dto,
                             const std::string& idempotency_key) const;
  Expected<std::vector<store::ObservationRow>> ListObservations(const Actor& actor,
                                                                const std::string& id,
                                                                std::int64_t after,
                                                                int limit) const;
  // The session's audit trail after `after` (audit row id), oldest first, at most `limit`,
  // without the reads when `changes_only` (store::ListSessionAudit); 404 unless the session is
  // the actor's.
  Expected<std::vector<store::AuditRow>> ListAudit(const Actor& actor, const std::string& id,
                                                   std::int64_t after, int limit,
                                                   bool changes_only) const;

  // The model types sessions are validated against (the renderers normalize stored documents
  // with them).
  const ModelTypeRegistry& types() const { return types_; }

  // The rules the ask service shares.
  // The actor's session `id`, or 404. Every write transaction loads it with kForUpdate: the
  // writers of one session then go one at a time across replicas (store::RowLock).
  static Expected<store::SessionRow> Load(store::Connection& conn, const Actor& actor,
                                          const std::string& id,
                                          store::RowLock lock = store::RowLock::kNone);
  // 409 session_archived unless the session is active.
  static Expected<void> RequireActive(const store::SessionRow& session);
  // The session's model type, or 422 when this server cannot run it.
  static Expected<const ModelType*> TypeOf(const ModelTypeRegistry& types,
                                           const store::SessionRow& session);

 private:
  store::Database& db_;
  const ModelTypeRegistry& types_;
  store::GroupCommitter& committer_;
};

}  // namespace safetune::service
