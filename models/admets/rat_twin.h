// RatTwin: a simulated rat fitted to one subject's (amplitude, DS) samples, as the paper did
// ("we fit Gaussian Processes to each set of data to simulate the brain of each rat").
//
// The twin is a GP with the SAFE-OPT ADMETS kernel (squared exponential) and FIXED
// hyperparameters, by default the SAFE-OPT hyperprior means (constant mean 0.157, ℓ = e^0.585 ≈
// 1.80 V, σ_f = e^−1.123 ≈ 0.325, σ_n = e^−1.109 ≈ 0.330): no per-rat fit, so six rats with 17–39
// samples each get comparable, smooth curves, and these are the settings under which the per-rat
// facts of the dataset's README were computed. Its true mean DS is the GP posterior mean clipped
// to [-1, 1]; an observation adds N(0, σ_n²) noise and clips again, like the real scores.
//
//   DatasetSummary ds;  std::optional<Dataset> data = ParseDatasetCsv(csv, DatasetOptions{}, &ds);
//   RatTwinSummary s;
//   std::optional<RatTwin> twin = RatTwin::FromDataset(*data, "ARN052", RatTwinOptions{}, &s);
//   if (!twin) { report(s.message); }
//   double truth = twin->MeanDs(2.0);
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "engine/gp/gaussian_process.h"
#include "models/admets/dataset.h"
#include "models/admets/subject.h"

namespace safetune::admets {

// The SAFE-OPT hyperprior means as hyperparameters (d = 1).
gp::Hyperparameters SafeOptPriorMeanHyperparameters();

struct RatTwinOptions {
  gp::Hyperparameters hyperparameters = SafeOptPriorMeanHyperparameters();  // fixed, d = 1
  bool IsValid(std::string* why) const;
};

// Wire-stable: new values are only appended.
enum class RatTwinStatus {
  kOk = 0,
  kInvalidOptions = 1,
  kUnknownSubject = 2,
  kNoSamples = 3,
  kModelFailure = 4
};
std::string_view ToString(RatTwinStatus s);

struct RatTwinSummary {
  RatTwinStatus status = RatTwinStatus::kOk;
  std::string message;
  bool IsUsable() const { return status == RatTwinStatus::kOk; }
  std::string BriefReport() const;
};

class RatTwin final : public Subject {
 public:
  // A twin of `samples` (at least one). nullopt and *summary set on failure.
  static std::optional<RatTwin> Fit(std::string id, const std::vector<Sample>& samples,
                                    const RatTwinOptions& options, RatTwinSummary* summary);
  // The twin of subject `id` of `dataset` (kUnknownSubject lists the subjects there are).
  static std::optional<RatTwin> FromDataset(const Dataset& dataset, const std::string& id,
                                            const RatTwinOptions& options, RatTwinSummary* summary);

  const std::string& id() const override { return id_; }
  double MeanDs(double amplitude) const override;
  double Observe(double amplitude, std::mt19937_64& rng) const override;
  double noise_std() const override { return gp_.hyperparameters().noise_std; }
  // MeanDs at many amplitudes in one GP prediction.
  std::vector<double> MeanDsAt(const std::vector<double>& amplitudes) const;
  const gp::GaussianProcess& gp() const { return gp_; }
  int num_samples() const { return gp_.num_observations(); }

 private:
  RatTwin(std::string id, gp::GaussianProcess gp) : id_(std::move(id)), gp_(std::move(gp)) {}
  std::string id_;
  gp::GaussianProcess gp_;
};

// The evenly spaced grid lo, lo + step, … up to hi (inclusive within half a step).
std::vector<double> AmplitudeGrid(double lo, double hi, double step);
// The first grid amplitude whose true mean DS is below threshold; nullopt when none is.
std::optional<double> FirstUnsafeAmplitude(const Subject& subject, const std::vector<double>& grid,
                                           double threshold);
// The true DS of `subject` at every grid amplitude (one GP prediction for a RatTwin).
std::vector<double> TrueDsOnGrid(const Subject& subject, const std::vector<double>& grid);

}  // namespace safetune::admets
