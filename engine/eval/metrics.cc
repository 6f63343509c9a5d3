#include "engine/eval/metrics.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <numeric>

namespace safetune::eval {

int EstimatedOptimumIndex(const policy::GridModel& model, const std::vector<char>& eligible) {
  assert(static_cast<int>(eligible.size()) == model.size());
  int best = -1;
  double best_value = -std::numeric_limits<double>::infinity();
  for (int g = 0; g < model.size(); ++g) {
    if (!eligible[g]) continue;
    const double v = model.ObjectiveMean(g);
    if (best < 0 || v > best_value) {
      best = g;
      best_value = v;
    }
  }
  return best;
}

int ModelSafeOptimumIndex(const policy::GridModel& model, const policy::SafeSet& safe) {
  std::vector<char> eligible(model.size(), 0);
  for (int g = 0; g < model.size(); ++g) eligible[g] = safe.IsSafe(g) && safe.hard_ok[g];
  return EstimatedOptimumIndex(model, eligible);
}

double NormalizedError(double estimate, double truth, double lo, double hi) {
  assert(hi > lo);
  return std::abs(estimate - truth) / (hi - lo);
}

double InformationGain(double initial_error, double error, double floor) {
  assert(floor > 0.0);
  return (initial_error - error) / std::max(initial_error, floor);
}

double Median(std::vector<double> values) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  const std::size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(mid), values.end());
  const double upper = values[mid];
  if (values.size() % 2 == 1) return upper;
  const double lower =
      *std::max_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lower + upper);
}

namespace {

// t_{0.975, df}.
double StudentT975(int df) {
  static constexpr double kTable[] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306,
                                      2.262,  2.228, 2.201, 2.179, 2.160, 2.145, 2.131, 2.120,
                                      2.110,  2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
                                      2.060,  2.056, 2.052, 2.048, 2.045, 2.042};
  if (df <= 30) return kTable[df - 1];
  // Cornish-Fisher expansion around z = 1.959964 (error < 1e-4 for df > 30).
  const double z = 1.959963984540054;
  const double n = static_cast<double>(df);
  return z + (z * z * z + z) / (4.0 * n) +
         (5.0 * std::pow(z, 5) + 16.0 * z * z * z + 3.0 * z) / (96.0 * n * n);
}

}  // namespace

MeanInterval MeanWithInterval95(const std::vector<double>& values) {
  MeanInterval r;
  r.n = static_cast<int>(values.size());
  if (r.n == 0) {
    r.mean = r.lo = r.hi = std::numeric_limits<double>::quiet_NaN();
    return r;
  }
  r.mean = std::accumulate(values.begin(), values.end(), 0.0) / r.n;
  if (r.n == 1) {
    r.lo = r.hi = r.mean;
    return r;
  }
  double ss = 0.0;
  for (double v : values) ss += (v - r.mean) * (v - r.mean);
  const double se = std::sqrt(ss / (r.n - 1)) / std::sqrt(static_cast<double>(r.n));
  const double half = StudentT975(r.n - 1) * se;
  r.lo = r.mean - half;
  r.hi = r.mean + half;
  return r;
}

std::uint64_t DeriveSeed(std::uint64_t base, std::uint64_t stream) {
  auto mix = [](std::uint64_t x) {
    x += 0x9E3779B97F4A7C15ULL;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
    return x ^ (x >> 31);
  };
  return mix(mix(base) ^ (stream * 0xD1B54A32D192ED03ULL + 1));
}

}  // namespace safetune::eval
