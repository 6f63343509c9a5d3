// Stationary covariance kernels for Gaussian-process regression.
//
// Every kernel here is k(x, x') = σ_f² · g(r) with the ARD distance
//   r² = Σ_k ((x_k − x'_k) / ℓ_k)²,
// so a kernel is fully described by its type, the length scales ℓ (one per input dimension) and the
// signal std σ_f. The functions work on matrices of squared distances so that the marginal
// likelihood, its gradient and the posterior share one vectorized code path.
//
// Usage (points are COLUMNS: a d×n matrix holds n points of dimension d):
//   Eigen::MatrixXd r2(n, m);
//   ScaledSquaredDistances(X, Xstar, inv_length_scales, r2);
//   Eigen::MatrixXd k(n, m);
//   EvaluateKernel(KernelType::kMatern52, signal_variance, r2, k, nullptr);
#pragma once

#include <optional>
#include <string_view>

#include <Eigen/Core>

namespace safetune::gp {

// Wire-stable: new values are only appended.
enum class KernelType {
  kSquaredExponential = 0,  // g = exp(−r²/2)
  kMatern32 = 1,            // g = (1 + √3 r) exp(−√3 r)
  kMatern52 = 2,            // g = (1 + √5 r + 5r²/3) exp(−√5 r)
};

std::string_view ToString(KernelType type);
std::optional<KernelType> KernelTypeFromString(std::string_view name);

// out(i, j) = Σ_k ((a_ki − b_kj) · inv_length_scales_k)² for the columns a_i of a (d×m) and b_j of
// b (d×n). Differences are formed before squaring, so near-duplicate points get tiny, non-negative
// distances (no ‖a‖² + ‖b‖² − 2aᵀb cancellation). out must be m×n.
void ScaledSquaredDistances(const Eigen::Ref<const Eigen::MatrixXd>& a,
                            const Eigen::Ref<const Eigen::MatrixXd>& b,
                            const Eigen::Ref<const Eigen::VectorXd>& inv_length_scales,
                            Eigen::Ref<Eigen::MatrixXd> out);

// k = σ_f² g(r) elementwise from r2 (same shape as k). When factor is not null it receives h with
//   ∂k/∂log ℓ_j = h ∘ D_j,   D_j(i, i') = ((x_ij − x_i'j) / ℓ_j)²,
// the piece the analytic length-scale gradient needs. (∂k/∂log σ_f = 2k for every type.)
void EvaluateKernel(KernelType type, double signal_variance,
                    const Eigen::Ref<const Eigen::MatrixXd>& r2, Eigen::Ref<Eigen::MatrixXd> k,
                    Eigen::MatrixXd* factor);

}  // namespace safetune::gp
