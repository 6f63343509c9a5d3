#include "models/admets/rat_twin.h"

#include <algorithm>
#include <cmath>

namespace safetune::admets {

gp::Hyperparameters SafeOptPriorMeanHyperparameters() {
  const gp::HyperPrior prior = gp::SafeOptAdmetsPrior();
  gp::Hyperparameters h;
  h.mean = prior.mean->mean;
  h.length_scales = Eigen::VectorXd::Constant(1, std::exp(prior.log_length_scale->mean));
  h.signal_std = std::exp(prior.log_signal_std->mean);
  h.noise_std = std::exp(prior.log_noise_std->mean);
  return h;
}

bool RatTwinOptions::IsValid(std::string* why) const {
  if (!hyperparameters.IsValid(why)) {
    *why = "hyperparameters: " + *why;
    return false;
  }
  if (hyperparameters.input_dim() != 1) {
    *why = "hyperparameters: one length scale (amplitude) expected";
    return false;
  }
  return true;
}

std::string_view ToString(RatTwinStatus s) {
  switch (s) {
    case RatTwinStatus::kOk: return "ok";
    case RatTwinStatus::kInvalidOptions: return "invalid_options";
    case RatTwinStatus::kUnknownSubject: return "unknown_subject";
    case RatTwinStatus::kNoSamples: return "no_samples";
    case RatTwinStatus::kModelFailure: return "model_failure";
  }
  return "unknown";
}

std::string RatTwinSummary::BriefReport() const {
  return std::string(ToString(status)) + (message.empty() ? "" : ": " + message);
}

std::optional<RatTwin> RatTwin::Fit(std::string id, const std::vector<Sample>& samples,
                                    const RatTwinOptions& options, RatTwinSummary* summary) {
  std::string why;
  if (!options.IsValid(&why)) {
    *summary = {RatTwinStatus::kInvalidOptions, why};
    return std::nullopt;
  }
  if (samples.empty()) {
    *summary = {RatTwinStatus::kNoSamples, "subject '" + id + "' has no samples"};
    return std::nullopt;
  }
  gp::GaussianProcess::Options gp_options = gp::AdmetsGpOptions();
  gp_options.initial = options.hyperparameters;
  gp::GaussianProcess gp(gp_options);
  const Eigen::Index n = static_cast<Eigen::Index>(samples.size());
  Eigen::MatrixXd x(n, 1);
  Eigen::VectorXd y(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    x(i, 0) = samples[static_cast<std::size_t>(i)].amplitude;
    y(i) = samples[static_cast<std::size_t>(i)].ds;
  }
  const gp::ConditionSummary c = gp.SetData(x, y);
  if (!c.IsUsable()) {
    *summary = {RatTwinStatus::kModelFailure, "subject '" + id + "': " + c.BriefReport()};
    return std::nullopt;
  }
  *summary = {RatTwinStatus::kOk, ""};
  return RatTwin(std::move(id), std::move(gp));
}

std::optional<RatTwin> RatTwin::FromDataset(const Dataset& dataset, const std::string& id,
                                            const RatTwinOptions& options,
                                            RatTwinSummary* summary) {
  const auto it = dataset.subjects.find(id);
  if (it == dataset.subjects.end()) {
    std::string known;
    for (const auto& [name, samples] : dataset.subjects) {
      known += (known.empty() ? "" : ", ") + name;
    }
    *summary = {RatTwinStatus::kUnknownSubject,
                "no subject '" + id + "' in the dataset (subjects: " + known + ")"};
    return std::nullopt;
  }
  return Fit(id, it->second, options, summary);
}

double RatTwin::MeanDs(double amplitude) const {
  const gp::Posterior p = gp_.Predict(Eigen::MatrixXd::Constant(1, 1, amplitude));
  return std::clamp(p.mean(0), -1.0, 1.0);
}

std::vector<double> RatTwin::MeanDsAt(const std::vector<double>& amplitudes) const {
  Eigen::MatrixXd x(static_cast<Eigen::Index>(amplitudes.size()), 1);
  for (std::size_t i = 0; i < amplitudes.size(); ++i) {
    x(static_cast<Eigen::Index>(i), 0) = amplitudes[i];
  }
  const gp::Posterior p = gp_.Predict(x);
  std::vector<double> out(amplitudes.size());
  for (std::size_t i = 0; i < out.size(); ++i) {
    out[i] = std::clamp(p.mean(static_cast<Eigen::Index>(i)), -1.0, 1.0);
  }
  return out;
}

double RatTwin::Observe(double amplitude, std::mt19937_64& rng) const {
  std::normal_distribution<double> noise(0.0, 1.0);
  return std::clamp(MeanDs(amplitude) + noise_std() * noise(rng), -1.0, 1.0);
}

std::vector<double> AmplitudeGrid(double lo, double hi, double step) {
  std::vector<double> grid;
  const long count = static_cast<long>(std::floor((hi - lo) / step + 0.5)) + 1;
  grid.reserve(static_cast<std::size_t>(std::max(count, 0L)));
  for (long i = 0; i < count; ++i) grid.push_back(lo + static_cast<double>(i) * step);
  return grid;
}

std::optional<double> FirstUnsafeAmplitude(const Subject& subject, const std::vector<double>& grid,
                                           double threshold) {
  const std::vector<double> ds = TrueDsOnGrid(subject, grid);
  for (std::size_t i = 0; i < grid.size(); ++i) {
    if (ds[i] < threshold) return grid[i];
  }
  return std::nullopt;
}

std::vector<double> TrueDsOnGrid(const Subject& subject, const std::vector<double>& grid) {
  if (const auto* twin = dynamic_cast<const RatTwin*>(&subject)) return twin->MeanDsAt(grid);
  std::vector<double> ds(grid.size());
  for (std::size_t i = 0; i < grid.size(); ++i) ds[i] = subject.MeanDs(grid[i]);
  return ds;
}

}  // namespace safetune::admets
