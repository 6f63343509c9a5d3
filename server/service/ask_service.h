// AskService: the rules and transactions of suggestions, posteriors and replays — everything that
// asks a model type's Advisor (models/advisor.h), found by the session's model type in the
// AdvisorRegistry.
//
// An ask reads one consistent snapshot of the session, runs the advisor outside every lock, then
// stores the suggestion in one write transaction after re-checking that neither the history nor
// the limits changed meanwhile (computing again, a bounded number of times, when they did). It
// returns rows or a DomainError and never speaks HTTP. Thread-safe.
//
//   AskService asks(db, types, advisors, metrics, {});
//   Expected<AskService::Asked> a = asks.Ask(actor, session_id, key, lease_seconds);
#pragma once

#include <atomic>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "models/advisor.h"
#include "models/model_type.h"
#include "server/api/dto.h"
#include "server/api/metrics.h"
#include "server/service/advisor_registry.h"
#include "server/service/expected.h"
#include "server/service/session_service.h"
#include "server/store/database.h"
#include "server/store/repository.h"

namespace safetune::service {

class AskService {
 public:
  struct Options {
    // A session's model is refused (422) beyond this many observations with data.
    int max_model_points = 1000;
    // Replays running at once, at most (503 replay_busy beyond).
    int max_concurrent_replays = 1;
  };

  // Does NOT take ownership; `db`, `types` and `metrics` must outlive the service (`advisors` is
  // copied: it shares the advisors).
  AskService(store::Database& db, const ModelTypeRegistry& types, AdvisorRegistry advisors,
             api::Metrics& metrics, Options options);

  struct Asked {
    store::SuggestionRow row;
    bool created = false;  // false: the key's or the pending suggestion, answered again
    std::string now;       // when it was answered (the lease's reference)
  };
  // `key` may be empty. `state`: the request's "state" (null when absent), which the session's
  // model type requires or refuses (ModelType::TakesAskState).
  Expected<Asked> Ask(const Actor& actor, const std::string& session_id, const std::string& key,
                      int lease_seconds, const nlohmann::json& state = nullptr) const;
  Expected<std::vector<store::SuggestionRow>> List(const Actor& actor,
                                                   const std::string& session_id,
                                                   std::int64_t after, int limit) const;
  Expected<store::SuggestionRow> Get(const Actor& actor, const std::string& session_id,
                                     const std::string& suggestion_id, bool with_lp) const;
  // The stored LP text of a suggestion computed by a MILP, or 404 no_milp.
  Expected<std::string> MilpText(const Actor& actor, const std::string& session_id,
                                 const std::string& suggestion_id) const;
  // The advisor's posterior document, with "session_id".
  Expected<nlohmann::json> Posterior(const Actor& actor, const std::string& session_id) const;
  // `dto` is consumed: its dataset is read into its request.
  Expected<nlohmann::json> Replay(api::ReplayDto dto) const;
  // What ReplayDto::FromRequest needs to know: the model type a replay without "model_type"
  // means (the first this server registers) and each type's dataset options.
  api::ReplayDto::Vocabulary ReplayVocabulary() const;

 private:
  // One consistent read of `session` for its advisor (the caller holds a read transaction).
  Expected<SessionSnapshot> SnapshotOf(store::Connection& conn,
                                       const store::SessionRow& session) const;
  void RecordStages(const Advice& advice) const;
  // The request's "state" against what the session's model type takes.
  Expected<void> CheckAskState(const store::SessionRow& session, const nlohmann::json& state) const;

  store::Database& db_;
  const ModelTypeRegistry& types_;
  const AdvisorRegistry advisors_;
  api::Metrics& metrics_;
  const Options options_;
  mutable std::atomic<int> replays_running_{0};
};

}  // namespace safetune::service
