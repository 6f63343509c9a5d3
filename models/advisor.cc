#include "models/advisor.h"

namespace safetune {

std::string_view ToString(Advice::Status status) {
  switch (status) {
    case Advice::Status::kOk: return "ok";
    case Advice::Status::kNoSafeSetting: return "no_safe_setting";
    case Advice::Status::kPolicyUnavailable: return "policy_unavailable";
    case Advice::Status::kModelFailure: return "model_failure";
    case Advice::Status::kInvalidInput: return "invalid_input";
    case Advice::Status::kSolverFailure: return "solver_failure";
  }
  return "unknown";
}

std::string Advice::BriefReport() const {
  if (IsUsable()) {
    return "ok: " + setting.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  }
  return std::string(ToString(status)) + ": " + message;
}

namespace {

AdvisorResult Unsupported(std::string_view model_type, std::string_view what) {
  AdvisorResult r;
  r.status = AdvisorResult::Status::kUnsupported;
  r.code = "unsupported";
  r.message = "model type '" + std::string(model_type) + "' has no " + std::string(what);
  r.field = "model_type";
  return r;
}

}  // namespace

AdvisorResult Advisor::Posterior(const SessionSnapshot&) const {
  return Unsupported(model_type(), "posterior");
}

AdvisorResult Advisor::ReadReplayDataset(ReplayRequest*) const {
  return Unsupported(model_type(), "replays");
}

AdvisorResult Advisor::Replay(const ReplayRequest&) const {
  return Unsupported(model_type(), "replays");
}

}  // namespace safetune
