// GP hyperparameters, their priors, and the log-parameter vector the optimizer works on.
//
// The model is y = m + f(x) + ε with a constant mean m, f ~ GP(0, σ_f² g(r)) (see kernel.h) and
// ε ~ N(0, σ_n²). Fitting works on the unconstrained vector
//   θ = [m, log ℓ_1, …, log ℓ_d, log σ_f, log σ_n]          (size d + 3)
// and the priors are Gaussian on the entries of θ: a Gaussian prior on m and log-normal priors on
// ℓ, σ_f, σ_n, as in the SAFE-OPT ADMETS model (SafeOptAdmetsPrior()). All values are in the raw
// units of the data (volts and DS units for ADMETS); see docs/decisions/gp.md for scaling.
//
// Usage:
//   Hyperparameters h = Hyperparameters::FromLogVector(theta, /*input_dim=*/1);
//   HyperPrior prior = SafeOptAdmetsPrior();
//   double lp = prior.LogDensity(theta, /*gradient=*/nullptr);
#pragma once

#include <optional>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

namespace safetune::gp {

struct Hyperparameters {
  double mean = 0.0;              // constant prior mean m, output units
  Eigen::VectorXd length_scales;  // ℓ, size d, input units, > 0
  double signal_std = 1.0;        // σ_f, output units, > 0
  double noise_std = 0.1;         // σ_n, output units, > 0

  int input_dim() const { return static_cast<int>(length_scales.size()); }
  // θ as documented above.
  Eigen::VectorXd ToLogVector() const;
  static Hyperparameters FromLogVector(const Eigen::VectorXd& theta, int input_dim);
  // False unless every value is finite and ℓ, σ_f, σ_n are positive; *why names the field.
  bool IsValid(std::string* why) const;
};

// Index helpers into θ for input dimension d.
inline int MeanIndex() { return 0; }
inline int LogLengthScaleIndex(int k) { return 1 + k; }
inline int LogSignalStdIndex(int d) { return d + 1; }
inline int LogNoiseStdIndex(int d) { return d + 2; }
inline int NumHyperparameters(int d) { return d + 3; }

struct GaussianPrior {
  double mean = 0.0;
  double variance = 1.0;  // > 0

  double LogDensity(double x) const;  // normalized log N(x; mean, variance)
};

// A prior for each entry of θ; an absent entry is flat (improper) and contributes nothing.
// The same log-length-scale prior applies independently to every input dimension.
struct HyperPrior {
  std::optional<GaussianPrior> mean;
  std::optional<GaussianPrior> log_length_scale;
  std::optional<GaussianPrior> log_signal_std;
  std::optional<GaussianPrior> log_noise_std;

  // Σ of the present priors' log densities at θ (size d + 3); ADDS ∂/∂θ into gradient[0 .. d+2]
  // when gradient is not null.
  double LogDensity(const Eigen::Ref<const Eigen::VectorXd>& theta, double* gradient) const;
  bool IsValid(std::string* why) const;
};

// SAFE-OPT (Cole et al. 2024) ADMETS priors, algorithm.md §5: m ~ N(0.157, 0.036),
// log ℓ ~ N(0.585, 0.0075), log σ_f ~ N(−1.123, 0.076), log σ_n ~ N(−1.109, 0.034).
HyperPrior SafeOptAdmetsPrior();

// Bit-exact JSON (engine/common/json_double.h). The readers return std::nullopt and set *why.
nlohmann::json ToJson(const Hyperparameters& h);
std::optional<Hyperparameters> HyperparametersFromJson(const nlohmann::json& j, std::string* why);
nlohmann::json ToJson(const HyperPrior& p);
std::optional<HyperPrior> HyperPriorFromJson(const nlohmann::json& j, std::string* why);

}  // namespace safetune::gp
