#include "engine/gp/kernel.h"

#include <cassert>
#include <cmath>

namespace safetune::gp {

std::string_view ToString(KernelType type) {
  switch (type) {
    case KernelType::kSquaredExponential: return "squared_exponential";
    case KernelType::kMatern32: return "matern32";
    case KernelType::kMatern52: return "matern52";
  }
  return "unknown";
}

std::optional<KernelType> KernelTypeFromString(std::string_view name) {
  for (KernelType t :
       {KernelType::kSquaredExponential, KernelType::kMatern32, KernelType::kMatern52}) {
    if (ToString(t) == name) return t;
  }
  return std::nullopt;
}

void ScaledSquaredDistances(const Eigen::Ref<const Eigen::MatrixXd>& a,
                            const Eigen::Ref<const Eigen::MatrixXd>& b,
                            const Eigen::Ref<const Eigen::VectorXd>& inv_length_scales,
                            Eigen::Ref<Eigen::MatrixXd> out) {
  assert(a.rows() == b.rows() && a.rows() == inv_length_scales.size());
  assert(out.rows() == a.cols() && out.cols() == b.cols());
  const Eigen::Index d = a.rows();
  const Eigen::Index m = a.cols();
  const Eigen::Index n = b.cols();
  if (d == 1) {
    const double s = inv_length_scales[0];
    for (Eigen::Index j = 0; j < n; ++j) {
      const double bj = b(0, j);
      for (Eigen::Index i = 0; i < m; ++i) {
        const double t = (a(0, i) - bj) * s;
        out(i, j) = t * t;
      }
    }
    return;
  }
  out.setZero();
  for (Eigen::Index j = 0; j < n; ++j) {
    for (Eigen::Index i = 0; i < m; ++i) {
      double acc = 0.0;
      for (Eigen::Index k = 0; k < d; ++k) {
        const double t = (a(k, i) - b(k, j)) * inv_length_scales[k];
        acc += t * t;
      }
      out(i, j) = acc;
    }
  }
}

void EvaluateKernel(KernelType type, double signal_variance,
                    const Eigen::Ref<const Eigen::MatrixXd>& r2, Eigen::Ref<Eigen::MatrixXd> k,
                    Eigen::MatrixXd* factor) {
  assert(k.rows() == r2.rows() && k.cols() == r2.cols());
  // Scalar loops with std::exp: on this toolchain (g++ 12, SSE2 baseline) glibc's exp is ~1.5×
  // faster than Eigen's vectorized array exp (docs/performance/gp.md). k may alias r2.
  const double sf2 = signal_variance;
  const Eigen::Index rows = r2.rows();
  const Eigen::Index cols = r2.cols();
  if (factor) factor->resize(rows, cols);
  switch (type) {
    case KernelType::kSquaredExponential:
      for (Eigen::Index j = 0; j < cols; ++j) {
        for (Eigen::Index i = 0; i < rows; ++i) k(i, j) = sf2 * std::exp(-0.5 * r2(i, j));
      }
      if (factor) *factor = k;
      return;
    case KernelType::kMatern32: {
      const double s3 = std::sqrt(3.0);
      for (Eigen::Index j = 0; j < cols; ++j) {
        for (Eigen::Index i = 0; i < rows; ++i) {
          const double r = s3 * std::sqrt(r2(i, j));
          const double e = std::exp(-r);
          k(i, j) = sf2 * (1.0 + r) * e;
          if (factor) (*factor)(i, j) = 3.0 * sf2 * e;
        }
      }
      return;
    }
    case KernelType::kMatern52: {
      const double s5 = std::sqrt(5.0);
      for (Eigen::Index j = 0; j < cols; ++j) {
        for (Eigen::Index i = 0; i < rows; ++i) {
          const double r = s5 * std::sqrt(r2(i, j));  // √5 r
          const double e = std::exp(-r);
          k(i, j) = sf2 * (1.0 + r + r * r / 3.0) * e;
          if (factor) (*factor)(i, j) = (5.0 / 3.0) * sf2 * (1.0 + r) * e;
        }
      }
      return;
    }
  }
  assert(false && "unknown kernel type");
}

}  // namespace safetune::gp
