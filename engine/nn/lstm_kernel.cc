// Compiled with -fno-trapping-math (engine/nn/CMakeLists.txt) so that the clamp in KernelExp
// vectorizes; the code never relies on floating-point exception flags.
#include "engine/nn/lstm_kernel.h"

#include <algorithm>
#include <bit>
#include <cstddef>
#include <cstdint>

namespace safetune::nn::internal {

namespace {

// x = k ln2 + r with |r| <= ln2/2 (Cody–Waite split of ln2), exp(r) by its degree-13 Taylor
// polynomial (truncation < 2e-17 relative), 2^k assembled in the exponent bits. The rounding of
// x·log2(e) to the integer k uses the 1.5·2^52 trick: the integer lands in the low mantissa bits.
inline double ExpInline(double x) {
  x = std::min(std::max(x, -708.0), 708.0);
  constexpr double kMagic = 0x1.8p52;
  double kd = x * 1.4426950408889634 + kMagic;
  const std::uint64_t bits = std::bit_cast<std::uint64_t>(kd);
  kd -= kMagic;
  double r = x - kd * 6.93147180369123816490e-01;
  r = r - kd * 1.90821492927058770002e-10;
  double p = 1.0 / 6227020800.0;
  p = p * r + 1.0 / 479001600.0;
  p = p * r + 1.0 / 39916800.0;
  p = p * r + 1.0 / 3628800.0;
  p = p * r + 1.0 / 362880.0;
  p = p * r + 1.0 / 40320.0;
  p = p * r + 1.0 / 5040.0;
  p = p * r + 1.0 / 720.0;
  p = p * r + 1.0 / 120.0;
  p = p * r + 1.0 / 24.0;
  p = p * r + 1.0 / 6.0;
  p = p * r + 0.5;
  p = p * r + 1.0;
  p = p * r + 1.0;
  // Low mantissa bits hold 2^51 + k; (2^51 + k + 1023) << 52 keeps exactly the biased exponent.
  const double scale = std::bit_cast<double>((bits + 1023u) << 52);
  return p * scale;
}

}  // namespace

double KernelExp(double x) { return ExpInline(x); }

__attribute__((target_clones("avx2", "default"))) void LstmStepForward(
    int h, const double* __restrict recurrent_weight, const double* __restrict h_prev,
    const double* __restrict c_prev, bool has_recurrence, double* __restrict a,
    double* __restrict c, double* __restrict tanh_c, double* __restrict h_out) {
  const int g = 4 * h;
  if (has_recurrence) {
    for (int j = 0; j < h; ++j) {
      const double hj = h_prev[j];
      const double* col = recurrent_weight + static_cast<std::ptrdiff_t>(j) * g;
      for (int i = 0; i < g; ++i) a[i] += col[i] * hj;
    }
  }
  for (int i = 0; i < 2 * h; ++i) a[i] = 1.0 / (1.0 + ExpInline(-a[i]));                 // i, f
  for (int i = 2 * h; i < 3 * h; ++i) a[i] = 1.0 - 2.0 / (1.0 + ExpInline(2.0 * a[i]));  // g
  for (int i = 3 * h; i < g; ++i) a[i] = 1.0 / (1.0 + ExpInline(-a[i]));                 // o
  for (int i = 0; i < h; ++i) c[i] = a[h + i] * c_prev[i] + a[i] * a[2 * h + i];
  for (int i = 0; i < h; ++i) tanh_c[i] = 1.0 - 2.0 / (1.0 + ExpInline(2.0 * c[i]));
  for (int i = 0; i < h; ++i) h_out[i] = a[3 * h + i] * tanh_c[i];
}

}  // namespace safetune::nn::internal
