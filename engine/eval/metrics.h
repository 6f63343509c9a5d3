// Metrics of an active-learning run on a grid model (algorithm.md §4), free of any model type.
//
// The error of a model is how far its estimate of the safe optimum lies from the subject's true
// safe optimum, as a fraction of the setting range:
//   e = |â* − a*| / (a_max − a_min),
//   â* = argmax of the posterior-mean objective over the model's safe set (chance constraint and
//        hard limits; the max step limits the next move, not the estimate),
//   a* = the true safe optimum (the model type computes it from its simulator).
// Information gain over a run is (e_0 − e_M) / e_0, e_0 the error after the seed observations.
// Convention for e_0 = 0 (the seeds already locate the optimum): the denominator is floored at
// one grid step over the range, the smallest non-zero error on the grid, so an exact run scores
// 0 and a run that drifts k grid steps away scores −k. The per-step reward r_t = (e_{t−1} − e_t) /
// max(e_0, floor) sums to the same value. When the model's safe set is empty it has no estimate;
// the estimate is then taken as the lowest setting a_min (what a fail-closed operator falls back
// to), both for the error and for the regret.
//
//   int est = ModelSafeOptimumIndex(model, safe);             // -1: empty safe set
//   double e = NormalizedError(model.grid(est), a_star, a_min, a_max);
//   double gain = InformationGain(e0, e, step / (a_max - a_min));
#pragma once

#include <cstdint>
#include <vector>

#include "engine/policy/grid_safe_set.h"

namespace safetune::eval {

// The eligible index with the largest posterior-mean objective; ties take the lowest index; -1
// when nothing is eligible. eligible has one entry per grid point.
int EstimatedOptimumIndex(const policy::GridModel& model, const std::vector<char>& eligible);
// The same over the model's safe set without the step limit (IsSafe && hard_ok: certified or
// declared safe, inside the hard limits).
int ModelSafeOptimumIndex(const policy::GridModel& model, const policy::SafeSet& safe);

// |estimate − truth| / (hi − lo). Precondition: hi > lo.
double NormalizedError(double estimate, double truth, double lo, double hi);
// (initial_error − error) / max(initial_error, floor). Precondition: floor > 0.
double InformationGain(double initial_error, double error, double floor);

// NaN for an empty vector; the mean of the two middle values for an even count.
double Median(std::vector<double> values);

// Mean and a two-sided 95% Student-t interval (lo = hi = mean for n = 1; NaN for n = 0).
struct MeanInterval {
  double mean = 0.0;
  double lo = 0.0;
  double hi = 0.0;
  int n = 0;
};
MeanInterval MeanWithInterval95(const std::vector<double>& values);

// A well-mixed seed for stream `stream` of a run seeded with `base` (SplitMix64 of both), so that
// trials and steps get independent, reproducible random streams.
std::uint64_t DeriveSeed(std::uint64_t base, std::uint64_t stream);

}  // namespace safetune::eval
