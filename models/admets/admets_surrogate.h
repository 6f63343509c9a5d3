// The ADMETS surrogate as the policies see it: the amplitude grid, the GP on DS(amplitude) with
// the SAFE-OPT hyperparameters (held at the prior means by default), its posterior on the grid
// with DA = a·DS as the objective, and the session's safety limits in policy form. The replay
// and the HTTP suggestion route build the model a policy gets through these functions, so both
// see the same thing.
//
//   AdmetsSurrogate s(AmplitudeSpace{}, AdmetsSurrogate::Options{});
//   gp::FitSummary fit;
//   if (!s.Update(history, &fit)) { report(fit.message); }
//   policy::Proposal p = policy->Propose(history, s.model(), LimitsFromSpec(spec), {});
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "engine/gp/gaussian_process.h"
#include "engine/gp/grid_predictor.h"
#include "engine/policy/grid_safe_set.h"
#include "models/admets/admets_model_type.h"
#include "models/model_type.h"

namespace safetune::admets {

// The grid min, min + step, … up to max (inclusive within half a step), as a column vector.
Eigen::VectorXd GridOf(const AmplitudeSpace& space);

// The ADMETS chance constraint's confidence rule (docs/decisions/safety.md, "Per-subject
// calibration"): SafeOpt-style growing z_n = max(Φ⁻¹(1 − ε), sqrt(0.35 · 2 log(n²π²/(6ε)))),
// n = observations (z 2.00 after the three seeds, 2.55 after 18 observations at ε = 0.05). The
// smallest tested scale with which the per-decision promise holds per subject: on 700 synthetic
// rats × 4 trials, bao's unsafe count among certified proposals is within the 95 % binomial
// slack of ε on 95.8 % of the rats (79.6 % with Φ⁻¹(1 − ε) alone), at 12 % of its information
// gain. The service (LimitsFromSpec), the replay, the bench and training all use it.
policy::ConfidenceOptions AdmetsConfidence();

// A session's confidence rule, safety.confidence = {"rule", "scale", "monotone"} (every member
// optional; the object replaces the whole rule):
//   rule      "gaussian" (z = Φ⁻¹(1 − ε)), "student_t" (t quantile with ν = n) or "growing_beta"
//             (the default, AdmetsConfidence's formula);
//   scale     growing_beta's β scale in (0, kMaxConfidenceScale] (default 0.35); must be null or
//             absent for the other rules, which have no scale;
//   monotone  monotone confidence intervals (policy::ConfidenceOptions::monotone), default false.
// Returns nullopt and sets *error, naming the member ("safety.confidence.rule"), when invalid.
inline constexpr double kMaxConfidenceScale = 10.0;
std::optional<policy::ConfidenceOptions> ReadConfidence(const nlohmann::json& confidence,
                                                        FieldError* error);
// The normalized form, as stored and reported: {"rule", "scale" (null unless growing_beta),
// "monotone"}. ReadConfidence(ConfidenceJson(c)) gives c back (student_dof_offset 0).
nlohmann::json ConfidenceJson(const policy::ConfidenceOptions& c);
// The rule a session decides with: its stored safety.confidence, or AdmetsConfidence() when it
// has none (sessions created without one, and every session stored before the field existed).
// Throws std::runtime_error on a stored value ReadConfidence rejects (stored data is written by
// the model type only).
policy::ConfidenceOptions ConfidenceOf(const SafetySpec& spec);

// A session's SafetySpec as policy limits: hard_min = space.min, hard_max, max_step, threshold,
// epsilon, the declared-safe settings and safe_below as given, and ConfidenceOf(spec).
policy::SafetyLimits LimitsFromSpec(const SafetySpec& spec, const AmplitudeSpace& space);

class AdmetsSurrogate {
 public:
  struct Options {
    // Whether to MAP-fit the hyperparameters (SAFE-OPT priors, warm-started) after every Update.
    // Default false: they stay at the SAFE-OPT prior means (m 0.157, ℓ 1.795 V, σ_f 0.325,
    // σ_n 0.330) and observations are added by rank-one updates. This posterior is also the one
    // the chance constraint μ_g − Φ⁻¹(1 − ε)σ_g >= threshold is decided on, for every policy, and
    // the MAP refit on the few, adaptively collected points makes it over-confident: the data all
    // come from the safe region, so the fitted constant mean rises (0.157 → about 0.23 at the
    // unsafe proposals) and the boundary points pass the constraint too easily (measured in
    // docs/decisions/safety.md: at ε = 0.05 bao's share of proposals with true DS < 0 is 5.99 %
    // with the refit and 5.24 % without on 700 synthetic rats, 6.92 % and 5.62 % on the six rat
    // twins). true restores the refit (the previous default) for experiments; its chance
    // constraint is then not calibrated.
    bool refit_hyperparameters = false;
    gp::FitOptions fit;  // seed, iterations, tolerances of the MAP fit
    bool IsValid(std::string* why) const;
  };

  // Preconditions: options.IsValid(), the space has at least one grid point.
  AdmetsSurrogate(const AmplitudeSpace& space, const Options& options);
  // Non-copyable: model() points into this object's GP.
  AdmetsSurrogate(const AdmetsSurrogate&) = delete;
  AdmetsSurrogate& operator=(const AdmetsSurrogate&) = delete;

  // Conditions the GP on `history` (settings in volts, outcomes DS) and refreshes the grid model.
  // When history extends the previous one by exactly one observation and refitting is off, the
  // factor is extended in O(n²); otherwise the data are replaced (and refit). Returns false when
  // the GP cannot be conditioned on the data (*fit: kFailed with the message; model() is then not
  // refreshed). An unusable MAP fit keeps the previous hyperparameters, refreshes the model and
  // returns true; *fit reports it. *fit may be null.
  bool Update(const policy::History& history, gp::FitSummary* fit);

  const policy::GridModel& model() const { return model_; }
  const gp::GaussianProcess& gp() const { return gp_; }
  const Eigen::VectorXd& grid() const { return grid_; }

 private:
  Options options_;
  Eigen::VectorXd grid_;
  gp::GaussianProcess gp_;
  gp::GridPredictor predictor_;
  policy::GridModel model_;
};

}  // namespace safetune::admets
