// The MILP benchmark behind `safetune bench milp --json`, as a function (engine has no I/O: it
// returns a JSON object and the CLI prints it).
//
// Each case draws random Q-networks the way the shared MILP notes did (input [u; z], z ~ N(0,1)
// 16-d folded into the first-layer bias, He-normal weights, biases 0.1·N(0,1)), solves the
// policy's MILP for each with ProposeGridSetting / ProposeActionSequence, and compares against
// brute force: exact enumeration on the grid, or the best of `samples` random feasible actions
// in the continuous cases. Per case it reports
//   {name, action_dims, hidden, solves, median_ms, p95_ms, optimal_rate, agree_rate, ...}
// (wall clock per proposal, including bound tightening and verification), plus max_ms,
// median_cpu_ms / p95_cpu_ms (the calling thread's CPU time, which stays meaningful when other
// processes share the cores) and median_binaries.
//
// Usage:
//   MilpBenchOptions o;  o.solves_small = 20;
//   nlohmann::json j = RunMilpBenchmark(o);   // {"cases": [...]}
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/nn/relu_network.h"

namespace safetune {

// A random ReLU Q-network on `inputs` action inputs with the given hidden widths; a random
// `context_dims`-d context is folded into the first bias. Deterministic in seed.
ReluNetwork RandomQNetwork(int inputs, const std::vector<int>& hidden, int context_dims,
                           std::uint64_t seed);

struct MilpBenchOptions {
  int solves_small = 30;  // 1-D grid and 4-D 2×32 cases
  int solves_large = 6;   // 8-D 2×32 and 4-D 2×64 cases
  int samples = 20000;    // random feasible actions for the sampling bound
  double time_limit_seconds = 30.0;
  std::uint64_t seed = 1;
  std::vector<std::string> only;  // case names to run; empty = all
  bool IsValid(std::string* why) const;
};

nlohmann::json RunMilpBenchmark(const MilpBenchOptions& options);

}  // namespace safetune
