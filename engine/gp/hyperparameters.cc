#include "engine/gp/hyperparameters.h"

#include <cassert>
#include <cmath>
#include <numbers>

#include "engine/common/json_double.h"

namespace safetune::gp {

Eigen::VectorXd Hyperparameters::ToLogVector() const {
  const int d = input_dim();
  Eigen::VectorXd theta(NumHyperparameters(d));
  theta[MeanIndex()] = mean;
  for (int k = 0; k < d; ++k) theta[LogLengthScaleIndex(k)] = std::log(length_scales[k]);
  theta[LogSignalStdIndex(d)] = std::log(signal_std);
  theta[LogNoiseStdIndex(d)] = std::log(noise_std);
  return theta;
}

Hyperparameters Hyperparameters::FromLogVector(const Eigen::VectorXd& theta, int input_dim) {
  assert(theta.size() == NumHyperparameters(input_dim));
  Hyperparameters h;
  h.mean = theta[MeanIndex()];
  h.length_scales.resize(input_dim);
  for (int k = 0; k < input_dim; ++k) h.length_scales[k] = std::exp(theta[LogLengthScaleIndex(k)]);
  h.signal_std = std::exp(theta[LogSignalStdIndex(input_dim)]);
  h.noise_std = std::exp(theta[LogNoiseStdIndex(input_dim)]);
  return h;
}

bool Hyperparameters::IsValid(std::string* why) const {
  auto fail = [why](const std::string& msg) {
    if (why) *why = msg;
    return false;
  };
  if (!std::isfinite(mean)) return fail("hyperparameters.mean must be finite");
  if (length_scales.size() == 0) return fail("hyperparameters.length_scales must not be empty");
  for (Eigen::Index k = 0; k < length_scales.size(); ++k) {
    if (!(length_scales[k] > 0.0 && std::isfinite(length_scales[k]))) {
      return fail("hyperparameters.length_scales[" + std::to_string(k) +
                  "] must be positive and finite");
    }
  }
  if (!(signal_std > 0.0 && std::isfinite(signal_std))) {
    return fail("hyperparameters.signal_std must be positive and finite");
  }
  if (!(noise_std > 0.0 && std::isfinite(noise_std))) {
    return fail("hyperparameters.noise_std must be positive and finite");
  }
  return true;
}

double GaussianPrior::LogDensity(double x) const {
  const double z = x - mean;
  return -0.5 * z * z / variance - 0.5 * std::log(2.0 * std::numbers::pi * variance);
}

double HyperPrior::LogDensity(const Eigen::Ref<const Eigen::VectorXd>& theta,
                              double* gradient) const {
  const int d = static_cast<int>(theta.size()) - 3;
  assert(d >= 1);
  double total = 0.0;
  auto add = [&](const std::optional<GaussianPrior>& p, int index) {
    if (!p) return;
    total += p->LogDensity(theta[index]);
    if (gradient) gradient[index] -= (theta[index] - p->mean) / p->variance;
  };
  add(mean, MeanIndex());
  for (int k = 0; k < d; ++k) add(log_length_scale, LogLengthScaleIndex(k));
  add(log_signal_std, LogSignalStdIndex(d));
  add(log_noise_std, LogNoiseStdIndex(d));
  return total;
}

bool HyperPrior::IsValid(std::string* why) const {
  auto check = [why](const std::optional<GaussianPrior>& p, const char* name) {
    if (!p) return true;
    if (!std::isfinite(p->mean) || !(p->variance > 0.0 && std::isfinite(p->variance))) {
      if (why) *why = std::string("prior.") + name + " needs a finite mean and a positive variance";
      return false;
    }
    return true;
  };
  return check(mean, "mean") && check(log_length_scale, "log_length_scale") &&
         check(log_signal_std, "log_signal_std") && check(log_noise_std, "log_noise_std");
}

HyperPrior SafeOptAdmetsPrior() {
  HyperPrior p;
  p.mean = GaussianPrior{0.157, 0.036};
  p.log_length_scale = GaussianPrior{0.585, 0.0075};
  p.log_signal_std = GaussianPrior{-1.123, 0.076};
  p.log_noise_std = GaussianPrior{-1.109, 0.034};
  return p;
}

nlohmann::json ToJson(const Hyperparameters& h) {
  return nlohmann::json{{"mean", h.mean},
                        {"length_scales", VectorToJson(h.length_scales)},
                        {"signal_std", h.signal_std},
                        {"noise_std", h.noise_std}};
}

namespace {

std::optional<double> FiniteNumber(const nlohmann::json& j, const char* key, std::string* why) {
  if (!j.is_object() || !j.contains(key) || !j.at(key).is_number() ||
      !std::isfinite(j.at(key).get<double>())) {
    if (why) *why = std::string("'") + key + "' must be a finite number";
    return std::nullopt;
  }
  return j.at(key).get<double>();
}

nlohmann::json PriorToJson(const std::optional<GaussianPrior>& p) {
  if (!p) return nullptr;
  return nlohmann::json{{"mean", p->mean}, {"variance", p->variance}};
}

bool PriorFromJson(const nlohmann::json& j, const char* key, std::optional<GaussianPrior>* out,
                   std::string* why) {
  if (!j.contains(key) || j.at(key).is_null()) {
    out->reset();
    return true;
  }
  std::string inner;
  std::optional<double> mean = FiniteNumber(j.at(key), "mean", &inner);
  std::optional<double> variance = FiniteNumber(j.at(key), "variance", &inner);
  if (!mean || !variance) {
    if (why) *why = std::string("prior.") + key + ": " + inner;
    return false;
  }
  *out = GaussianPrior{*mean, *variance};
  return true;
}

}  // namespace

std::optional<Hyperparameters> HyperparametersFromJson(const nlohmann::json& j, std::string* why) {
  Hyperparameters h;
  std::optional<double> mean = FiniteNumber(j, "mean", why);
  if (!mean) return std::nullopt;
  std::optional<double> signal = FiniteNumber(j, "signal_std", why);
  if (!signal) return std::nullopt;
  std::optional<double> noise = FiniteNumber(j, "noise_std", why);
  if (!noise) return std::nullopt;
  if (!j.contains("length_scales")) {
    if (why) *why = "'length_scales' is missing";
    return std::nullopt;
  }
  std::string inner;
  std::optional<Eigen::VectorXd> ls = VectorFromJson(j.at("length_scales"), &inner);
  if (!ls) {
    if (why) *why = "length_scales: " + inner;
    return std::nullopt;
  }
  h.mean = *mean;
  h.signal_std = *signal;
  h.noise_std = *noise;
  h.length_scales = *ls;
  if (!h.IsValid(why)) return std::nullopt;
  return h;
}

nlohmann::json ToJson(const HyperPrior& p) {
  return nlohmann::json{{"mean", PriorToJson(p.mean)},
                        {"log_length_scale", PriorToJson(p.log_length_scale)},
                        {"log_signal_std", PriorToJson(p.log_signal_std)},
                        {"log_noise_std", PriorToJson(p.log_noise_std)}};
}

std::optional<HyperPrior> HyperPriorFromJson(const nlohmann::json& j, std::string* why) {
  if (!j.is_object()) {
    if (why) *why = "prior must be an object";
    return std::nullopt;
  }
  HyperPrior p;
  if (!PriorFromJson(j, "mean", &p.mean, why) ||
      !PriorFromJson(j, "log_length_scale", &p.log_length_scale, why) ||
      !PriorFromJson(j, "log_signal_std", &p.log_signal_std, why) ||
      !PriorFromJson(j, "log_noise_std", &p.log_noise_std, why)) {
    return std::nullopt;
  }
  if (!p.IsValid(why)) return std::nullopt;
  return p;
}

}  // namespace safetune::gp
