// AircraftAdvisor: the aircraft model type's Advisor (models/advisor.h), a thin adapter from a
// session snapshot to the one decision function, aircraft::Decide (aircraft_decision.h).
//
// A suggestion is a function of the snapshot only: the transition log is rebuilt from every
// observation with data (completed and adverse: an adverse decision left the sphere; it is data,
// not discarded), x_t is the ask's "state", u_prev the last applied action (the trim's, zero,
// before any), and the seed derives from (session seed, session id, observation count) — so the
// same history and state give the same suggestion after a restart.
//
// Policies: the baselines Decide supports without an artifact (uncertainty, the default;
// passive, the MILP at λ1 = 0; diversity; random) and meta, the MILP over the trained aircraft
// acquisition network (models/aircraft/acquisition.json, made by `safetune train --model-type
// aircraft`), which AircraftModelType::LoadAdvisor reads and validates at startup. When that file
// is absent, unreadable, not JSON, of another kind or of another shape, meta is unavailable: a
// session may name it and its asks answer 503 policy_unavailable with a message naming the file
// and the fault (never a substitute); the baselines are unaffected. A network serves only
// sessions of the horizon T it was trained for (its Q takes 4·T inputs; the shipped one T = 2);
// another horizon's meta asks are 503 policy_unavailable saying so.
//
// The default policy stays `uncertainty`, loaded network or not: on the paper's aircraft
// evaluation (docs/results.md, "Aircraft") the shipped network is level with the baselines on
// the pooled gain, behind them on the mean per trial, and returns to the plant's L2 sphere less
// often (72 % of decisions vs 89 % on the NASA cases), so it is not yet the better choice for a
// session that names none; and a default that depended on which files a server loaded would give
// the same create request a different policy on different servers. meta is one `"policy":
// "meta"` away. PolicyNames, DefaultPolicy and CheckPolicy agree: the default is always usable.
//
// Provenance "artifact": {"file": "acquisition.json", "sha256": <of the file's bytes>} when the
// decision used the network (meta), null for a baseline (which reads no artifact).
//
// Thread-safe: const, the learning frames are shared read-only, CBC's bare CbcModel path has no
// global state (engine/milp/cbc_solver.h).
//
//   std::string why;
//   std::optional<AircraftMetaArtifact> meta = LoadAircraftMetaArtifact("models/aircraft", &why);
//   AircraftAdvisor advisor(std::move(meta), why);  // AircraftAdvisor(): baselines only
//   Advice a = advisor.Suggest(snapshot);  // snapshot.state: the plant observation, named
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "engine/acquisition/acquisition_network.h"
#include "engine/milp/cbc_solver.h"
#include "models/advisor.h"
#include "models/aircraft/aircraft_decision.h"
#include "models/aircraft/aircraft_model_type.h"

namespace safetune::aircraft {

// The trained meta artifact as the advisor holds it (read-only, shared between threads).
struct AircraftMetaArtifact {
  std::shared_ptr<const acquisition::AcquisitionNetwork> network;  // never null once loaded
  std::string sha256;  // of the file's bytes, lower-case hex
  int horizon = 0;     // the T its Q was trained over (query size 4·T)
  nlohmann::json metadata = nlohmann::json::object();  // the document's training record
};

// The file LoadAircraftMetaArtifact reads, inside the aircraft's artifacts directory.
inline constexpr std::string_view kAircraftMetaFile = "acquisition.json";

// Reads and validates `directory`/acquisition.json (AircraftArtifactFromJson: kind, version, an
// aircraft network's shape). nullopt and *why, which names the file, when it is absent,
// unreadable, not JSON or not an aircraft acquisition network. Never throws for a bad file.
std::optional<AircraftMetaArtifact> LoadAircraftMetaArtifact(const std::filesystem::path& directory,
                                                             std::string* why);

class AircraftAdvisor final : public Advisor {
 public:
  // Baselines only: meta is unavailable ("no trained aircraft acquisition network is loaded").
  AircraftAdvisor() = default;
  // meta over `meta`; without one, `meta_error` (LoadAircraftMetaArtifact's why) is what a meta
  // session is told.
  AircraftAdvisor(std::optional<AircraftMetaArtifact> meta, std::string meta_error);

  // The loaded artifact, or null.
  const AircraftMetaArtifact* meta() const { return meta_ ? &*meta_ : nullptr; }
  std::string_view model_type() const override { return kModelTypeName; }
  std::vector<std::string> PolicyNames() const override;
  std::string DefaultPolicy() const override;
  PolicyCheck CheckPolicy(const std::string& name, double lambda) const override;
  // {"steps": [T step objects]} with the provenance of issue 13 (confidence level, predicted
  // x_{t+T} mean and band per sphere dimension, return probability, Q and Q̄, MILP stats, fit
  // summary, artifact); kNoSafeSetting with the binding family as the reason.
  Advice Suggest(const SessionSnapshot& session) const override;

  // The seed of a session's next decision: a 53-bit SplitMix mix of the session seed, a 64-bit
  // FNV-1a hash of the session id, and the observation count.
  static std::uint64_t SeedFor(const SessionSnapshot& session);
  // The transitions of every observation with data, in order.
  static TransitionLog LogOf(const LearningFrame& frame, const SessionSnapshot& session);

 private:
  CbcMilpSolver solver_;
  std::optional<AircraftMetaArtifact> meta_;
  std::string meta_error_ = "no trained aircraft acquisition network is loaded";
};

}  // namespace safetune::aircraft
