#include "engine/gp/safe_cholesky.h"

#include <cassert>
#include <cmath>

#include <Eigen/Cholesky>

namespace safetune::gp {

bool JitterOptions::IsValid(std::string* why) const {
  auto fail = [why](const char* msg) {
    if (why) *why = msg;
    return false;
  };
  if (!(first_relative > 0.0 && std::isfinite(first_relative))) {
    return fail("jitter.first_relative must be positive and finite");
  }
  if (!(last_relative >= first_relative && last_relative < 1.0)) {
    return fail("jitter.last_relative must be in [first_relative, 1)");
  }
  if (!(growth > 1.0 && std::isfinite(growth))) return fail("jitter.growth must be > 1");
  return true;
}

bool CholeskyWithJitter(const Eigen::Ref<const Eigen::MatrixXd>& a, double jitter,
                        Eigen::Ref<Eigen::MatrixXd> l) {
  assert(a.rows() == a.cols() && l.rows() == a.rows() && l.cols() == a.cols());
  l.triangularView<Eigen::Lower>() = a.triangularView<Eigen::Lower>();
  if (jitter != 0.0) l.diagonal().array() += jitter;
  Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>, Eigen::Lower> llt(l);
  if (llt.info() != Eigen::Success) return false;
  // Eigen only rejects non-positive pivots; a NaN pivot passes, so check the factor's diagonal.
  return l.diagonal().allFinite() && (l.diagonal().array() > 0.0).all();
}

CholeskyResult SafeCholesky(const Eigen::Ref<const Eigen::MatrixXd>& a,
                            const JitterOptions& options, Eigen::Ref<Eigen::MatrixXd> l) {
  CholeskyResult result;
  result.attempts = 1;
  if (CholeskyWithJitter(a, 0.0, l)) {
    result.ok = true;
    return result;
  }
  const double scale = a.rows() > 0 ? a.diagonal().mean() : 0.0;
  if (!(scale > 0.0) || !std::isfinite(scale)) return result;
  // Multiplying up from first_relative reproduces the same rungs on every call.
  for (double rel = options.first_relative; rel <= options.last_relative * (1.0 + 1e-12);
       rel *= options.growth) {
    ++result.attempts;
    const double jitter = rel * scale;
    if (CholeskyWithJitter(a, jitter, l)) {
      result.ok = true;
      result.jitter = jitter;
      return result;
    }
  }
  return result;
}

}  // namespace safetune::gp
