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
// passive, the MILP at λ1 = 0; diversity; random). meta needs a trained aircraft acquisition
// network, which this build does not load: a session may name it and its asks answer 503
// policy_unavailable saying so (never a substitute).
//
// Thread-safe: const, the learning frames are shared read-only, CBC's bare CbcModel path has no
// global state (engine/milp/cbc_solver.h).
//
//   AircraftAdvisor advisor;
//   Advice a = advisor.Suggest(snapshot);  // snapshot.state: the plant observation, named
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "engine/milp/cbc_solver.h"
#include "models/aircraft/aircraft_decision.h"
#include "models/aircraft/aircraft_model_type.h"
#include "models/advisor.h"

namespace safetune::aircraft {

class AircraftAdvisor final : public Advisor {
 public:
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
};

}  // namespace safetune::aircraft
