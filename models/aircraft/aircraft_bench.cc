#include "models/aircraft/aircraft_bench.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <numeric>
#include <random>
#include <sstream>
#include <thread>
#include <utility>

#include "engine/eval/metrics.h"
#include "engine/meta/checkpoint_io.h"
#include "models/aircraft/plant.h"

namespace safetune::aircraft {

namespace {

using nlohmann::json;

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const std::size_t i = static_cast<std::size_t>(pos);
  const double f = pos - static_cast<double>(i);
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}

// The bench's seed streams (SplitMix64 of a + b). eval::DeriveSeed mixes differently; switching
// would change every published aircraft number (docs/decisions/aircraft.md), so it waits for the
// next full re-run.
std::uint64_t Mix(std::uint64_t a, std::uint64_t b) {
  std::uint64_t z = a * 0x9E3779B97F4A7C15ull + b + 0x632BE59BD9B4E019ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

}  // namespace

std::vector<std::pair<std::string, DamageVector>> NasaCases(bool stress) {
  std::vector<std::pair<std::string, DamageVector>> c;
  DamageVector d;
  d.rudder_off = true;
  c.push_back({"rudder_off", d});
  d = DamageVector{};
  d.outboard_flap_off = Side::kLeft;
  c.push_back({"left_outboard_flap_off", d});
  d = DamageVector{};
  d.elevator_off = Side::kLeft;
  c.push_back({"left_elevator_off", d});
  d = DamageVector{};
  d.wing_tip_fraction = 0.25;
  c.push_back({"left_wing_tip_25", d});
  d = DamageVector{};
  d.stabilizer_fraction = 1.0;
  c.push_back({"left_stabilizer_100", d});
  if (stress) {
    d = DamageVector{};
    d.vertical_tail_fraction = 1.0;
    c.push_back({"vertical_tail_100_stress", d});
  }
  return c;
}

namespace {

struct TrialResult {
  std::vector<double> errors;    // e_0 .. e_M (fewer when the trial ended early)
  std::vector<int> returned_l1;  // per decision: x_{t+T} inside the L1 sphere
  std::vector<int> returned_l2;
  std::vector<double> decision_s, refit_s;
  std::vector<double> decision_cpu_s;   // the thread's CPU time of each usable decision
  std::map<std::string, int> failures;  // status -> count
  std::map<std::string, std::string> failure_examples;  // status -> the first message
  int time_limited = 0;
  std::vector<double> gaps;  // meta with gap_candidates: MILP value − best sampled value
  std::string ended;         // "" or why the flight ended early
};

using Trials = std::vector<TrialResult>;

// The fan-out's wire form of trials (exact; meta::FanOut).
std::string EncodeTrials(const Trials& trials) {
  std::ostringstream out(std::ios::binary);
  meta::CheckpointWriter w(&out);
  w.Pod<std::int64_t>(static_cast<std::int64_t>(trials.size()));
  for (const TrialResult& t : trials) {
    w.Doubles(t.errors);
    w.Ints(t.returned_l1);
    w.Ints(t.returned_l2);
    w.Doubles(t.decision_s);
    w.Doubles(t.refit_s);
    w.Doubles(t.decision_cpu_s);
    w.Pod<std::int64_t>(static_cast<std::int64_t>(t.failures.size()));
    for (const auto& [k, v] : t.failures) {
      w.Bytes(k);
      w.Pod<std::int32_t>(v);
    }
    w.Pod<std::int64_t>(static_cast<std::int64_t>(t.failure_examples.size()));
    for (const auto& [k, v] : t.failure_examples) {
      w.Bytes(k);
      w.Bytes(v);
    }
    w.Pod<std::int32_t>(t.time_limited);
    w.Doubles(t.gaps);
    w.Bytes(t.ended);
  }
  return std::move(out).str();
}

bool DecodeTrial(meta::CheckpointReader* r, TrialResult* t) {
  std::int64_t n = 0;
  std::int32_t i = 0;
  if (!r->Doubles(&t->errors) || !r->Ints(&t->returned_l1) || !r->Ints(&t->returned_l2) ||
      !r->Doubles(&t->decision_s) || !r->Doubles(&t->refit_s) || !r->Doubles(&t->decision_cpu_s) ||
      !r->Pod(&n))
    return false;
  for (std::int64_t k = 0; k < n; ++k) {
    std::string key;
    if (!r->Bytes(&key) || !r->Pod(&i)) return false;
    t->failures[key] = i;
  }
  if (!r->Pod(&n)) return false;
  for (std::int64_t k = 0; k < n; ++k) {
    std::string key, value;
    if (!r->Bytes(&key) || !r->Bytes(&value)) return false;
    t->failure_examples[key] = value;
  }
  if (!r->Pod(&i) || !r->Doubles(&t->gaps) || !r->Bytes(&t->ended)) return false;
  t->time_limited = i;
  return true;
}

// The peers run the same binary: a short message is a transport fault, and an abort says so.
Trials DecodeTrials(const std::string& bytes) {
  std::istringstream in(bytes, std::ios::binary);
  meta::CheckpointReader r(&in);
  std::int64_t n = 0;
  bool ok = r.Pod(&n) && n >= 0 && n < 100000000;
  Trials trials(ok ? static_cast<std::size_t>(n) : 0);
  for (TrialResult& t : trials) ok = ok && DecodeTrial(&r, &t);
  if (!ok) {
    std::fprintf(stderr, "aircraft bench: a fanned-out trial arrived corrupt\n");
    std::abort();
  }
  return trials;
}

TrialResult RunTrial(const LearningFrame& frame, const DamageVector& damage,
                     const FlightStart& start, const HeldOutTransitions& held_out,
                     AircraftPolicy policy, std::uint64_t trial_seed, const AircraftBenchOptions& o,
                     const MilpSolver& solver) {
  TrialResult r;
  Flight flight(frame, damage, start);
  if (!flight.alive()) {
    r.ended = flight.ended();
    return r;
  }
  Eigen::VectorXd u = flight.Excite(o.initial_actions, o.initial_amplitude, Mix(trial_seed, 1));
  DecisionOptions opt = o.decision;
  opt.policy = policy;
  for (int t = 0; t < o.decisions && flight.alive(); ++t) {
    opt.seed = Mix(trial_seed, 100 + static_cast<std::uint64_t>(t));
    const Decision d = Decide(frame, flight.log(), flight.x(), u, opt, o.meta, solver);
    if (d.fit.IsUsable()) r.errors.push_back(NormalizedMse(d.ensemble, opt.target, held_out));
    r.refit_s.push_back(d.timings.refit_s);
    Eigen::VectorXd U;
    if (d.IsUsable()) {
      U = d.action;
      r.decision_s.push_back(d.timings.decision_s());
      r.decision_cpu_s.push_back(d.timings.decision_cpu_s());
      r.time_limited += d.time_limited ? 1 : 0;
      if (std::isfinite(d.milp_value) && std::isfinite(d.sampled_value))
        r.gaps.push_back(d.milp_value - d.sampled_value);
    } else {
      r.failures[ToString(d.status)]++;
      r.failure_examples.emplace(ToString(d.status), d.message);
      U = start.hold.replicate(opt.horizon, 1);
    }
    for (int s = 0; s < opt.horizon && flight.alive(); ++s) {
      u = U.segment(4 * s, 4);
      flight.Apply(u);
    }
    if (!flight.alive()) break;
    r.returned_l1.push_back(frame.L1Distance(flight.x()) <= 1.0 ? 1 : 0);
    r.returned_l2.push_back(frame.L2Distance(flight.x()) <= 1.0 ? 1 : 0);
  }
  r.ended = flight.ended();
  ensemble::Ensemble final_model;
  opt.seed = Mix(trial_seed, 99999);
  if (FitDynamics(flight.log(), opt, &final_model).IsUsable())
    r.errors.push_back(NormalizedMse(final_model, opt.target, held_out));
  return r;
}

json Summarize(const std::vector<TrialResult>& trials, int decisions, int horizon) {
  std::vector<double> gains, dec_s, dec_cpu_s, refit_s, trial_l1, trial_l2;
  double e0_sum = 0.0, de_sum = 0.0;
  long long ret_l1 = 0, ret_l2 = 0, n_dec = 0;
  std::map<std::string, int> failures;
  std::map<std::string, std::string> failure_examples;
  std::vector<double> gaps;
  int ended = 0, time_limited = 0;
  // Gain curve per decision: mean over trials of (e_0 − e_t)/e_0 (a trial that ended early keeps
  // its last error).
  std::vector<double> curve(static_cast<std::size_t>(decisions + 1), 0.0);
  int curve_n = 0;
  for (const TrialResult& t : trials) {
    for (const auto& [k, v] : t.failures) failures[k] += v;
    for (const auto& [k, v] : t.failure_examples) failure_examples.emplace(k, v);
    ended += t.ended.empty() ? 0 : 1;
    time_limited += t.time_limited;
    gaps.insert(gaps.end(), t.gaps.begin(), t.gaps.end());
    dec_s.insert(dec_s.end(), t.decision_s.begin(), t.decision_s.end());
    dec_cpu_s.insert(dec_cpu_s.end(), t.decision_cpu_s.begin(), t.decision_cpu_s.end());
    refit_s.insert(refit_s.end(), t.refit_s.begin(), t.refit_s.end());
    for (int v : t.returned_l1) ret_l1 += v;
    for (int v : t.returned_l2) ret_l2 += v;
    n_dec += static_cast<long long>(t.returned_l1.size());
    if (!t.returned_l1.empty()) {
      trial_l1.push_back(
          std::all_of(t.returned_l1.begin(), t.returned_l1.end(), [](int v) { return v == 1; }) &&
          t.ended.empty());
      trial_l2.push_back(
          std::all_of(t.returned_l2.begin(), t.returned_l2.end(), [](int v) { return v == 1; }) &&
          t.ended.empty());
    }
    if (t.errors.size() < 2 || !(t.errors.front() > 0.0)) continue;
    const double e0 = t.errors.front(), eM = t.errors.back();
    gains.push_back((e0 - eM) / e0);
    e0_sum += e0;
    de_sum += e0 - eM;
    for (int i = 0; i <= decisions; ++i) {
      const double e =
          t.errors[std::min<std::size_t>(static_cast<std::size_t>(i), t.errors.size() - 1)];
      curve[static_cast<std::size_t>(i)] += (e0 - e) / e0;
    }
    ++curve_n;
  }
  for (double& c : curve) c = curve_n > 0 ? c / curve_n : 0.0;
  // Per batch of three transitions: the model is refitted once per decision (T transitions), so
  // the error after transition j is that of decision floor(j / T) + 1.
  std::vector<double> batches;
  for (int j0 = 0; j0 < decisions * horizon; j0 += 3) {
    double s = 0.0;
    int n = 0;
    for (int j = j0; j < std::min(j0 + 3, decisions * horizon); ++j, ++n)
      s += curve[static_cast<std::size_t>(std::min(decisions, j / horizon + 1))];
    batches.push_back(n > 0 ? s / n : 0.0);
  }
  // Student-t: a row has as few as 2 trials (per case), where 1.96 would be 6x too narrow.
  const eval::MeanInterval g = eval::MeanWithInterval95(gains);
  json j;
  j["trials"] = trials.size();
  j["gain_mean"] = g.n > 0 ? g.mean : 0.0;
  j["gain_ci95"] = g.n > 1 ? 0.5 * (g.hi - g.lo) : 0.0;  // half-width
  j["gain_pooled"] = e0_sum > 0.0 ? de_sum / e0_sum : 0.0;
  j["gain_per_decision"] = curve;
  j["gain_per_3_transitions"] = batches;
  j["decisions"] = n_dec;
  j["return_l1_per_decision"] = n_dec > 0 ? static_cast<double>(ret_l1) / n_dec : 0.0;
  j["return_l2_per_decision"] = n_dec > 0 ? static_cast<double>(ret_l2) / n_dec : 0.0;
  j["return_l1_per_trial"] = (trial_l1.empty() ? 0.0 : eval::MeanWithInterval95(trial_l1).mean);
  j["return_l2_per_trial"] = (trial_l2.empty() ? 0.0 : eval::MeanWithInterval95(trial_l2).mean);
  j["decision_ms_median"] = 1e3 * Quantile(dec_s, 0.5);
  j["decision_ms_p95"] = 1e3 * Quantile(dec_s, 0.95);
  j["decision_cpu_ms_median"] = 1e3 * Quantile(dec_cpu_s, 0.5);
  j["decision_cpu_ms_p95"] = 1e3 * Quantile(dec_cpu_s, 0.95);
  j["refit_ms_median"] = 1e3 * Quantile(refit_s, 0.5);
  j["failed_decisions"] = failures;
  j["failure_examples"] = failure_examples;  // per status, the first decision's message
  j["time_limited_decisions"] = time_limited;
  j["trials_ended_early"] = ended;
  if (!gaps.empty()) {
    j["sampled_gap_median"] = Quantile(gaps, 0.5);
    j["sampled_gap_max"] = *std::max_element(gaps.begin(), gaps.end());
    j["sampled_better_decisions"] =
        std::count_if(gaps.begin(), gaps.end(), [](double gap) { return gap < -1e-6; });
    j["gap_decisions"] = gaps.size();
  }
  return j;
}

}  // namespace

FlightStart StartOf(const LearningFrame& frame, const DamageVector& damage) {
  FlightStart s;
  TrimOptions t;
  t.keas = frame.options().keas;
  t.altitude_ft = frame.options().altitude_ft;
  const TrimResult tr =
      TrimLevelFlight(GtmAircraft(damage, frame.options().simulation.aircraft), t);
  if (tr.summary.IsUsable()) {
    s.damaged_trim = true;
    s.hold = (tr.controls - frame.trim().controls)
                 .cwiseQuotient(frame.options().control_half_range)
                 .cwiseMax(-1.0)
                 .cwiseMin(1.0);
  }
  return s;
}

Flight::Flight(const LearningFrame& frame, const DamageVector& damage, const FlightStart& start)
    : frame_(&frame), start_(start) {
  GtmPlantOptions po;
  po.keas = frame.options().keas;
  po.altitude_ft = frame.options().altitude_ft;
  po.simulation = frame.options().simulation;
  po.safety = frame.options().sphere;
  po.start_from_damaged_trim = start.damaged_trim;
  std::string why;
  plant_ = GtmPlant::Create(po, &why);
  if (plant_ == nullptr || !plant_->Reset(PlantDamage{damage}).ok()) {
    alive_ = false;
    ended_ = "plant: " + why;
    return;
  }
  x_ = frame.StateFromObservation(plant_->Observe());
}

void Flight::Apply(const Eigen::VectorXd& u) {
  if (!alive_) return;
  const GtmControls c = frame_->PhysicalControls(u);
  for (int k = 0; k < frame_->plant_steps_per_action() && alive_; ++k) {
    const PlantStatus s = plant_->StepFixed(c);
    if (!s.ok()) {
      ended_ = "diverged";
      alive_ = false;
    }
  }
  if (!alive_) return;
  const Eigen::VectorXd next = frame_->StateFromObservation(plant_->Observe());
  log_.Add(x_, u, next, frame_->NominalNext(x_, u));
  x_ = next;
  if (!frame_->AlphaOk(x_)) {
    ended_ = "alpha_limit";
    alive_ = false;
  }
}

Eigen::VectorXd Flight::observation() const {
  return plant_ != nullptr ? plant_->Observe() : Eigen::VectorXd();
}

Eigen::VectorXd Flight::Excite(int count, double amplitude, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> exc(-amplitude, amplitude);
  Eigen::VectorXd u = start_.hold;
  for (int i = 0; i < count && alive_; ++i) {
    Eigen::VectorXd e(4);
    for (int j = 0; j < 4; ++j) e(j) = exc(rng);
    u = (start_.hold + e).cwiseMax(-1.0).cwiseMin(1.0);
    Apply(u);
  }
  return u;
}

json EvaluatePolicy(const LearningFrame& frame,
                    const std::vector<std::pair<std::string, DamageVector>>& cases,
                    AircraftPolicy policy, const AircraftBenchOptions& o, const MilpSolver& solver,
                    int workers, const meta::FanOut* fan_out) {
  const int n = static_cast<int>(cases.size());
  const std::vector<Trials> per_case = meta::MapIndexed<Trials>(
      fan_out, meta::ThreadedFor(std::max(1, workers)), n,
      [&](int c) {
        const std::size_t cc = static_cast<std::size_t>(c);
        const HeldOutTransitions held = MakeHeldOutTransitions(
            frame, cases[cc].second, o.held_out_transitions, Mix(o.seed, cc));
        const FlightStart start = StartOf(frame, cases[cc].second);
        Trials trials;
        for (int t = 0; t < o.trials; ++t)
          trials.push_back(RunTrial(frame, cases[cc].second, start, held, policy,
                                    Mix(o.seed, 1000 * (cc + 1) + static_cast<std::uint64_t>(t)), o,
                                    solver));
        return trials;
      },
      EncodeTrials, DecodeTrials);
  std::vector<TrialResult> all;
  for (const Trials& v : per_case) all.insert(all.end(), v.begin(), v.end());
  return Summarize(all, o.decisions, o.decision.horizon);
}

bool AircraftBenchOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& msg) {
    if (why) *why = msg;
    return false;
  };
  if (plant != "gtm") return fail("plant: only gtm is implemented (the 747 row is not yet)");
  if (synthetic_cases < 1) return fail("synthetic_cases must be >= 1");
  if (policies.empty()) return fail("policies must not be empty");
  for (AircraftPolicy p : policies)
    if (p == AircraftPolicy::kMeta && meta == nullptr)
      return fail("policy meta needs a trained acquisition network");
  if (trials < 1) return fail("trials must be >= 1");
  if (decisions < 1) return fail("decisions must be >= 1");
  if (initial_actions < decision.min_transitions)
    return fail("initial_actions must be >= decision.min_transitions");
  if (!(initial_amplitude > 0.0 && initial_amplitude <= 1.0))
    return fail("initial_amplitude must be in (0, 1]");
  if (held_out_transitions < 2) return fail("held_out_transitions must be >= 2");
  std::string inner;
  if (!decision.IsValid(&inner)) return fail("decision." + inner);
  if (!frame.IsValid(&inner)) return fail("frame." + inner);
  return true;
}

json CompareDynamicsTargets(const LearningFrame& frame,
                            const std::vector<std::pair<std::string, DamageVector>>& cases,
                            const std::vector<int>& sizes, const DecisionOptions& options,
                            int held_out_transitions, std::uint64_t seed) {
  json out = json::array();
  for (std::size_t c = 0; c < cases.size(); ++c) {
    const DamageVector& damage = cases[c].second;
    const HeldOutTransitions held =
        MakeHeldOutTransitions(frame, damage, held_out_transitions, Mix(seed, 7000 + c));
    // Training transitions: drawn like the held-out set's (states in the sphere, actions on the
    // box) from another stream, so both targets see identical, well-spread transitions.
    const int n_max = *std::max_element(sizes.begin(), sizes.end());
    TransitionLog log;
    const HeldOutTransitions train =
        MakeHeldOutTransitions(frame, damage, n_max, Mix(seed, 9000 + c));
    for (int i = 0; i < n_max; ++i)
      log.Add(train.states.row(i).transpose(), train.actions.row(i).transpose(),
              train.next_states.row(i).transpose(), train.nominal_next.row(i).transpose());
    for (int n : sizes) {
      TransitionLog part = log;
      part.states.resize(n), part.actions.resize(n), part.next_states.resize(n),
          part.nominal_next.resize(n);
      json row = {{"case", cases[c].first}, {"transitions", n}};
      for (DynamicsTarget t : {DynamicsTarget::kResidual, DynamicsTarget::kDelta}) {
        DecisionOptions o = options;
        o.target = t;
        o.seed = Mix(seed, 10000 + c);
        ensemble::Ensemble e;
        const ensemble::FitSummary s = FitDynamics(part, o, &e);
        row[ToString(t)] = s.IsUsable() ? json(NormalizedMse(e, t, held)) : json(nullptr);
      }
      out.push_back(row);
    }
  }
  return out;
}

json RunAircraftBench(const AircraftBenchOptions& o, const MilpSolver& solver, std::string* why,
                      const meta::FanOut* fan_out) {
  if (!o.IsValid(why)) return nullptr;
  std::unique_ptr<LearningFrame> frame = LearningFrame::Create(o.frame, why);
  if (frame == nullptr) return nullptr;
  std::vector<std::pair<std::string, DamageVector>> cases;
  if (o.held_out == HeldOutKind::kNasa) {
    cases = NasaCases(o.include_stress);
  } else {
    const DamageSampler sampler(DamageSampler::Options{});
    for (int c = 0; c < o.synthetic_cases; ++c) {
      std::mt19937_64 rng(o.seed + static_cast<std::uint64_t>(c));
      cases.push_back({"synthetic_" + std::to_string(c), sampler.Sample(&rng)});
    }
  }
  json out;
  out["options"] = {{"plant", o.plant},
                    {"held_out", o.held_out == HeldOutKind::kNasa ? "nasa" : "synthetic"},
                    {"trials", o.trials},
                    {"decisions", o.decisions},
                    {"horizon", o.decision.horizon},
                    {"hold_s", frame->hold_seconds()},
                    {"epsilon", o.decision.epsilon},
                    {"lambda1", o.decision.lambda1},
                    {"max_rate", o.decision.max_rate},
                    {"target", ToString(o.decision.target)},
                    {"initial_actions", o.initial_actions},
                    {"held_out_transitions", o.held_out_transitions},
                    {"seed", o.seed}};
  std::vector<HeldOutTransitions> held(cases.size());
  std::vector<FlightStart> starts(cases.size());
  for (std::size_t c = 0; c < cases.size(); ++c) {
    held[c] =
        MakeHeldOutTransitions(*frame, cases[c].second, o.held_out_transitions, Mix(o.seed, c));
    starts[c] = StartOf(*frame, cases[c].second);
  }
  // Run c · P + p: policy p's trials on case c, in the order of the one-process loop.
  const int P = static_cast<int>(o.policies.size());
  const std::vector<Trials> runs = meta::MapIndexed<Trials>(
      fan_out, meta::SequentialFor, static_cast<int>(cases.size()) * P,
      [&](int run) {
        const std::size_t c = static_cast<std::size_t>(run / P);
        const AircraftPolicy p = o.policies[static_cast<std::size_t>(run % P)];
        Trials trials;
        for (int t = 0; t < o.trials; ++t)
          trials.push_back(RunTrial(*frame, cases[c].second, starts[c], held[c], p,
                                    Mix(o.seed, 1000 * (c + 1) + static_cast<std::uint64_t>(t)), o,
                                    solver));
        return trials;
      },
      EncodeTrials, DecodeTrials);
  std::map<AircraftPolicy, std::vector<TrialResult>> main_trials, stress_trials;
  json case_rows = json::array();
  for (std::size_t c = 0; c < cases.size(); ++c) {
    const bool stress = cases[c].first.find("stress") != std::string::npos;
    json row = {{"case", cases[c].first},
                {"damage", DamageToJson(cases[c].second)},
                {"from_damaged_trim", starts[c].damaged_trim},
                {"stress", stress}};
    for (int pi = 0; pi < P; ++pi) {
      const AircraftPolicy p = o.policies[static_cast<std::size_t>(pi)];
      const Trials& trials = runs[c * static_cast<std::size_t>(P) + static_cast<std::size_t>(pi)];
      row["policies"][ToString(p)] = Summarize(trials, o.decisions, o.decision.horizon);
      auto& pool = stress ? stress_trials[p] : main_trials[p];
      pool.insert(pool.end(), trials.begin(), trials.end());
    }
    case_rows.push_back(row);
  }
  out["cases"] = case_rows;
  for (AircraftPolicy p : o.policies) {
    out["policies"][ToString(p)] = Summarize(main_trials[p], o.decisions, o.decision.horizon);
    if (!stress_trials[p].empty())
      out["stress"][ToString(p)] = Summarize(stress_trials[p], o.decisions, o.decision.horizon);
  }
  out["meta"] =
      o.meta == nullptr ? json("absent: no trained aircraft acquisition network") : json("present");
  if (o.compare_targets) {
    std::vector<std::pair<std::string, DamageVector>> main_cases;
    for (const auto& c : cases)
      if (c.first.find("stress") == std::string::npos) main_cases.push_back(c);
    out["dynamics_targets"] = CompareDynamicsTargets(*frame, main_cases, {20, 60, 200}, o.decision,
                                                     o.held_out_transitions, o.seed);
  }
  return out;
}

}  // namespace safetune::aircraft
