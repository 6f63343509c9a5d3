// The standard normal distribution's cdf Φ and quantile Φ⁻¹, to full double precision.
//
// The chance constraints turn "Pr(safe) >= 1 − ε" into linear rows through Φ⁻¹, and the grid
// form's objective rewards Σ b_g Φ((μ_g − threshold)/σ_g); both must be right in the far tails
// (ε down to 1e-6 and below).
//
//   Φ(x)    = erfc(−x/√2)/2, which keeps full relative precision in the lower tail; the upper
//             tail is 1 − Φ(−x) and so has full absolute precision.
//   Φ⁻¹(p)  = Acklam's rational approximation (relative error < 1.15e-9) followed by one Halley
//             step on Φ(x) − p, which brings it to about machine precision. For p > 1/2 it is
//             computed as −Φ⁻¹(1 − p) (1 − p is exact there), so both tails are symmetric.
//
// Usage:
//   double z = NormalQuantile(0.975);   // 1.959963984540054
//   double P = NormalCdf(1.0);          // 0.8413447460685429
#pragma once

namespace safetune {

// Φ(x). NaN for NaN; 0 and 1 at ∓∞.
double NormalCdf(double x);
// Φ⁻¹(p) for p in (0, 1); −∞ at 0, +∞ at 1, NaN outside [0, 1] or for NaN.
double NormalQuantile(double p);

}  // namespace safetune
