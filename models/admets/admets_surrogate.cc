#include "models/admets/admets_surrogate.h"

#include <cassert>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

namespace safetune::admets {

namespace {

constexpr double kInf() { return std::numeric_limits<double>::infinity(); }

Eigen::MatrixXd AsColumn(const Eigen::VectorXd& v) {
  Eigen::MatrixXd m(v.size(), 1);
  m.col(0) = v;
  return m;
}

}  // namespace

Eigen::VectorXd GridOf(const AmplitudeSpace& space) {
  const long count = static_cast<long>(std::floor((space.max - space.min) / space.step + 0.5)) + 1;
  Eigen::VectorXd g(std::max(count, 0L));
  for (long i = 0; i < count; ++i) g(i) = space.min + static_cast<double>(i) * space.step;
  return g;
}

policy::ConfidenceOptions AdmetsConfidence() {
  policy::ConfidenceOptions c;
  c.quantile = policy::ConfidenceOptions::Quantile::kGrowingBeta;
  c.beta_scale = 0.35;
  return c;
}

std::optional<policy::ConfidenceOptions> ReadConfidence(const nlohmann::json& confidence,
                                                        FieldError* error) {
  const std::string path = "safety.confidence";
  if (!confidence.is_object()) {
    *error = {path, "must be an object like {\"rule\": \"student_t\"} (or null: the default rule)",
              FieldError::Kind::kMalformed, "invalid_type"};
    return std::nullopt;
  }
  if (!RejectUnknownMembers(confidence, {"rule", "scale", "monotone"}, path, error))
    return std::nullopt;
  policy::ConfidenceOptions c = AdmetsConfidence();
  if (confidence.contains("rule")) {
    const nlohmann::json& r = confidence.at("rule");
    const std::optional<policy::ConfidenceOptions::Quantile> q =
        r.is_string() ? policy::QuantileFromString(r.get<std::string>()) : std::nullopt;
    if (!r.is_string() || !q) {
      *error = {path + ".rule", "must be one of \"gaussian\", \"student_t\", \"growing_beta\"",
                r.is_string() ? FieldError::Kind::kInvalidValue : FieldError::Kind::kMalformed,
                r.is_string() ? "" : "invalid_type"};
      return std::nullopt;
    }
    c.quantile = *q;
  }
  const bool scaled = c.quantile == policy::ConfidenceOptions::Quantile::kGrowingBeta;
  if (!scaled) c.beta_scale = 1.0;  // unused by the other rules
  if (confidence.contains("scale") && !confidence.at("scale").is_null()) {
    if (!scaled) {
      *error = {path + ".scale", "applies to rule \"growing_beta\" only (null or absent for \"" +
                                     std::string(policy::ToString(c.quantile)) + "\")"};
      return std::nullopt;
    }
    double scale = 0.0;
    if (!ReadOptionalNumber(confidence, "scale", path, -kInf(), kInf(), &scale, error))
      return std::nullopt;
    if (!(scale > 0.0 && scale <= kMaxConfidenceScale)) {
      char buf[64];
      std::snprintf(buf, sizeof buf, "must be in (0, %g]", kMaxConfidenceScale);
      *error = {path + ".scale", buf};
      return std::nullopt;
    }
    c.beta_scale = scale;
  }
  if (confidence.contains("monotone")) {
    const nlohmann::json& m = confidence.at("monotone");
    if (!m.is_boolean()) {
      *error = {path + ".monotone", "must be true or false", FieldError::Kind::kMalformed,
                "invalid_type"};
      return std::nullopt;
    }
    c.monotone = m.get<bool>();
  }
  return c;
}

nlohmann::json ConfidenceJson(const policy::ConfidenceOptions& c) {
  const bool scaled = c.quantile == policy::ConfidenceOptions::Quantile::kGrowingBeta;
  return {{"rule", std::string(policy::ToString(c.quantile))},
          {"scale", scaled ? nlohmann::json(c.beta_scale) : nlohmann::json(nullptr)},
          {"monotone", c.monotone}};
}

policy::ConfidenceOptions ConfidenceOf(const SafetySpec& spec) {
  if (spec.confidence.is_null()) return AdmetsConfidence();
  FieldError error;
  const std::optional<policy::ConfidenceOptions> c = ReadConfidence(spec.confidence, &error);
  if (!c) throw std::runtime_error("stored " + error.field + ": " + error.message);
  return *c;
}

policy::SafetyLimits LimitsFromSpec(const SafetySpec& spec, const AmplitudeSpace& space) {
  policy::SafetyLimits l;
  l.confidence = ConfidenceOf(spec);
  l.threshold = spec.threshold;
  l.epsilon = spec.epsilon;
  l.hard_min = space.min;
  l.hard_max = spec.hard_max;
  l.max_step = spec.max_step;
  l.declared_safe = spec.safe_settings;
  if (spec.safe_below) l.declared_safe_below = *spec.safe_below;
  return l;
}

bool AdmetsSurrogate::Options::IsValid(std::string* why) const {
  if (!fit.IsValid(why)) {
    *why = "fit: " + *why;
    return false;
  }
  return true;
}

AdmetsSurrogate::AdmetsSurrogate(const AmplitudeSpace& space, const Options& options)
    : options_(options),
      grid_(GridOf(space)),
      gp_(gp::AdmetsGpOptions()),
      predictor_(AsColumn(grid_)) {
  std::string why;
  assert(options_.IsValid(&why) && grid_.size() >= 1);
  (void)why;
  model_ = policy::MakeGridModel(gp_, predictor_.Update(gp_), grid_, grid_);
}

bool AdmetsSurrogate::Update(const policy::History& history, gp::FitSummary* fit) {
  gp::FitSummary local;
  gp::FitSummary& out = fit != nullptr ? *fit : local;
  const int n = static_cast<int>(history.size());
  const int have = gp_.num_observations();
  bool appended = false;
  if (!options_.refit_hyperparameters && n == have + 1 && have > 0) {
    const Eigen::MatrixXd x = gp_.inputs();
    const Eigen::VectorXd y = gp_.outputs();
    bool prefix = true;
    for (int i = 0; i < have && prefix; ++i) {
      prefix = x(i, 0) == history[static_cast<std::size_t>(i)].setting &&
               y(i) == history[static_cast<std::size_t>(i)].outcome;
    }
    if (prefix) {
      const gp::ConditionSummary c = gp_.AddObservation(
          Eigen::VectorXd::Constant(1, history.back().setting), history.back().outcome);
      if (!c.IsUsable()) {
        out.status = gp::FitStatus::kFailed;
        out.message = c.BriefReport();
        return false;
      }
      appended = true;
    }
  }
  if (!appended) {
    Eigen::MatrixXd x(n, 1);
    Eigen::VectorXd y(n);
    for (int i = 0; i < n; ++i) {
      x(i, 0) = history[static_cast<std::size_t>(i)].setting;
      y(i) = history[static_cast<std::size_t>(i)].outcome;
    }
    const gp::ConditionSummary c = gp_.SetData(x, y);
    if (!c.IsUsable()) {
      out.status = gp::FitStatus::kFailed;
      out.message = c.BriefReport();
      return false;
    }
    if (options_.refit_hyperparameters) {
      // A failed fit leaves the hyperparameters as they were (still a valid model); *fit says so.
      out = gp_.Fit(options_.fit);
    }
  }
  if (!options_.refit_hyperparameters || appended) {
    out.status = gp::FitStatus::kConverged;
    out.message = "hyperparameters held fixed";
    out.hyperparameters = gp_.hyperparameters();
  }
  model_ = policy::MakeGridModel(gp_, predictor_.Update(gp_), grid_, grid_);
  return true;
}

}  // namespace safetune::admets
