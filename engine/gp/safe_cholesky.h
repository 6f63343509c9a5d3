// Cholesky factorization with a bounded jitter ladder.
//
// A kernel matrix that is positive definite in exact arithmetic can fail to factor in floating
// point (duplicate inputs with tiny noise, very long length scales). SafeCholesky tries A, then
// A + j·s·I for j = first_relative, first_relative·growth, … up to last_relative, where s is the
// mean of A's diagonal, and reports the jitter that worked. Past the ladder it fails with a status;
// it never aborts and never returns an unreported perturbation (BoTorch's psd_safe_cholesky).
//
// Usage:
//   Eigen::MatrixXd l(n, n);
//   CholeskyResult r = SafeCholesky(a, JitterOptions{}, l);
//   if (!r.ok) { ... }            // r.jitter is the absolute jitter added to the diagonal
#pragma once

#include <string>

#include <Eigen/Core>

namespace safetune::gp {

struct JitterOptions {
  double first_relative = 1e-10;  // first non-zero rung, relative to mean(diag(A))
  double last_relative = 1e-4;    // last rung (inclusive)
  double growth = 10.0;           // ratio between rungs, > 1

  // False (with *why naming the field) unless 0 < first_relative <= last_relative < 1, growth > 1.
  bool IsValid(std::string* why) const;
};

struct CholeskyResult {
  bool ok = false;
  double jitter = 0.0;  // absolute amount added to the diagonal (0 when A itself factored)
  int attempts = 0;     // factorizations tried
};

// Factors exactly A + jitter·I into l (lower triangle; the strict upper triangle of l holds A's
// values and is never read). A and l are n×n; only A's lower triangle is read. Returns false when
// the matrix is not numerically positive definite or the factor is not finite.
bool CholeskyWithJitter(const Eigen::Ref<const Eigen::MatrixXd>& a, double jitter,
                        Eigen::Ref<Eigen::MatrixXd> l);

// Climbs the ladder until CholeskyWithJitter succeeds. Precondition: options.IsValid().
CholeskyResult SafeCholesky(const Eigen::Ref<const Eigen::MatrixXd>& a,
                            const JitterOptions& options, Eigen::Ref<Eigen::MatrixXd> l);

}  // namespace safetune::gp
