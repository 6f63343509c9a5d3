#include "server/service/ask_service.h"

#include <limits>

#include "server/log.h"
#include "server/service/crypto.h"
#include "server/service/utc_time.h"

namespace safetune::service {

namespace {

using nlohmann::json;

constexpr int kAskAttempts = 3;

// Why an advice is not usable, as a domain error.
DomainError AdviceError(const Advice& a) {
  using S = Advice::Status;
  switch (a.status) {
    case S::kNoSafeSetting: {
      DomainError e = DomainError::Conflict("no_safe_setting", a.message);
      e.details = {{"reason", a.provenance.value("reason", "")},
                   {"safe_set_size", 0},
                   {"last_safe_setting", a.provenance.value("last_safe_setting", json(nullptr))}};
      return e;
    }
    case S::kPolicyUnavailable:
      return DomainError::Unavailable("policy_unavailable", a.message, "policy");
    case S::kModelFailure: return DomainError::Invalid(a.message, "observations", "model_failure");
    case S::kSolverFailure: return DomainError::Unavailable("solver_failure", a.message);
    case S::kOk:
    case S::kInvalidInput: break;
  }
  LogError("policy rejected its inputs", {{"error", a.message}});
  return DomainError::Internal();
}

DomainError ResultError(const AdvisorResult& r) {
  using S = AdvisorResult::Status;
  switch (r.status) {
    case S::kPolicyUnavailable:
      return DomainError::Unavailable("policy_unavailable", r.message, r.field);
    case S::kUnsupported: return DomainError::Invalid(r.message, r.field);
    case S::kModelFailure:
    case S::kInvalidRequest: return DomainError::Invalid(r.message, r.field, r.code);
    case S::kMalformedRequest: return DomainError::Malformed(r.code, r.message, r.field);
    case S::kTooLarge: return DomainError::TooLarge(r.code, r.message, r.field);
    case S::kOk: break;
  }
  return DomainError::Internal();
}

// A stored suggestion answers the ask when the key names one, or one is pending.
std::optional<store::SuggestionRow> StoredAnswer(store::Connection& conn,
                                                 const store::SessionRow& session,
                                                 const std::string& key, const std::string& now) {
  if (!key.empty()) {
    if (std::optional<store::SuggestionRow> by_key =
            store::FindSuggestionByKey(conn, session.id, key)) {
      return by_key;
    }
  }
  if (std::optional<store::SuggestionRow> pending =
          store::FindPendingSuggestion(conn, session.id)) {
    if (pending->lease_expires_at > now) return pending;
  }
  return std::nullopt;
}

// Decrements the running-replay count on every exit path.
struct ReplaySlot {
  std::atomic<int>& count;
  ~ReplaySlot() { count.fetch_sub(1); }
};

}  // namespace

AskService::AskService(store::Database& db, const ModelTypeRegistry& types,
                       AdvisorRegistry advisors, api::Metrics& metrics, Options options)
    : db_(db),
      types_(types),
      advisors_(std::move(advisors)),
      metrics_(metrics),
      options_(options) {}

Expected<SessionSnapshot> AskService::SnapshotOf(store::Connection& conn,
                                                 const store::SessionRow& s) const {
  Expected<const ModelType*> type = SessionService::TypeOf(types_, s);
  if (!type) return Unexpected(type.error());
  SessionSnapshot snap;
  snap.session_id = s.id;
  snap.seed = s.seed;
  snap.policy = s.policy;
  snap.config = (*type)->ParseStoredConfig(s.space_json, s.safety_json, s.lambda);
  snap.observation_count = s.observation_count;
  int points = 0;
  for (const store::ObservationRow& r :
       store::ListObservations(conn, s.id, 0, std::numeric_limits<int>::max())) {
    SessionObservation o;
    o.setting = json::parse(r.setting_json);
    o.status = r.status;
    if (r.outcome_json) {
      o.outcome = json::parse(*r.outcome_json);
      ++points;
    }
    snap.observations.push_back(std::move(o));
  }
  // The risk budget's state: what the consumed suggestions (those an observation named) spent,
  // summed by the database from the stored Advice::risk_spends (no provenance is read).
  const store::ConsumedRisk risk = store::SumConsumedRisk(conn, s.id);
  snap.consumed_suggestions = risk.suggestions;
  snap.risk_spent = risk.spent;
  if (points > options_.max_model_points) {
    return Unexpected(
        DomainError::Invalid("the session has " + std::to_string(points) +
                                 " observations with data; this server models at most " +
                                 std::to_string(options_.max_model_points),
                             "observations"));
  }
  return snap;
}

void AskService::RecordStages(const Advice& advice) const {
  for (const StageTiming& t : advice.stages) metrics_.RecordSuggestionStage(t.stage, t.seconds);
}

Expected<void> AskService::CheckAskState(const store::SessionRow& session,
                                         const nlohmann::json& state) const {
  Expected<const ModelType*> type = SessionService::TypeOf(types_, session);
  if (!type) return Unexpected(type.error());
  if (!(*type)->TakesAskState()) {
    if (state.is_null()) return {};
    return Unexpected(DomainError::Malformed("unknown_field", "unknown field 'state'", "state"));
  }
  if (state.is_null()) {
    return Unexpected(DomainError::Malformed(
        "missing_field", "'state' is required (the system's current state)", "state"));
  }
  FieldError fe;
  if (!(*type)->ValidateAskState(
          (*type)->ParseStoredConfig(session.space_json, session.safety_json, session.lambda),
          state, &fe)) {
    return Unexpected(DomainError::FromField(fe));
  }
  return {};
}

Expected<AskService::Asked> AskService::Ask(const Actor& actor, const std::string& id,
                                            const std::string& key, int lease_seconds,
                                            const nlohmann::json& state) const {
  for (int attempt = 0; attempt < kAskAttempts; ++attempt) {
    // 1. One consistent snapshot of the session and its history (no write lock).
    const Advisor* advisor = nullptr;
    SessionSnapshot snapshot;
    std::string safety_json;
    {
      store::Database::Lease conn = db_.Acquire();
      store::Transaction tx(*conn, store::TxMode::kDeferred);
      Expected<store::SessionRow> session = SessionService::Load(*conn, actor, id);
      if (!session) return Unexpected(session.error());
      if (Expected<void> ok = CheckAskState(*session, state); !ok) {
        return Unexpected(ok.error());
      }
      Expected<const Advisor*> found = advisors_.Require(session->model_type);
      if (!found) return Unexpected(found.error());
      advisor = *found;
      const std::string now = NowUtc();
      if (std::optional<store::SuggestionRow> stored = StoredAnswer(*conn, *session, key, now)) {
        return Asked{*std::move(stored), false, now};
      }
      if (Expected<void> active = SessionService::RequireActive(*session); !active) {
        return Unexpected(active.error());
      }
      Expected<SessionSnapshot> snap = SnapshotOf(*conn, *session);
      if (!snap) return Unexpected(snap.error());
      snapshot = *std::move(snap);
      snapshot.state = state;
      safety_json = session->safety_json;
      tx.Commit();
    }
    // 2. The model fit and the policy (the MILP for meta), outside every lock.
    const Advice advice = advisor->Suggest(snapshot);
    RecordStages(advice);
    if (!advice.IsUsable()) return Unexpected(AdviceError(advice));
    // 3. One write transaction: re-check that nothing changed, then store it with its lease.
    store::Database::Lease conn = db_.Acquire();
    store::WriteTransaction tx(conn);
    // The session's row lock: a second replica asking for the same session waits here, then
    // finds this one's pending suggestion (StoredAnswer) instead of storing another.
    Expected<store::SessionRow> session =
        SessionService::Load(*conn, actor, id, store::RowLock::kForUpdate);
    if (!session) return Unexpected(session.error());
    const std::string now = NowUtc();
    if (std::optional<store::SuggestionRow> stored = StoredAnswer(*conn, *session, key, now)) {
      return Asked{*std::move(stored), false, now};
    }
    if (Expected<void> active = SessionService::RequireActive(*session); !active) {
      return Unexpected(active.error());
    }
    if (session->observation_count != snapshot.observation_count ||
        session->safety_json != safety_json) {
      continue;  // an observation or new limits arrived meanwhile: compute again
    }
    store::ClosePendingSuggestion(*conn, session->id, "expired");  // its lease has run out
    store::SuggestionRow row;
    row.id = "sug_" + RandomHex(12);
    row.session_id = session->id;
    row.state = "pending";
    row.setting_json = advice.setting.dump();
    row.provenance_json = advice.provenance.dump();
    row.risk_spends = advice.risk_spends;
    if (!advice.lp_text.empty()) row.milp_lp = advice.lp_text;
    if (!key.empty()) row.idempotency_key = key;
    row.lease_expires_at = UtcAfter(lease_seconds);
    row.created_at = now;
    row = store::InsertSuggestion(*conn, std::move(row));
    store::AppendAudit(*conn,
                       {actor.principal_id, "suggestion.create", row.id, actor.request_id,
                        json{{"session_id", session->id},
                             {"seq", row.seq},
                             {"setting", advice.setting},
                             {"policy", snapshot.policy}}
                            .dump()},
                       now);
    tx.Commit();
    return Asked{std::move(row), true, now};
  }
  return Unexpected(DomainError::Conflict(
      "history_changed",
      "the session's history kept changing while the suggestion was computed; ask again"));
}

Expected<std::vector<store::SuggestionRow>> AskService::List(const Actor& actor,
                                                             const std::string& id,
                                                             std::int64_t after, int limit) const {
  store::Database::Lease conn = db_.Acquire();
  store::Transaction tx(*conn, store::TxMode::kDeferred);
  Expected<store::SessionRow> session = SessionService::Load(*conn, actor, id);
  if (!session) return Unexpected(session.error());
  std::vector<store::SuggestionRow> rows = store::ListSuggestions(*conn, session->id, after, limit);
  tx.Commit();
  return rows;
}

Expected<store::SuggestionRow> AskService::Get(const Actor& actor, const std::string& id,
                                               const std::string& sid, bool with_lp) const {
  store::Database::Lease conn = db_.Acquire();
  store::Transaction tx(*conn, store::TxMode::kDeferred);
  Expected<store::SessionRow> session = SessionService::Load(*conn, actor, id);
  if (!session) return Unexpected(session.error());
  std::optional<store::SuggestionRow> row = store::FindSuggestion(*conn, session->id, sid, with_lp);
  if (!row) {
    return Unexpected(
        DomainError::NotFound("no suggestion '" + sid + "' in session '" + session->id + "'"));
  }
  return *std::move(row);
}

Expected<std::string> AskService::MilpText(const Actor& actor, const std::string& id,
                                           const std::string& sid) const {
  Expected<store::SuggestionRow> row = Get(actor, id, sid, true);
  if (!row) return Unexpected(row.error());
  if (!row->milp_lp) {
    return Unexpected(
        DomainError::NotFound("suggestion '" + sid + "' was not computed by a MILP (policy '" +
                                  json::parse(row->provenance_json).value("policy", "") + "')",
                              "no_milp"));
  }
  return *row->milp_lp;
}

Expected<json> AskService::Posterior(const Actor& actor, const std::string& id) const {
  const Advisor* advisor = nullptr;
  SessionSnapshot snapshot;
  {
    store::Database::Lease conn = db_.Acquire();
    store::Transaction tx(*conn, store::TxMode::kDeferred);
    Expected<store::SessionRow> session = SessionService::Load(*conn, actor, id);
    if (!session) return Unexpected(session.error());
    Expected<const Advisor*> found = advisors_.Require(session->model_type);
    if (!found) return Unexpected(found.error());
    advisor = *found;
    Expected<SessionSnapshot> snap = SnapshotOf(*conn, *session);
    if (!snap) return Unexpected(snap.error());
    snapshot = *std::move(snap);
    tx.Commit();
  }
  AdvisorResult r = advisor->Posterior(snapshot);
  if (!r.IsUsable()) return Unexpected(ResultError(r));
  r.value["session_id"] = snapshot.session_id;
  return std::move(r.value);
}

api::ReplayDto::Vocabulary AskService::ReplayVocabulary() const {
  api::ReplayDto::Vocabulary v;
  const std::vector<const ModelType*> all = types_.All();
  if (!all.empty()) v.default_model_type = std::string(all.front()->name());
  v.dataset_options = [advisors = advisors_](const std::string& model_type) {
    const Advisor* a = advisors.Find(model_type);
    return a != nullptr ? a->ReplayDatasetOptions() : std::vector<std::string>{};
  };
  return v;
}

Expected<json> AskService::Replay(api::ReplayDto dto) const {
  if (types_.Find(dto.model_type) == nullptr) {
    return Unexpected(DomainError::Invalid(
        "unknown model type '" + dto.model_type + "' (see GET /v1/model-types)", "model_type"));
  }
  Expected<const Advisor*> found = advisors_.Require(dto.model_type);
  if (!found) return Unexpected(found.error());
  const Advisor& advisor = **found;
  if (AdvisorResult read = advisor.ReadReplayDataset(&dto.request); !read.IsUsable()) {
    return Unexpected(ResultError(read));
  }
  const PolicyCheck check = advisor.CheckPolicy(dto.request.policy, dto.request.lambda);
  switch (check.status) {
    case PolicyCheck::Status::kOk: break;
    case PolicyCheck::Status::kUnknown:
    case PolicyCheck::Status::kInvalidParameter:
      return Unexpected(DomainError::Invalid(check.message, check.field));
    case PolicyCheck::Status::kUnavailable:
      return Unexpected(DomainError::Unavailable("policy_unavailable", check.message, check.field));
  }
  if (replays_running_.fetch_add(1) >= options_.max_concurrent_replays) {
    replays_running_.fetch_sub(1);
    return Unexpected(
        DomainError::Unavailable("replay_busy", "another replay is running; retry shortly", "", 5));
  }
  ReplaySlot slot{replays_running_};
  AdvisorResult r = advisor.Replay(dto.request);
  if (!r.IsUsable()) return Unexpected(ResultError(r));
  return std::move(r.value);
}

}  // namespace safetune::service
