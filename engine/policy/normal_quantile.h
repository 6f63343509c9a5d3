// Φ and Φ⁻¹ for the policies' chance constraint, private to engine/policy.
//
// engine/safety/normal.h (NormalCdf / NormalQuantile) is the project's shared implementation; it
// was not committed when the policies were written, so this folder carries its own copy under a
// different name (docs/decisions/admets.md). Replace the calls by engine/safety/normal.h and delete
// this file once that header is in the tree.
//
//   double z = policy::StandardNormalQuantile(0.95);   // 1.6448536269514722
#pragma once

namespace safetune::policy {

// Φ(x) = erfc(−x/√2)/2.
double StandardNormalCdf(double x);
// Φ⁻¹(p) for p in (0, 1): Acklam's rational approximation refined by one Halley step (about
// machine precision); −∞ at 0, +∞ at 1, NaN outside [0, 1].
double StandardNormalQuantile(double p);

}  // namespace safetune::policy
