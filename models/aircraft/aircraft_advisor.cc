#include "models/aircraft/aircraft_advisor.h"

#include <chrono>
#include <cmath>
#include <fstream>
#include <iterator>

#include "engine/eval/metrics.h"
#include "models/aircraft/aircraft_training.h"
#include "models/sha256.h"

namespace safetune::aircraft {

namespace {

using nlohmann::json;

std::uint64_t Fnv1a64(const std::string& s) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char c : s) {
    h ^= c;
    h *= 0x100000001b3ULL;
  }
  return h;
}

json Finite(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }

json Named(const Eigen::VectorXd& v) {
  json out = json::object();
  for (int i = 0; i < static_cast<int>(SphereNames().size()) && i < v.size(); ++i) {
    out[SphereNames()[static_cast<std::size_t>(i)]] = Finite(v(i));
  }
  return out;
}

json VectorJson(const Eigen::VectorXd& v) {
  json out = json::array();
  for (int i = 0; i < v.size(); ++i) out.push_back(Finite(v(i)));
  return out;
}

Advice Failure(Advice::Status status, std::string code, std::string message) {
  Advice a;
  a.status = status;
  a.code = std::move(code);
  a.message = std::move(message);
  return a;
}

// The last action applied: the last step of the last observation with data (the trim's, zero,
// before any).
Eigen::VectorXd LastAction(const LearningFrame& frame, const SessionSnapshot& s) {
  for (auto it = s.observations.rbegin(); it != s.observations.rend(); ++it) {
    if (!it->outcome) continue;
    const json& steps = it->setting.at("steps");
    if (!steps.empty()) return ScaledAction(frame, PhysicalOf(steps.back()));
  }
  return Eigen::VectorXd::Zero(LearningFrame::kControlSize);
}

Advice::Status StatusOf(DecisionStatus s) {
  switch (s) {
    case DecisionStatus::kOk: return Advice::Status::kOk;
    case DecisionStatus::kNoSafeAction: return Advice::Status::kNoSafeSetting;
    case DecisionStatus::kUnavailable: return Advice::Status::kPolicyUnavailable;
    case DecisionStatus::kTooFewTransitions:
    case DecisionStatus::kFitFailed:
    case DecisionStatus::kLinearizationFailed: return Advice::Status::kModelFailure;
    case DecisionStatus::kSolverError:
    case DecisionStatus::kVerificationFailed: return Advice::Status::kSolverFailure;
    case DecisionStatus::kInvalidInput: break;
  }
  return Advice::Status::kInvalidInput;
}

json FitJson(const ensemble::FitSummary& f) {
  return {{"status", ToString(f.status)},
          {"message", f.message},
          {"samples", f.num_samples},
          {"members", f.members.size()},
          {"underdetermined", f.underdetermined},
          {"seconds", f.fit_seconds}};
}

json MilpJson(const Decision& d) {
  const SequenceProposal& m = d.milp;
  if (m.num_variables == 0) return nullptr;  // not solved (a sampled rule without the anchor)
  return {{"status", ToString(m.status)},     {"objective", Finite(m.objective)},
          {"prob_term", Finite(m.prob_term)}, {"mip_gap", Finite(m.solver.gap)},
          {"nodes", m.solver.nodes},          {"solver_seconds", m.solver.seconds},
          {"variables", m.num_variables},     {"rows", m.num_rows},
          {"binaries", m.num_binaries}};
}

}  // namespace

std::optional<AircraftMetaArtifact> LoadAircraftMetaArtifact(const std::filesystem::path& directory,
                                                             std::string* why) {
  const std::filesystem::path file = directory / kAircraftMetaFile;
  auto fail = [&](const std::string& msg) -> std::optional<AircraftMetaArtifact> {
    if (why) *why = file.string() + ": " + msg;
    return std::nullopt;
  };
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec)) {
    return fail(std::filesystem::exists(file, ec) ? "not a regular file" : "does not exist");
  }
  std::ifstream in(file, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (!in.good() && !in.eof()) return fail("cannot be read");
  const nlohmann::json doc = nlohmann::json::parse(bytes, nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded()) return fail("not valid JSON");
  std::string inner;
  std::optional<AircraftArtifact> artifact = AircraftArtifactFromJson(doc, &inner);
  if (!artifact) return fail(inner);
  AircraftMetaArtifact meta;
  meta.sha256 = Sha256Hex(bytes);
  if (meta.sha256.empty()) return fail("SHA-256 failed");
  meta.horizon = artifact->network.architecture().query_size / LearningFrame::kControlSize;
  meta.metadata = std::move(artifact->metadata);
  meta.network =
      std::make_shared<const acquisition::AcquisitionNetwork>(std::move(artifact->network));
  return meta;
}

AircraftAdvisor::AircraftAdvisor(std::optional<AircraftMetaArtifact> meta, std::string meta_error)
    : meta_(std::move(meta)) {
  if (!meta_ && !meta_error.empty()) meta_error_ = std::move(meta_error);
}

std::vector<std::string> AircraftAdvisor::PolicyNames() const {
  return AircraftModelType().PolicyNames();
}

std::string AircraftAdvisor::DefaultPolicy() const { return AircraftModelType().DefaultPolicy(); }

PolicyCheck AircraftAdvisor::CheckPolicy(const std::string& name, double lambda) const {
  PolicyCheck c;
  AircraftPolicy p;
  if (!FromString(name, &p)) {
    c.status = PolicyCheck::Status::kUnknown;
    std::string list;
    for (const std::string& n : PolicyNames()) list += " " + n;
    c.message = "unknown policy '" + name + "' (one of:" + list + ")";
    c.field = "policy";
    return c;
  }
  if (p == AircraftPolicy::kMeta && !meta_) {
    c.status = PolicyCheck::Status::kUnavailable;
    c.message = "policy 'meta' needs the trained aircraft acquisition network (" + meta_error_ +
                "; use uncertainty, passive, diversity or random)";
    c.field = "policy";
    return c;
  }
  if (!(lambda >= 0.0 && std::isfinite(lambda))) {
    c.status = PolicyCheck::Status::kInvalidParameter;
    c.message = "lambda1 must be finite and >= 0";
    c.field = "lambda1";
    return c;
  }
  c.status = PolicyCheck::Status::kOk;
  return c;
}

std::uint64_t AircraftAdvisor::SeedFor(const SessionSnapshot& s) {
  const std::uint64_t base =
      eval::DeriveSeed(static_cast<std::uint64_t>(s.seed), Fnv1a64(s.session_id));
  return eval::DeriveSeed(base, static_cast<std::uint64_t>(s.observation_count)) &
         ((std::uint64_t{1} << 53) - 1);
}

TransitionLog AircraftAdvisor::LogOf(const LearningFrame& frame, const SessionSnapshot& s) {
  TransitionLog log;
  for (const SessionObservation& o : s.observations) {
    if (!o.outcome) continue;  // failed / aborted: nothing was flown
    const json& steps = o.setting.at("steps");
    const json& states = o.outcome->at("states");
    for (std::size_t k = 0; k < steps.size() && k + 1 < states.size(); ++k) {
      const Eigen::VectorXd x = frame.StateFromObservation(ObservationOf(states[k]));
      const Eigen::VectorXd next = frame.StateFromObservation(ObservationOf(states[k + 1]));
      const Eigen::VectorXd u = ScaledAction(frame, PhysicalOf(steps[k]));
      log.Add(x, u, next, frame.NominalNext(x, u));
    }
  }
  return log;
}

Advice AircraftAdvisor::Suggest(const SessionSnapshot& s) const {
  const auto start = std::chrono::steady_clock::now();
  AircraftPolicy policy;
  if (!FromString(s.policy, &policy)) {
    return Failure(Advice::Status::kInvalidInput, "policy_failure",
                   "unknown aircraft policy '" + s.policy + "'");
  }
  if (policy == AircraftPolicy::kMeta && !meta_) {
    return Failure(Advice::Status::kPolicyUnavailable, "policy_unavailable",
                   "policy 'meta' cannot run on this server: it needs the trained aircraft "
                   "acquisition network (" +
                       meta_error_ + "; use uncertainty, passive, diversity or random)");
  }
  if (!s.state.is_object()) {
    return Failure(Advice::Status::kInvalidInput, "policy_failure", "the ask carries no state");
  }
  const AircraftConfig config = AircraftModelType::ConfigOf(s.config);
  if (policy == AircraftPolicy::kMeta && config.horizon != meta_->horizon) {
    return Failure(Advice::Status::kPolicyUnavailable, "policy_unavailable",
                   "policy 'meta': the loaded acquisition network (" +
                       std::string(kAircraftMetaFile) + ", sha256 " + meta_->sha256.substr(0, 12) +
                       ") was trained for horizon " + std::to_string(meta_->horizon) +
                       " and this session's space.horizon is " + std::to_string(config.horizon) +
                       " (use a baseline, or a network trained for that horizon)");
  }
  const bool uses_meta = policy == AircraftPolicy::kMeta;
  std::string why;
  const std::shared_ptr<const LearningFrame> frame = AircraftModelType::FrameFor(config, &why);
  if (frame == nullptr) {
    return Failure(Advice::Status::kModelFailure, "model_failure",
                   "the session's reference cannot be trimmed: " + why);
  }
  const TransitionLog log = LogOf(*frame, s);
  const Eigen::VectorXd x_t = frame->StateFromObservation(ObservationOf(s.state));
  const Eigen::VectorXd u_prev = LastAction(*frame, s);

  DecisionOptions opt;
  opt.policy = policy;
  opt.horizon = config.horizon;
  opt.epsilon = config.epsilon;
  opt.lambda1 = config.lambda;
  opt.max_rate = config.max_rate;
  opt.seed = SeedFor(s);
  const Decision d =
      Decide(*frame, log, x_t, u_prev, opt, uses_meta ? meta_->network.get() : nullptr, solver_);
  const double total_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();

  Advice a;
  a.status = StatusOf(d.status);
  a.code = d.IsUsable() ? "" : std::string(ToString(d.status));
  a.message = d.message;
  a.stages = {{"ensemble_fit", d.timings.refit_s}, {"decide", d.timings.decision_s()}};
  a.provenance = {
      {"policy", s.policy},
      {"seed", opt.seed},
      {"lambda1", opt.lambda1},
      {"epsilon", opt.epsilon},
      {"horizon", opt.horizon},
      {"hold_seconds", frame->hold_seconds()},
      {"max_rate", opt.max_rate},
      {"observation_count", s.observation_count},
      {"transitions", log.size()},
      {"state", s.state},
      {"u_prev", VectorJson(u_prev)},
      {"l1_distance", Finite(frame->L1Distance(x_t))},
      {"fit", FitJson(d.fit)},
      {"artifact", uses_meta
                       ? json{{"file", std::string(kAircraftMetaFile)}, {"sha256", meta_->sha256}}
                       : json(nullptr)},
      {"timing_ms",
       {{"fit", 1e3 * d.timings.refit_s},
        {"decide", 1e3 * d.timings.decision_s()},
        {"encode", 1e3 * d.timings.encode_s},
        {"total", total_ms}}},
  };
  if (a.status == Advice::Status::kNoSafeSetting) {
    a.code = "no_safe_setting";
    a.provenance["reason"] = d.binding.empty() ? std::string("no_safe_action") : d.binding;
    a.provenance["last_safe_setting"] = nullptr;
    return a;
  }
  if (a.status == Advice::Status::kModelFailure) {
    a.code = "model_failure";
    if (d.status == DecisionStatus::kTooFewTransitions) {
      a.message = "too few transitions to learn from (" + std::to_string(log.size()) +
                  ", at least " + std::to_string(opt.min_transitions) +
                  " needed): tell the transitions flown so far as observations first";
    }
    return a;
  }
  if (!a.IsUsable()) return a;
  json steps = json::array();
  for (int k = 0; k < opt.horizon; ++k) {
    steps.push_back(StepJson(
        *frame, d.action.segment(LearningFrame::kControlSize * k, LearningFrame::kControlSize)));
  }
  a.setting = {{"steps", std::move(steps)}};
  a.provenance["action_scaled"] = VectorJson(d.action);
  a.provenance["confidence_level"] = d.confidence_level;
  a.provenance["return_probability"] = d.confidence_level;
  a.provenance["predicted"] = {{"mean", Named(d.predicted_mean)},
                               {"band", Named(d.predicted_spread)},
                               {"l1_bound", Finite(d.predicted_l1_bound)}};
  const bool solved = MilpJson(d) != nullptr;
  a.provenance["q"] = solved ? Finite(d.milp.q) : json(nullptr);
  a.provenance["q_bar"] = solved ? Finite(d.milp.q_bar) : json(nullptr);
  a.provenance["milp"] = MilpJson(d);
  a.provenance["score"] = Finite(d.score);
  a.provenance["binding"] = d.binding;
  a.provenance["time_limited"] = d.time_limited;
  return a;
}

}  // namespace safetune::aircraft
