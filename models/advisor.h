// Advisor: what the server asks of one model type's trained models — the next setting of a
// session, and optionally its posterior and a batch replay over a dataset.
//
// The server holds no numerics and knows no model type: it reads a session and its history from
// the database into a SessionSnapshot (settings and outcomes as the JSON the model type
// validated), hands it to the session's advisor, and stores and renders what comes back. The
// setting in Advice is JSON in the model type's setting schema ({"amplitude": 1.5} for ADMETS),
// stored and sent as is. One advisor per model type is loaded at startup by
// ModelType::LoadAdvisor (models/model_type.h); server/service/advisor_registry.h maps a session's
// model type to it.
//
// Contract: every method is const, thread-safe (the trained artifacts are read-only) and never
// throws for bad data: a request the models cannot serve is a status plus a message. The same
// snapshot gives the same Advice (seeds derive from the snapshot), so a restart reproduces a
// suggestion.
//
//   const Advisor& advisor = ...;              // from the registry, by session.model_type
//   SessionSnapshot s = ...;                   // the session row and its observations
//   Advice a = advisor.Suggest(s);
//   if (!a.IsUsable()) { a.status says which error (409 no_safe_setting, 503, ...) }
//   store(a.setting, a.provenance, a.lp_text);
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "models/model_type.h"

namespace safetune {

// One stored observation: the setting applied, the outcome measured (absent when no data was
// collected: failed, aborted), and its status (completed | adverse | failed | aborted).
struct SessionObservation {
  nlohmann::json setting;
  std::optional<nlohmann::json> outcome;
  std::string status;
};

// A session as the advisor sees it: one consistent read of its row, observations and spent
// suggestions.
struct SessionSnapshot {
  std::string session_id;
  std::int64_t seed = 0;               // the session's seed (derived per decision by the advisor)
  std::string policy;                  // one of the advisor's PolicyNames()
  SessionConfig config;                // the stored configuration (ModelType::ParseStoredConfig)
  std::int64_t observation_count = 0;  // every stored observation, with or without data
  std::vector<SessionObservation> observations;  // in order
  // The consumed suggestions (those an observation answered) and the sum of their
  // Advice::risk_spends, in order: what a per-session risk budget has spent.
  std::int64_t consumed_suggestions = 0;
  double risk_spent = 0.0;
  bool want_lp_text = true;  // keep a MILP's LP text when the policy solves one
  // The ask's "state" (ModelType::TakesAskState: the system's current state, validated by the
  // type); null for a type that takes none. Part of what the advice is a function of.
  nlohmann::json state;
};

// The time one stage of a suggestion took ("gp_fit", "propose", "milp_solve"): the server's
// suggestion-stage histograms.
struct StageTiming {
  std::string stage;
  double seconds = 0.0;
};

struct Advice {
  // Appended only (wire stability).
  enum class Status {
    kOk = 0,
    kNoSafeSetting = 1,      // fail closed: code "no_safe_setting", the reason in provenance
    kPolicyUnavailable = 2,  // the policy's artifact is not loaded
    kModelFailure = 3,       // the surrogate cannot be conditioned on the stored data
    kInvalidInput = 4,       // the policy rejected its inputs (a server defect)
    kSolverFailure = 5,      // the MILP solver failed or its answer failed verification
  };
  Status status = Status::kInvalidInput;
  std::string code;           // machine-readable reason
  std::string message;        // for a person
  nlohmann::json setting;     // when kOk: in the model type's setting schema
  nlohmann::json provenance;  // when kOk and kNoSafeSetting (may carry "reason",
                              // "last_safe_setting")
  std::string lp_text;        // the MILP as LP text, when one was solved and wanted
  // When kOk: the probability of an unsafe outcome this suggestion spends of a per-session risk
  // budget once an observation consumes it, in [0, 1] (0 for a type without one). The server
  // stores it beside the suggestion and hands the consumed suggestions' sum back as
  // SessionSnapshot::risk_spent, so no ask re-reads past provenance.
  double risk_spends = 0.0;
  std::vector<StageTiming> stages;  // whatever stages ran, also on failure
  bool IsUsable() const { return status == Status::kOk; }
  // "ok: {"amplitude":1.5}" or "no_safe_setting: ..." (one line).
  std::string BriefReport() const;
};

std::string_view ToString(Advice::Status status);

// The answer of Posterior and Replay: a JSON document, or why there is none.
struct AdvisorResult {
  enum class Status {
    kOk = 0,
    kUnsupported = 1,        // this model type offers no such thing
    kModelFailure = 2,       // the surrogate cannot be conditioned on the data
    kInvalidRequest = 3,     // well-formed, but the data cannot serve it (code, field say why)
    kPolicyUnavailable = 4,  // the policy cannot be built on this server
    kMalformedRequest = 5,   // the request's data has the wrong shape (code, field say why)
    kTooLarge = 6,           // the request's data is larger than the server accepts
  };
  Status status = Status::kUnsupported;
  std::string code;
  std::string message;
  std::string field;     // the request member at fault, when there is one
  nlohmann::json value;  // when kOk
  bool IsUsable() const { return status == Status::kOk; }
};

// Whether a policy can run: known to the model type, and buildable with the loaded artifacts
// and this lambda.
struct PolicyCheck {
  enum class Status {
    kOk = 0,
    kUnknown = 1,           // not one of PolicyNames(); message lists them
    kUnavailable = 2,       // known, but its artifact is not loaded
    kInvalidParameter = 3,  // known, but `field` (e.g. "lambda1") is outside what it accepts
  };
  Status status = Status::kUnknown;
  std::string message;
  std::string field;
  bool IsUsable() const { return status == Status::kOk; }
};

// The dataset of a batch replay as the request carried it; the model type reads it
// (Advisor::ReadReplayDataset). Either CSV text or JSON rows, each row an object naming its
// "subject" (a string the server has checked) with the rest in the type's row schema.
struct ReplayDataset {
  std::optional<std::string> csv;  // the CSV text (valid UTF-8), when the dataset is CSV
  std::string csv_field = "body";  // where the text came from: "body" or "csv"
  nlohmann::json rows;             // otherwise the JSON array "rows" (at most max_rows)
  // The type's dataset options (Advisor::ReplayDatasetOptions) the request gave: name -> string.
  nlohmann::json options = nlohmann::json::object();
  int max_rows = 20000;
};

// A batch replay: a policy run against a twin built from one subject of a dataset.
struct ReplayRequest {
  std::string subject;
  std::string policy;
  double lambda = 1.0;
  int steps = 15;
  int trials = 30;
  std::uint64_t seed = 0;
  ReplayDataset dataset;
  // The dataset read (ReadReplayDataset): subject -> its rows (setting and outcome in the model
  // type's schemas).
  std::map<std::string, std::vector<SessionObservation>> subjects;
};

class Advisor {
 public:
  virtual ~Advisor() = default;

  // The ModelType::name() this advisor serves.
  virtual std::string_view model_type() const = 0;
  // Every policy a session of this type may name, and the one it gets when it names none.
  virtual std::vector<std::string> PolicyNames() const = 0;
  virtual std::string DefaultPolicy() const = 0;
  virtual PolicyCheck CheckPolicy(const std::string& name, double lambda) const = 0;

  // The next setting of `session`, or why there is none.
  virtual Advice Suggest(const SessionSnapshot& session) const = 0;

  // Optional. The model's belief about the session (a document in the type's own shape).
  // Default: kUnsupported.
  virtual AdvisorResult Posterior(const SessionSnapshot& session) const;
  // Optional, with ReadReplayDataset. The names of the dataset options a replay request may
  // carry beside the generic parameters (ADMETS: the CSV's column names). Default: none.
  virtual std::vector<std::string> ReplayDatasetOptions() const { return {}; }
  // Reads request->dataset into request->subjects: kOk, or kMalformedRequest / kTooLarge /
  // kInvalidRequest with the code and field at fault. Default: kUnsupported.
  virtual AdvisorResult ReadReplayDataset(ReplayRequest* request) const;
  // Optional. `request` has passed ReadReplayDataset and CheckPolicy. Default: kUnsupported.
  virtual AdvisorResult Replay(const ReplayRequest& request) const;
};

}  // namespace safetune
