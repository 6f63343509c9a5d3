// Wall-clock durations for the timings the engine reports (solve_seconds, training seconds).
#pragma once

#include <chrono>

namespace safetune {

// Seconds elapsed on the steady clock since `start`.
inline double Seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace safetune
