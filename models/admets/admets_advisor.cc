#include "models/admets/admets_advisor.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "engine/eval/metrics.h"
#include "engine/safety/normal.h"
#include "models/admets/admets_replay.h"
#include "models/admets/admets_surrogate.h"
#include "models/admets/dataset.h"
#include "models/admets/rat_twin.h"

namespace safetune::admets {

namespace {

using nlohmann::json;

constexpr double kAdverseMargin = 1e-9;

std::uint64_t Fnv1a64(const std::string& s) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char c : s) {
    h ^= c;
    h *= 0x100000001b3ULL;
  }
  return h;
}

json HyperparametersJson(const gp::Hyperparameters& h) {
  json ls = json::array();
  for (int i = 0; i < h.length_scales.size(); ++i) ls.push_back(h.length_scales(i));
  return {{"mean", h.mean},
          {"length_scale", ls.size() == 1 ? ls[0] : ls},
          {"signal_std", h.signal_std},
          {"noise_std", h.noise_std}};
}

json GpJson(const gp::FitSummary& fit, int points) {
  return {{"hyperparameters", HyperparametersJson(fit.hyperparameters)},
          {"fit_status", std::string(gp::ToString(fit.status))},
          {"fit_message", fit.message},
          {"data_points", points}};
}

json SafetyJson(const SafetySpec& s) { return s.ToJson(); }

json NullableNumber(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

// The conditioned surrogate for `input`, or why not.
struct Fitted {
  std::unique_ptr<admets::AdmetsSurrogate> surrogate;
  policy::History history;
  gp::FitSummary fit;
  std::uint64_t seed = 0;
  double fit_ms = 0.0;
};

bool Fit(const AdviceInput& input, Fitted* out, std::string* why) {
  out->seed = AdmetsAdvisor::SeedFor(input);
  out->history = AdmetsAdvisor::HistoryOf(input);
  admets::AdmetsSurrogate::Options so;
  so.fit.seed = out->seed;
  const auto start = std::chrono::steady_clock::now();
  out->surrogate = std::make_unique<admets::AdmetsSurrogate>(input.space, so);
  if (out->history.empty()) {
    // No data: the GP prior (Update needs at least one point); nothing is safe yet.
    out->fit.status = gp::FitStatus::kConverged;
    out->fit.message = "no data: the prior";
    out->fit.hyperparameters = out->surrogate->gp().hyperparameters();
  } else if (!out->surrogate->Update(out->history, &out->fit)) {
    *why = "the GP cannot be conditioned on the stored observations: " + out->fit.message;
    return false;
  }
  out->fit_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return true;
}

}  // namespace

AdmetsAdvisor::AdmetsAdvisor(std::optional<admets::AdmetsArtifacts> artifacts,
                             std::string load_error)
    : artifacts_(std::move(artifacts)), load_error_(std::move(load_error)) {
  if (artifacts_) artifact_sha256_ = artifacts_->acquisition_sha256;
}

std::string UnknownPolicyMessage(const std::string& name) {
  std::string names;
  for (std::string_view n : AdmetsPolicyNames()) names += " " + std::string(n);
  return "unknown policy '" + name + "' (one of:" + names + ")";
}

bool AdmetsAdvisor::IsKnownPolicy(const std::string& name) {
  const auto& names = admets::AdmetsPolicyNames();
  return std::find(names.begin(), names.end(), name) != names.end();
}

std::unique_ptr<policy::Policy> AdmetsAdvisor::MakePolicy(
    const std::string& name, const admets::AdmetsPolicyOptions& options, std::string* why) const {
  const admets::AdmetsArtifacts none;
  std::unique_ptr<policy::Policy> p =
      admets::MakeAdmetsPolicy(name, artifacts_ ? *artifacts_ : none, options, why);
  if (!p && !artifacts_ && !load_error_.empty()) *why += " (" + load_error_ + ")";
  return p;
}

bool AdmetsAdvisor::IsAvailable(const std::string& name, double lambda1, std::string* why) const {
  admets::AdmetsPolicyOptions po;
  po.lambda1 = lambda1;
  return MakePolicy(name, po, why) != nullptr;
}

std::uint64_t AdmetsAdvisor::SeedFor(const AdviceInput& input) {
  const std::uint64_t base =
      eval::DeriveSeed(static_cast<std::uint64_t>(input.session_seed), Fnv1a64(input.session_id));
  return eval::DeriveSeed(base, static_cast<std::uint64_t>(input.observation_count)) &
         ((std::uint64_t{1} << 53) - 1);
}

policy::History AdmetsAdvisor::HistoryOf(const AdviceInput& input) {
  policy::History h;
  for (const AdviceObservation& o : input.observations) {
    if (!o.ds) continue;
    if (o.status == "completed") {
      h.push_back({o.amplitude, *o.ds});
    } else if (o.status == "adverse") {
      h.push_back({o.amplitude, std::min(*o.ds, input.safety.threshold - kAdverseMargin)});
    }
  }
  return h;
}

double AdmetsAdvisor::RiskSpentBy(const json& provenance) {
  if (!provenance.is_object()) return 0.0;
  if (provenance.contains("risk") && provenance.at("risk").is_object())
    return provenance.at("risk").value("spends", 0.0);
  const std::string basis = provenance.value("safety_basis", std::string("certified"));
  return basis == "certified" ? provenance.value("epsilon", 0.0) : 0.0;
}

policy::SafetyLimits AdmetsAdvisor::DecisionLimits(const AdviceInput& input,
                                                   std::optional<RiskStep>* step) {
  policy::SafetyLimits limits = admets::LimitsFromSpec(input.safety, input.space);
  if (step != nullptr) step->reset();
  if (!input.safety.session_risk) return limits;
  RiskBudget b;
  b.session_risk = *input.safety.session_risk;
  b.planned_steps = input.safety.planned_steps;
  b.epsilon = input.safety.epsilon;
  const RiskStep s =
      NextRiskStep(b, std::max(0.0, input.risk_spent), std::max(0, input.consumed_suggestions));
  if (s.exhausted) {
    limits.allow_certified = false;
  } else {
    limits.epsilon = s.epsilon;
  }
  if (step != nullptr) *step = s;
  return limits;
}

Advice AdmetsAdvisor::SuggestFor(const AdviceInput& input) const {
  Advice a;
  const auto start = std::chrono::steady_clock::now();
  admets::AdmetsPolicyOptions po;
  po.lambda1 = input.lambda1;
  std::string why;
  std::unique_ptr<policy::Policy> p = MakePolicy(input.policy, po, &why);
  if (!p) {
    a.status = Advice::Status::kPolicyUnavailable;
    a.code = "policy_unavailable";
    a.message = "policy '" + input.policy + "' cannot run on this server: " + why;
    return a;
  }
  Fitted f;
  if (!Fit(input, &f, &why)) {
    a.status = Advice::Status::kModelFailure;
    a.code = "model_failure";
    a.message = why;
    return a;
  }
  std::optional<RiskStep> risk;
  const policy::SafetyLimits limits = DecisionLimits(input, &risk);
  policy::ProposeOptions options;
  options.seed = eval::DeriveSeed(f.seed, 1);
  options.want_lp_text = input.want_lp_text;
  const auto propose_start = std::chrono::steady_clock::now();
  const policy::Proposal proposal = p->Propose(f.history, f.surrogate->model(), limits, options);
  const auto stop = std::chrono::steady_clock::now();
  const std::optional<double> last_safe = policy::LastSafeSetting(f.history, limits.threshold);
  const double propose_ms = std::chrono::duration<double, std::milli>(stop - propose_start).count();
  a.stages = {{"gp_fit", f.fit_ms / 1000.0}, {"propose", propose_ms / 1000.0}};

  a.provenance = {
      {"policy", input.policy},
      {"seed", f.seed},
      {"lambda1", input.lambda1},
      {"epsilon", input.safety.epsilon},
      {"safety", SafetyJson(input.safety)},
      {"space", {{"min", input.space.min}, {"max", input.space.max}, {"step", input.space.step}}},
      {"observation_count", input.observation_count},
      {"last_safe_setting", last_safe ? json(*last_safe) : json(nullptr)},
      {"gp", GpJson(f.fit, static_cast<int>(f.history.size()))},
      {"artifact", artifact_sha256_.empty() ? json(nullptr) : json{{"sha256", artifact_sha256_}}},
      {"safe_set_size", proposal.safe_set_size},
      {"timing_ms",
       {{"fit", f.fit_ms},
        {"propose", propose_ms},
        {"total", std::chrono::duration<double, std::milli>(stop - start).count()}}},
  };
  // The confidence rule the chance constraint was decided with (the session's
  // safety.confidence, or the default), and the multiplier z it gave for this history and ε.
  a.provenance["confidence"] = ConfidenceJson(limits.confidence);
  a.provenance["confidence"]["z"] =
      limits.confidence.Multiplier(limits.epsilon, static_cast<int>(f.history.size()));
  if (risk) {
    // What this suggestion spends (a declared-safe one nothing) and what is left after it.
    const double spends =
        proposal.IsUsable() && proposal.safety_basis == "certified" ? risk->epsilon : 0.0;
    a.provenance["risk"] = {{"session_risk", *input.safety.session_risk},
                            {"planned_steps", input.safety.planned_steps},
                            {"suggestions_before", input.consumed_suggestions},
                            {"epsilon_t", risk->epsilon},
                            {"exhausted", risk->exhausted},
                            {"spent_before", risk->spent},
                            {"spends", spends},
                            {"spent_after", risk->spent + spends},
                            {"left_after", std::max(0.0, risk->left - spends)}};
  } else {
    a.provenance["risk"] = nullptr;
  }
  if (proposal.status == policy::ProposalStatus::kNoSafeSetting) {
    a.status = Advice::Status::kNoSafeSetting;
    a.code = "no_safe_setting";
    a.message = proposal.message;
    a.provenance["reason"] = proposal.reason;
    return a;
  }
  if (proposal.status == policy::ProposalStatus::kSolverError) {
    a.status = Advice::Status::kSolverFailure;
    a.code = "solver_failure";
    a.message = proposal.BriefReport();
    return a;
  }
  if (proposal.status != policy::ProposalStatus::kOk) {
    a.status = Advice::Status::kInvalidInput;
    a.code = "policy_failure";
    a.message = proposal.BriefReport();
    return a;
  }
  a.status = Advice::Status::kOk;
  a.setting = {{"amplitude", proposal.setting}};
  a.provenance["grid_index"] = proposal.grid_index;
  a.provenance["predicted"] = {{"ds_mean", proposal.predicted_mean},
                               {"ds_std", proposal.predicted_std},
                               {"probability_safe", proposal.probability_safe},
                               {"da_mean", proposal.setting * proposal.predicted_mean}};
  // Why the setting is allowed: declared safe by the clinician, or certified by the chance
  // constraint (Pr(DS >= threshold) >= 1 − ε under the GP); the probability is reported either way.
  a.provenance["safety_basis"] = proposal.safety_basis;
  a.provenance["certified"] = proposal.certified;
  a.provenance["acquisition"] = NullableNumber(proposal.acquisition);
  a.provenance["binding_constraint"] = proposal.binding_constraint;
  a.provenance["milp"] = nullptr;
  if (proposal.milp) {
    const policy::MilpDetails& m = *proposal.milp;
    a.provenance["milp"] = {{"lambda1", m.lambda1},
                            {"q", m.q},
                            {"q_bar", m.q_bar},
                            {"objective", m.objective},
                            {"prob_term", m.prob_term},
                            {"solver_status", m.solver_status},
                            {"mip_gap", NullableNumber(m.mip_gap)},
                            {"nodes", m.nodes},
                            {"solver_seconds", m.solver_seconds},
                            {"variables", m.variables},
                            {"rows", m.rows},
                            {"binaries", m.binaries}};
    a.lp_text = m.lp_text;
    a.stages.push_back({"milp_solve", m.solver_seconds});
  }
  // What the stored provenance says it spends (the rule RiskSpentBy reads it back with).
  a.risk_spends = RiskSpentBy(a.provenance);
  return a;
}

std::optional<json> AdmetsAdvisor::PosteriorFor(const AdviceInput& input, std::string* code,
                                                std::string* why) const {
  Fitted f;
  if (!Fit(input, &f, why)) {
    *code = "model_failure";
    return std::nullopt;
  }
  const policy::GridModel& m = f.surrogate->model();
  // The limits of the next decision (the risk budget's ε_t when one is set).
  const policy::SafetyLimits limits = DecisionLimits(input, nullptr);
  const policy::SafeSet safe = policy::ComputeSafeSet(m, limits, f.history);
  json grid = json::array(), mean = json::array(), sd = json::array(), lower = json::array(),
       upper = json::array(), prob = json::array(), safe_flags = json::array(),
       safe_set = json::array(), allowed = json::array(), declared = json::array();
  for (int g = 0; g < m.size(); ++g) {
    grid.push_back(m.grid(g));
    mean.push_back(m.mean(g));
    sd.push_back(m.std(g));
    lower.push_back(m.mean(g) - safe.z * m.std(g));
    upper.push_back(m.mean(g) + safe.z * m.std(g));
    prob.push_back(safe.prob_safe(g));
    // Safe: certified or declared safe, inside the hard limits (no step limit).
    const bool s = safe.IsSafe(g) && safe.hard_ok[static_cast<std::size_t>(g)];
    safe_flags.push_back(s);
    if (s) safe_set.push_back(m.grid(g));
    if (safe.declared[static_cast<std::size_t>(g)]) declared.push_back(m.grid(g));
  }
  for (int g : safe.allowed) allowed.push_back(m.grid(g));
  const int est = eval::ModelSafeOptimumIndex(m, safe);
  json optimum = nullptr;
  if (est >= 0) {
    optimum = {{"amplitude", m.grid(est)},
               {"ds_mean", m.mean(est)},
               {"ds_std", m.std(est)},
               {"da_mean", m.ObjectiveMean(est)},
               {"probability_safe", safe.prob_safe(est)}};
  }
  const std::optional<double> last_safe = policy::LastSafeSetting(f.history, limits.threshold);
  return json{{"grid", grid},
              {"mean", mean},
              {"std", sd},
              {"z", safe.z},
              {"lower", lower},
              {"upper", upper},
              {"probability_safe", prob},
              {"safe", safe_flags},
              {"safe_set", safe_set},
              {"allowed", allowed},
              {"declared_safe", declared},
              {"optimum", optimum},
              {"last_safe_setting", last_safe ? json(*last_safe) : json(nullptr)},
              {"safety", SafetyJson(input.safety)},
              {"observation_count", input.observation_count},
              {"seed", f.seed},
              {"gp", GpJson(f.fit, static_cast<int>(f.history.size()))}};
}

std::vector<std::string> AdmetsAdvisor::PolicyNames() const {
  std::vector<std::string> names;
  for (std::string_view n : AdmetsPolicyNames()) names.emplace_back(n);
  return names;
}

std::string AdmetsAdvisor::DefaultPolicy() const { return std::string(kDefaultAdmetsPolicy); }

PolicyCheck AdmetsAdvisor::CheckPolicy(const std::string& name, double lambda) const {
  PolicyCheck c;
  if (!IsKnownPolicy(name)) {
    c.status = PolicyCheck::Status::kUnknown;
    c.message = UnknownPolicyMessage(name);
    c.field = "policy";
    return c;
  }
  std::string why;
  // An invalid lambda1 is the request's fault (the options' own check says so); anything else
  // MakePolicy refuses is a missing artifact, the server's.
  admets::AdmetsPolicyOptions options;
  options.lambda1 = lambda;
  if (!options.IsValid(&why)) {
    c.status = PolicyCheck::Status::kInvalidParameter;
    c.message = why;
    c.field = "lambda1";
    return c;
  }
  if (!IsAvailable(name, lambda, &why)) {
    c.status = PolicyCheck::Status::kUnavailable;
    c.message = "policy '" + name + "': " + why;
    c.field = "policy";
    return c;
  }
  c.status = PolicyCheck::Status::kOk;
  return c;
}

AdviceInput AdmetsAdvisor::InputOf(const SessionSnapshot& session) {
  AdviceInput in;
  in.session_id = session.session_id;
  in.session_seed = session.seed;
  in.policy = session.policy;
  in.lambda1 = session.config.lambda;
  in.space = AdmetsModelType::SpaceOf(session.config);
  in.safety = AdmetsModelType::SafetyOf(session.config);
  in.observation_count = session.observation_count;
  in.want_lp_text = session.want_lp_text;
  for (const SessionObservation& o : session.observations) {
    AdviceObservation a;
    a.amplitude = o.setting.at("amplitude").get<double>();
    a.status = o.status;
    if (o.outcome) a.ds = o.outcome->at("ds").get<double>();
    in.observations.push_back(a);
  }
  // The risk budget's state: what the consumed suggestions spent (each one's risk_spends).
  in.consumed_suggestions = static_cast<int>(session.consumed_suggestions);
  in.risk_spent = session.risk_spent;
  return in;
}

Advice AdmetsAdvisor::Suggest(const SessionSnapshot& session) const {
  return SuggestFor(InputOf(session));
}

AdvisorResult AdmetsAdvisor::Posterior(const SessionSnapshot& session) const {
  AdvisorResult r;
  std::optional<json> posterior = PosteriorFor(InputOf(session), &r.code, &r.message);
  if (!posterior) {
    r.status = AdvisorResult::Status::kModelFailure;
    r.field = "observations";
    return r;
  }
  r.status = AdvisorResult::Status::kOk;
  r.value = std::move(*posterior);
  return r;
}

namespace {

AdvisorResult DatasetError(AdvisorResult::Status status, std::string code, std::string message,
                           std::string field) {
  AdvisorResult r;
  r.status = status;
  r.code = std::move(code);
  r.message = std::move(message);
  r.field = std::move(field);
  return r;
}

SessionObservation DatasetRow(double amplitude, double ds) {
  return {json{{"amplitude", amplitude}}, json{{"ds", ds}}, "completed"};
}

// JSON rows [{subject, amplitude, ds}, ...]; the server has checked the array, its size and
// each row's subject.
AdvisorResult ReadRows(const json& rows, ReplayRequest* out) {
  using S = AdvisorResult::Status;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const std::string path = "rows[" + std::to_string(i) + "]";
    const json& r = rows[i];
    for (auto it = r.begin(); it != r.end(); ++it) {
      if (it.key() != "subject" && it.key() != "amplitude" && it.key() != "ds") {
        return DatasetError(S::kMalformedRequest, "unknown_field",
                            "unknown field '" + it.key() + "'", path + "." + it.key());
      }
    }
    for (const char* k : {"amplitude", "ds"}) {
      if (!r.contains(k) || !r.at(k).is_number()) {
        return DatasetError(S::kMalformedRequest, "invalid_argument",
                            path + "." + k + " must be a number", path + "." + k);
      }
    }
    const double amplitude = r.at("amplitude").get<double>();
    const double ds = r.at("ds").get<double>();
    if (!(amplitude >= 0.0 && amplitude <= 20.0)) {
      return DatasetError(S::kInvalidRequest, "", path + ".amplitude must be in [0, 20] V",
                          path + ".amplitude");
    }
    if (!(ds >= -1.0 && ds <= 1.0)) {
      return DatasetError(S::kInvalidRequest, "", path + ".ds must be in [-1, 1]", path + ".ds");
    }
    out->subjects[r.at("subject").get<std::string>()].push_back(DatasetRow(amplitude, ds));
  }
  return DatasetError(S::kOk, "", "", "");
}

AdvisorResult ReadCsv(const ReplayDataset& dataset, ReplayRequest* out) {
  using S = AdvisorResult::Status;
  DatasetOptions dopt;
  dopt.subject_column = dataset.options.value("subject_column", dopt.subject_column);
  dopt.amplitude_column = dataset.options.value("amplitude_column", dopt.amplitude_column);
  dopt.ds_column = dataset.options.value("ds_column", dopt.ds_column);
  dopt.max_rows = static_cast<std::size_t>(dataset.max_rows);
  DatasetSummary ds;
  std::optional<Dataset> parsed = ParseDatasetCsv(*dataset.csv, dopt, &ds);
  if (!parsed) {
    if (ds.status == DatasetStatus::kTooLarge) {
      return DatasetError(S::kTooLarge, "too_many_rows",
                          "the dataset has more than " + std::to_string(dataset.max_rows) +
                              " rows; at most " + std::to_string(dataset.max_rows) +
                              " are accepted",
                          "rows");
    }
    return DatasetError(
        S::kInvalidRequest, "invalid_dataset",
        (ds.line > 0 ? "line " + std::to_string(ds.line) + ": " : std::string()) + ds.message,
        dataset.csv_field);
  }
  for (const auto& [subject, samples] : parsed->subjects) {
    std::vector<SessionObservation>& rows = out->subjects[subject];
    rows.reserve(samples.size());
    for (const Sample& s : samples) rows.push_back(DatasetRow(s.amplitude, s.ds));
  }
  return DatasetError(S::kOk, "", "", "");
}

}  // namespace

std::vector<std::string> AdmetsAdvisor::ReplayDatasetOptions() const {
  return {"subject_column", "amplitude_column", "ds_column"};
}

AdvisorResult AdmetsAdvisor::ReadReplayDataset(ReplayRequest* request) const {
  request->subjects.clear();
  return request->dataset.csv ? ReadCsv(request->dataset, request)
                              : ReadRows(request->dataset.rows, request);
}

AdvisorResult AdmetsAdvisor::Replay(const ReplayRequest& request) const {
  AdvisorResult r;
  Dataset dataset;
  for (const auto& [subject, rows] : request.subjects) {
    std::vector<Sample>& samples = dataset.subjects[subject];
    samples.reserve(rows.size());
    for (const SessionObservation& o : rows) {
      samples.push_back({o.setting.at("amplitude").get<double>(),
                         o.outcome ? o.outcome->at("ds").get<double>() : 0.0});
    }
  }
  RatTwinSummary ts;
  const std::optional<RatTwin> twin =
      RatTwin::FromDataset(dataset, request.subject, RatTwinOptions{}, &ts);
  if (!twin) {
    r.status = AdvisorResult::Status::kInvalidRequest;
    r.code = "invalid_subject";
    r.message = ts.BriefReport();
    r.field = "subject";
    return r;
  }
  AdmetsPolicyOptions po;
  po.lambda1 = request.lambda;
  std::string why;
  std::unique_ptr<policy::Policy> policy = MakePolicy(request.policy, po, &why);
  if (!policy) {
    r.status = AdvisorResult::Status::kPolicyUnavailable;
    r.code = "policy_unavailable";
    r.message = why;
    r.field = "policy";
    return r;
  }
  ReplayOptions options;
  options.steps = request.steps;
  options.trials = request.trials;
  options.seed = request.seed;
  ReplaySummary rs;
  const std::optional<ReplayResult> result = RunReplay(*twin, *policy, options, &rs);
  if (!result) {
    r.status = AdvisorResult::Status::kInvalidRequest;
    r.code = std::string(ToString(rs.status));
    r.message = rs.BriefReport();
    r.field = "subject";
    return r;
  }
  r.status = AdvisorResult::Status::kOk;
  r.value = ToJson(*result);
  return r;
}

}  // namespace safetune::admets
