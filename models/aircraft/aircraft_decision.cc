#include "models/aircraft/aircraft_decision.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <limits>
#include <random>
#include <utility>

#include "engine/common/seconds.h"
#include "engine/eval/metrics.h"
#include "engine/nn/random.h"
#include "engine/safety/action_limits.h"
#include "engine/safety/normal.h"

namespace safetune::aircraft {

namespace {

using Clock = std::chrono::steady_clock;

double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

constexpr int kS = LearningFrame::kStateSize;
constexpr int kM = LearningFrame::kControlSize;

}  // namespace

const char* ToString(AircraftPolicy policy) {
  switch (policy) {
    case AircraftPolicy::kMeta: return "meta";
    case AircraftPolicy::kPassive: return "passive";
    case AircraftPolicy::kUncertainty: return "uncertainty";
    case AircraftPolicy::kDiversity: return "diversity";
    case AircraftPolicy::kRandom: return "random";
  }
  return "unknown";
}

bool FromString(const std::string& text, AircraftPolicy* policy) {
  for (AircraftPolicy p :
       {AircraftPolicy::kMeta, AircraftPolicy::kPassive, AircraftPolicy::kUncertainty,
        AircraftPolicy::kDiversity, AircraftPolicy::kRandom}) {
    if (text == ToString(p)) {
      *policy = p;
      return true;
    }
  }
  return false;
}

const char* ToString(DecisionStatus status) {
  switch (status) {
    case DecisionStatus::kOk: return "ok";
    case DecisionStatus::kInvalidInput: return "invalid_input";
    case DecisionStatus::kTooFewTransitions: return "too_few_transitions";
    case DecisionStatus::kFitFailed: return "fit_failed";
    case DecisionStatus::kLinearizationFailed: return "linearization_failed";
    case DecisionStatus::kNoSafeAction: return "no_safe_action";
    case DecisionStatus::kSolverError: return "solver_error";
    case DecisionStatus::kVerificationFailed: return "verification_failed";
    case DecisionStatus::kUnavailable: return "unavailable";
  }
  return "unknown";
}

bool FromString(const std::string& text, DecisionStatus* status) {
  for (int v = 0; v <= static_cast<int>(DecisionStatus::kUnavailable); ++v) {
    const DecisionStatus s = static_cast<DecisionStatus>(v);
    if (text == ToString(s)) {
      *status = s;
      return true;
    }
  }
  return false;
}

SafeMilpOptions DecisionOptions::DefaultMilp() {
  SafeMilpOptions o;
  o.solver.time_limit_seconds = 1.0;
  return o;
}

bool DecisionOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* msg) {
    if (why) *why = msg;
    return false;
  };
  if (horizon < 1 || horizon > 4) return fail("horizon must be in [1, 4]");
  if (!(epsilon > 0.0 && epsilon < 1.0)) return fail("epsilon must be in (0, 1)");
  if (!(lambda1 >= 0.0) || !std::isfinite(lambda1)) return fail("lambda1 must be finite and >= 0");
  if (!(level_reward >= 0.0) || !std::isfinite(level_reward))
    return fail("level_reward must be finite and >= 0");
  if (!(max_rate > 0.0) || !std::isfinite(max_rate)) return fail("max_rate must be finite and > 0");
  if (min_transitions < 2) return fail("min_transitions must be >= 2");
  std::string inner;
  if (!ensemble.IsValid(&inner)) {
    if (why) *why = "ensemble." + inner;
    return false;
  }
  if (!milp.IsValid(&inner)) {
    if (why) *why = "milp." + inner;
    return false;
  }
  return true;
}

std::string Decision::BriefReport() const {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "%s: p=%.3f score=%.6g l1_bound=%.3f refit %.1f ms decision %.1f ms",
                ToString(status), confidence_level, score, predicted_l1_bound,
                timings.refit_s * 1e3, timings.decision_s() * 1e3);
  std::string s = buf;
  if (time_limited) s += " (time limit: verified incumbent)";
  if (!binding.empty()) s += " binding=" + binding;
  if (!message.empty()) s += " (" + message + ")";
  return s;
}

ensemble::FitSummary FitDynamics(const TransitionLog& log, const DecisionOptions& options,
                                 ensemble::Ensemble* out) {
  const ensemble::TransitionData data = MakeTargets(log, options.target);
  ensemble::Ensemble::Options eo = options.ensemble;
  eo.seed = options.seed;
  return ensemble::Ensemble::Fit(data.inputs, data.outputs, eo, out);
}

LinearizedChanceSpec MakeSphereChance(const LearningFrame& frame,
                                      const ensemble::LinearizedDynamics& lin,
                                      const Eigen::VectorXd& x_t, const Eigen::VectorXd& u_prev,
                                      const DecisionOptions& options) {
  LinearizedChanceSpec spec;
  spec.A_bar = lin.a_mean;
  spec.B_bar = lin.b_mean;
  // Centred at U0 = (u_prev, …, u_prev), the linearization point: σ_X = 0 and σ_c is the
  // members' spread of x_{t+T} at U0 (x_t is fixed), so the bound pays only for |U − U0|.
  spec.sigma_A = Eigen::MatrixXd::Zero(kS, kS);
  spec.sigma_B = lin.b_std;
  spec.c_bar = lin.c_mean;
  spec.u_center = u_prev.replicate(lin.horizon, 1);
  spec.sigma_c = ensemble::MemberPredictionStd(lin, x_t, spec.u_center);
  spec.x_t = x_t;
  spec.x_ref = Eigen::VectorXd::Zero(kS);  // straight and level at the reference trim
  spec.radius = frame.radius();
  spec.norm = SafeRegionNorm::kL1;
  spec.epsilon = Eigen::VectorXd::Constant(kS, options.epsilon / LearningFrame::kSphereDims);
  spec.lambda = options.level_reward;
  return spec;
}

Eigen::MatrixXd EncoderSteps(const TransitionLog& log, const ensemble::Ensemble& ensemble,
                             DynamicsTarget target) {
  Eigen::MatrixXd steps(kM + 3 * kS, log.size());
  for (int i = 0; i < log.size(); ++i) {
    Eigen::VectorXd z(kS + kM);
    z << log.states[i], log.actions[i];
    const ensemble::Ensemble::Prediction p = ensemble.Predict(z);
    const Eigen::VectorXd& base =
        target == DynamicsTarget::kResidual ? log.nominal_next[i] : log.states[i];
    steps.col(i) << log.actions[i], log.next_states[i], base + p.mean, p.std;
  }
  return steps;
}

namespace {

// Mean one-step prediction x_{t+1} of the linearization at (x, u).
Eigen::VectorXd MeanNext(const ensemble::LinearizedDynamics& one, const Eigen::VectorXd& x,
                         const Eigen::VectorXd& u) {
  return one.a_mean * x + one.b_mean * u + one.c_mean;
}

// Uncertainty (Hastie 2017): Σ_s Σ_d std_d(x_s, u_s) / output_scale_d, x_0 = x_t and x_{s+1}
// the linearized mean prediction.
double PredictiveStd(const ensemble::Ensemble& e, const ensemble::LinearizedDynamics& one,
                     const Eigen::VectorXd& x_t, const Eigen::VectorXd& U) {
  double total = 0.0;
  Eigen::VectorXd x = x_t;
  for (int s = 0; s < U.size() / kM; ++s) {
    const Eigen::VectorXd u = U.segment(s * kM, kM);
    Eigen::VectorXd z(kS + kM);
    z << x, u;
    const ensemble::Ensemble::Prediction p = e.Predict(z);
    total += p.std.cwiseQuotient(e.output_scale()).sum();
    x = MeanNext(one, x, u);
  }
  return total;
}

// Diversity (Schrum 2020): Σ_s of the standardized distance of (x_s, u_s) to the nearest input
// seen so far.
double Novelty(const ensemble::Ensemble& e, const ensemble::LinearizedDynamics& one,
               const Eigen::MatrixXd& seen_std, const Eigen::VectorXd& x_t,
               const Eigen::VectorXd& U) {
  double total = 0.0;
  Eigen::VectorXd x = x_t;
  for (int s = 0; s < U.size() / kM; ++s) {
    const Eigen::VectorXd u = U.segment(s * kM, kM);
    Eigen::VectorXd z(kS + kM);
    z << x, u;
    const Eigen::RowVectorXd zs = (z - e.input_mean()).cwiseQuotient(e.input_scale()).transpose();
    total += std::sqrt((seen_std.rowwise() - zs).rowwise().squaredNorm().minCoeff());
    x = MeanNext(one, x, u);
  }
  return total;
}

}  // namespace

DecisionStatus CheckDecisionInputs(const TransitionLog& log, const Eigen::VectorXd& x_t,
                                   const Eigen::VectorXd& u_prev, const DecisionOptions& options,
                                   std::string* message) {
  std::string why;
  auto fail = [&](DecisionStatus s, std::string msg) {
    if (message) *message = std::move(msg);
    return s;
  };
  if (!options.IsValid(&why)) return fail(DecisionStatus::kInvalidInput, "options." + why);
  if (x_t.size() != kS || !x_t.allFinite())
    return fail(DecisionStatus::kInvalidInput, "x_t must be 13 finite numbers");
  if (u_prev.size() != kM || !u_prev.allFinite())
    return fail(DecisionStatus::kInvalidInput, "u_prev must be 4 finite numbers");
  if (u_prev.cwiseAbs().maxCoeff() > 1.0 + 1e-9)
    return fail(DecisionStatus::kInvalidInput, "u_prev must be inside [-1, 1]");
  if (log.size() < options.min_transitions)
    return fail(DecisionStatus::kTooFewTransitions,
                "the ensemble needs at least " + std::to_string(options.min_transitions) +
                    " transitions, have " + std::to_string(log.size()));
  return DecisionStatus::kOk;
}

DecisionStatus PrepareDecision(const LearningFrame& frame, const TransitionLog& log,
                               const Eigen::VectorXd& x_t, const Eigen::VectorXd& u_prev,
                               const DecisionOptions& options, DecisionContext* c,
                               std::string* message) {
  std::string why;
  auto fail = [&](DecisionStatus s, std::string msg) {
    if (message) *message = std::move(msg);
    return s;
  };
  // 1. Refit.
  Clock::time_point t = Clock::now();
  const double cpu = ThreadCpuSeconds();
  c->fit = FitDynamics(log, options, &c->ensemble);
  c->refit_s = Seconds(t);
  c->refit_cpu_s = ThreadCpuSeconds() - cpu;
  if (!c->fit.IsUsable()) return fail(DecisionStatus::kFitFailed, c->fit.BriefReport());

  // 2. Linearize about (x_t, u_prev) and propagate T.
  t = Clock::now();
  ensemble::NominalStep base;
  if (options.target == DynamicsTarget::kResidual) {
    base = frame.Nominal(x_t, u_prev);
  } else {
    base.value = x_t;
    base.state = Eigen::MatrixXd::Identity(kS, kS);
    base.action = Eigen::MatrixXd::Zero(kS, kM);
  }
  if (!ensemble::LinearizeResidual(c->ensemble, x_t, u_prev, base, &c->one, &why) ||
      !ensemble::Propagate(c->one, options.horizon, &c->propagated, &why))
    return fail(DecisionStatus::kLinearizationFailed, why);
  c->spec = MakeSphereChance(frame, c->propagated, x_t, u_prev, options);
  if (!c->spec.IsValid(kM * options.horizon, &why))
    return fail(DecisionStatus::kLinearizationFailed, "chance spec: " + why);
  c->limits = ActionLimits{};
  c->limits.steps = options.horizon;
  c->limits.lower = -Eigen::VectorXd::Ones(kM);
  c->limits.upper = Eigen::VectorXd::Ones(kM);
  c->limits.max_rate = Eigen::VectorXd::Constant(kM, options.max_rate);
  c->limits.previous = u_prev;
  c->linearize_s = Seconds(t);
  return DecisionStatus::kOk;
}

namespace {

ReluNetwork ConstantNetwork(int inputs) {
  ReluNetwork constant;
  constant.layers.push_back({Eigen::MatrixXd::Zero(1, inputs), Eigen::VectorXd::Zero(1)});
  return constant;
}

}  // namespace

bool AnchorSequence(const DecisionContext& c, const DecisionOptions& options,
                    const MilpSolver& solver, FeasibleDraw* anchor, SequenceProposal* proposal) {
  SafeMilpOptions anchor_opt = options.milp;
  anchor_opt.seed = options.seed;
  anchor_opt.q_bar_samples = 1;
  anchor_opt.incumbent_samples = 0;
  anchor_opt.local_search_evaluations = 0;
  anchor_opt.max_sample_draws = 0;
  *proposal = ProposeActionSequence(ConstantNetwork(kM * options.horizon), c.limits, &c.spec, 0.0,
                                    solver, anchor_opt);
  if (!proposal->IsUsable()) return false;
  const int lv = HighestFeasibleLevel(c.spec, proposal->action);
  if (lv < 0) return false;
  *anchor = {proposal->action, lv};
  return true;
}

std::vector<FeasibleDraw> SequenceCandidates(const DecisionContext& c, const FeasibleDraw* anchor,
                                             int draws, int around_anchor, int max_sample_draws,
                                             std::mt19937_64* rng) {
  std::vector<FeasibleDraw> out;
  if (anchor != nullptr) out.push_back(*anchor);
  if (draws > 0) {
    std::vector<FeasibleDraw> d =
        DrawFeasibleSequences(c.limits, &c.spec, draws, max_sample_draws, rng);
    out.insert(out.end(), d.begin(), d.end());
  }
  if (anchor == nullptr || around_anchor <= 0) return out;
  // Perturbations of the anchor: Gaussian of std `scale` per entry, then clipped step by step to
  // the box and the rate limit from the previous action; kept when some chance level admits it.
  const double scales[] = {0.4, 0.2, 0.1, 0.05};
  const int T = c.limits.steps;
  const int per_scale = (around_anchor + 3) / 4;
  int kept = 0;
  for (double scale : scales) {
    int found = 0;
    for (int a = 0; a < 8 * per_scale && found < per_scale && kept < around_anchor; ++a) {
      Eigen::VectorXd U = anchor->action;
      Eigen::VectorXd prev = c.limits.previous;
      for (int s = 0; s < T; ++s) {
        for (int j = 0; j < kM; ++j) {
          double v = U(s * kM + j) + scale * nn::StandardNormal(rng);
          v = std::clamp(v, c.limits.lower(j), c.limits.upper(j));
          if (c.limits.max_rate.size() > 0)
            v = std::clamp(v, prev(j) - c.limits.max_rate(j), prev(j) + c.limits.max_rate(j));
          U(s * kM + j) = v;
        }
        prev = U.segment(s * kM, kM);
      }
      if (ActionLimitsViolation(c.limits, U, nullptr) > 0.0) continue;
      const int lv = HighestFeasibleLevel(c.spec, U);
      if (lv < 0) continue;
      out.push_back({U, lv});
      ++found;
      ++kept;
    }
  }
  return out;
}

double LevelReward(const LinearizedChanceSpec& spec, int level) {
  return spec.lambda * NormalQuantile(spec.confidence_levels[static_cast<std::size_t>(level)]);
}

Decision Decide(const LearningFrame& frame, const TransitionLog& log, const Eigen::VectorXd& x_t,
                const Eigen::VectorXd& u_prev, const DecisionOptions& options,
                const acquisition::AcquisitionNetwork* meta, const MilpSolver& solver) {
  const Clock::time_point start = Clock::now();
  const double cpu_start = ThreadCpuSeconds();
  Decision d;
  auto finish = [&](DecisionStatus s, std::string msg) {
    d.status = s;
    d.message = std::move(msg);
    if (s != DecisionStatus::kOk) d.action.resize(0);
    d.timings.total_s = Seconds(start);
    d.timings.total_cpu_s = ThreadCpuSeconds() - cpu_start;
    return std::move(d);
  };
  std::string why;
  const DecisionStatus input = CheckDecisionInputs(log, x_t, u_prev, options, &why);
  if (input != DecisionStatus::kOk) return finish(input, why);
  if (options.policy == AircraftPolicy::kMeta) {
    if (meta == nullptr)
      return finish(DecisionStatus::kUnavailable, "no trained aircraft acquisition network");
    const acquisition::AcquisitionNetwork::Architecture& a = meta->architecture();
    if (a.encoder.action_size != kM || a.encoder.outcome_size != kS ||
        a.query_size != kM * options.horizon)
      return finish(DecisionStatus::kInvalidInput,
                    "the acquisition network's sizes do not fit the aircraft (action 4, outcome "
                    "13, query 4*T)");
  }

  // 1-2. Refit, linearize, propagate, chance spec and limits.
  DecisionContext c;
  const DecisionStatus prepared = PrepareDecision(frame, log, x_t, u_prev, options, &c, &why);
  d.timings.refit_cpu_s = c.refit_cpu_s;
  d.fit = c.fit;
  d.ensemble = c.ensemble;  // the bench scores the refitted model even when the rule fails
  d.timings.refit_s = c.refit_s;
  d.timings.linearize_s = c.linearize_s;
  if (prepared != DecisionStatus::kOk) return finish(prepared, why);
  const LinearizedChanceSpec& spec = c.spec;
  const ActionLimits& limits = c.limits;
  const ensemble::LinearizedDynamics& one = c.one;

  // 3. Choose U.
  SafeMilpOptions milp = options.milp;
  milp.seed = options.seed;
  int level = -1;
  Clock::time_point t;
  if (options.policy == AircraftPolicy::kMeta || options.policy == AircraftPolicy::kPassive) {
    ReluNetwork q_net;
    double lambda1 = options.lambda1;
    if (options.policy == AircraftPolicy::kMeta) {
      t = Clock::now();
      const Eigen::MatrixXd steps = EncoderSteps(log, c.ensemble, options.target);
      if (!meta->encoder().CheckSteps(steps, &why))
        return finish(DecisionStatus::kInvalidInput, "history: " + why);
      acquisition::HistoryEncoder::Workspace ws;
      const Eigen::VectorXd z = meta->Encode(steps, &ws);
      q_net = meta->QNetworkForMilp(z);
      d.timings.encode_s = Seconds(t);
    } else {
      // λ1 = 0: Q does not enter; a constant network over U keeps the MILP's shape.
      q_net = ConstantNetwork(kM * options.horizon);
      lambda1 = 0.0;
    }
    t = Clock::now();
    d.milp = ProposeActionSequence(q_net, limits, &spec, lambda1, solver, milp);
    d.timings.optimize_s = Seconds(t);
    switch (d.milp.status) {
      case ProposalStatus::kOptimal: break;
      case ProposalStatus::kTimeLimit:
        // A verified incumbent, or nothing at all: the limit can stop the MILP before any
        // feasible action was found (no proof that none exists), which is the solver's failure,
        // not a verification failure of an answer.
        // SequenceProposal::IsUsable() holds only for a verified incumbent.
        if (!d.milp.IsUsable()) return finish(DecisionStatus::kSolverError, d.milp.message);
        d.time_limited = true;
        break;
      case ProposalStatus::kInfeasible:
        d.binding = d.milp.binding;
        return finish(DecisionStatus::kNoSafeAction, d.milp.message);
      case ProposalStatus::kInvalidInput:
        return finish(DecisionStatus::kInvalidInput, d.milp.message);
      case ProposalStatus::kSolverError:
        return finish(DecisionStatus::kSolverError, d.milp.message);
    }
    d.action = d.milp.action;
    d.score = d.milp.objective;
    d.binding = d.milp.binding;
    for (int k = 0; k < static_cast<int>(spec.confidence_levels.size()); ++k)
      if (spec.confidence_levels[k] == d.milp.confidence_level) level = k;
    if (options.policy == AircraftPolicy::kMeta && options.gap_candidates > 0 && level >= 0) {
      // The sampled argmax meta-training uses, on the same objective without Q̄ (outside the
      // decision's timings: a measurement, not part of the decision).
      d.milp_value = lambda1 * d.milp.q + LevelReward(spec, level);
      FeasibleDraw anchor;
      SequenceProposal anchor_milp;
      const bool have_anchor = AnchorSequence(c, options, solver, &anchor, &anchor_milp);
      std::mt19937_64 rng(eval::DeriveSeed(options.seed, 0x9a9));
      const int half = options.gap_candidates / 2;
      const std::vector<FeasibleDraw> cand =
          SequenceCandidates(c, have_anchor ? &anchor : nullptr, options.gap_candidates - half,
                             half, milp.max_sample_draws, &rng);
      for (const FeasibleDraw& k : cand) {
        const double v = lambda1 * q_net.Evaluate(k.action) + LevelReward(spec, k.level);
        if (!(v <= d.sampled_value)) d.sampled_value = v;  // NaN-initialized: first one sets it
      }
    }
  } else {
    t = Clock::now();
    std::mt19937_64 rng(milp.seed);
    const int wanted = options.policy == AircraftPolicy::kRandom ? 1 : milp.incumbent_samples;
    std::vector<FeasibleDraw> draws =
        DrawFeasibleSequences(limits, &spec, std::max(1, wanted), milp.max_sample_draws, &rng);
    if (draws.empty() || options.policy != AircraftPolicy::kRandom) {
      // The anchor: the safest sequence (the passive MILP without its sampling), so that a rule
      // always has a feasible candidate when one exists, even where rejection sampling of the
      // small feasible set finds none.
      FeasibleDraw anchor;
      SequenceProposal anchor_milp;
      if (AnchorSequence(c, options, solver, &anchor, &anchor_milp)) {
        draws.push_back(anchor);
      } else if (draws.empty() && !anchor_milp.IsUsable()) {
        d.binding = anchor_milp.binding.empty() ? "chance" : anchor_milp.binding;
        return finish(anchor_milp.status == ProposalStatus::kInfeasible
                          ? DecisionStatus::kNoSafeAction
                          : DecisionStatus::kSolverError,
                      anchor_milp.message);
      }
    }
    if (draws.empty()) {
      d.binding = "chance";
      return finish(DecisionStatus::kNoSafeAction,
                    "no sequence satisfies the hard limits and the L1 chance constraint");
    }
    Eigen::MatrixXd seen_std(log.size(), kS + kM);
    for (int i = 0; i < log.size(); ++i) {
      Eigen::VectorXd z(kS + kM);
      z << log.states[i], log.actions[i];
      seen_std.row(i) =
          (z - c.ensemble.input_mean()).cwiseQuotient(c.ensemble.input_scale()).transpose();
    }
    auto score = [&](const Eigen::VectorXd& U, int) {
      switch (options.policy) {
        case AircraftPolicy::kUncertainty: return PredictiveStd(c.ensemble, one, x_t, U);
        case AircraftPolicy::kDiversity: return Novelty(c.ensemble, one, seen_std, x_t, U);
        default: return 0.0;
      }
    };
    FeasibleDraw best = draws.front();
    double best_score = score(best.action, best.level);
    if (options.policy != AircraftPolicy::kRandom) {
      for (const FeasibleDraw& k : draws) {
        const double v = score(k.action, k.level);
        if (v > best_score) {
          best_score = v;
          best = k;
        }
      }
      if (milp.local_search_evaluations > 0)
        best =
            PatternSearch(score, limits, &spec, best, milp.local_search_evaluations, &best_score);
    }
    d.action = best.action;
    d.score = best_score;
    level = best.level;
    d.timings.optimize_s = Seconds(t);
  }
  // 4. Verify (every rule): finite, hard limits, the chance rows at the chosen level.
  t = Clock::now();
  if (level < 0 || d.action.size() != kM * options.horizon || !d.action.allFinite())
    return finish(DecisionStatus::kVerificationFailed, "no finite action at a known level");
  std::string which;
  const double tol = options.milp.feasibility_tolerance;  // the engine's own verification slack
  if (ActionLimitsViolation(limits, d.action, &which) > tol)
    return finish(DecisionStatus::kVerificationFailed, "hard limit violated (" + which + ")");
  d.confidence_level = spec.confidence_levels[level];
  int dim = -1;
  const double margin = spec.Margin(d.action, d.confidence_level, &dim);
  if (margin < -tol)
    return finish(
        DecisionStatus::kVerificationFailed,
        "the L1 chance row is violated (largest term: state entry " + std::to_string(dim) + ")");
  d.predicted_mean = spec.MeanDeviation(d.action);
  d.predicted_spread = spec.SpreadBound(d.action);
  d.predicted_l1_bound = 1.0 - margin;
  d.timings.verify_s = Seconds(t);
  return finish(DecisionStatus::kOk, d.time_limited ? "time limit: verified incumbent" : "");
}

}  // namespace safetune::aircraft
