#include "engine/nn/adam.h"

#include <cassert>
#include <cmath>

namespace safetune::nn {

const char* ToString(AdamStepStatus status) {
  switch (status) {
    case AdamStepStatus::kApplied: return "applied";
    case AdamStepStatus::kNonFiniteGradient: return "non_finite_gradient";
  }
  return "unknown";
}

bool Adam::Options::IsValid(std::string* why) const {
  auto fail = [&](const char* msg) {
    if (why) *why = msg;
    return false;
  };
  if (!std::isfinite(learning_rate) || learning_rate <= 0.0)
    return fail("learning_rate must be finite and > 0");
  if (!std::isfinite(beta1) || beta1 < 0.0 || beta1 >= 1.0) return fail("beta1 must be in [0, 1)");
  if (!std::isfinite(beta2) || beta2 < 0.0 || beta2 >= 1.0) return fail("beta2 must be in [0, 1)");
  if (!std::isfinite(epsilon) || epsilon <= 0.0) return fail("epsilon must be finite and > 0");
  if (!std::isfinite(max_gradient_norm) || max_gradient_norm < 0.0)
    return fail("max_gradient_norm must be finite and >= 0 (0 disables clipping)");
  return true;
}

Adam::Adam(int num_parameters, const Options& options) : options_(options) {
  assert(num_parameters >= 0);
  assert(options.IsValid(nullptr));
  m_.setZero(num_parameters);
  v_.setZero(num_parameters);
  clipped_.setZero(num_parameters);
}

void Adam::Reset() {
  m_.setZero();
  v_.setZero();
  step_count_ = 0;
}

void Adam::RestoreState(const Eigen::VectorXd& m, const Eigen::VectorXd& v, int step_count) {
  assert(m.size() == m_.size() && v.size() == v_.size() && step_count >= 0);
  m_ = m;
  v_ = v;
  step_count_ = step_count;
}

void Adam::set_learning_rate(double learning_rate) {
  assert(std::isfinite(learning_rate) && learning_rate > 0.0);
  options_.learning_rate = learning_rate;
}

Adam::StepReport Adam::Step(const Eigen::VectorXd& gradient, Eigen::VectorXd* params) {
  assert(params != nullptr);
  assert(gradient.size() == m_.size() && params->size() == m_.size());
  StepReport report;
  report.gradient_norm = gradient.norm();
  if (!std::isfinite(report.gradient_norm)) {
    report.status = AdamStepStatus::kNonFiniteGradient;
    return report;
  }
  double scale = 1.0;
  if (options_.max_gradient_norm > 0.0 && report.gradient_norm > options_.max_gradient_norm) {
    scale = options_.max_gradient_norm / report.gradient_norm;
    report.clipped = true;
  }
  clipped_ = scale * gradient;
  ++step_count_;
  const double b1 = options_.beta1;
  const double b2 = options_.beta2;
  m_ = b1 * m_ + (1.0 - b1) * clipped_;
  v_ = b2 * v_ + (1.0 - b2) * clipped_.cwiseAbs2();
  const double bias1 = 1.0 - std::pow(b1, step_count_);
  const double bias2 = 1.0 - std::pow(b2, step_count_);
  const double step = options_.learning_rate / bias1;
  const double inv_sqrt_bias2 = 1.0 / std::sqrt(bias2);
  params->array() -= step * m_.array() / ((v_.array().sqrt() * inv_sqrt_bias2) + options_.epsilon);
  return report;
}

}  // namespace safetune::nn
