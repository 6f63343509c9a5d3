// Portable seeded random draws for weight initialization.
//
// std::normal_distribution and std::uniform_real_distribution are implementation-defined, so the
// same seed would give different weights under another standard library. These helpers use only
// the raw output of std::mt19937_64 (fully specified by the standard), so a seed names the same
// network everywhere.
//
// Usage:
//   std::mt19937_64 rng(42);
//   double u = safetune::nn::UniformOpen01(&rng);   // in (0, 1)
//   double z = safetune::nn::StandardNormal(&rng);  // N(0, 1), Box–Muller
#pragma once

#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>

namespace safetune::nn {

// Uniform on the open interval (0, 1) with 53 random bits.
inline double UniformOpen01(std::mt19937_64* rng) {
  const std::uint64_t bits = (*rng)() >> 11;             // 53 bits
  return (static_cast<double>(bits) + 0.5) * 0x1.0p-53;  // never 0, never 1
}

// Uniform on (lo, hi).
inline double Uniform(double lo, double hi, std::mt19937_64* rng) {
  return lo + (hi - lo) * UniformOpen01(rng);
}

// Standard normal draw (Box–Muller; uses two uniforms per draw, no cached second value, so the
// helper has no state besides the engine).
inline double StandardNormal(std::mt19937_64* rng) {
  const double u1 = UniformOpen01(rng);
  const double u2 = UniformOpen01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

}  // namespace safetune::nn
