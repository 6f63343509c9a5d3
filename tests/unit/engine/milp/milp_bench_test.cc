#include "engine/milp/milp_bench.h"

#include <gtest/gtest.h>

namespace safetune {
namespace {

// The benchmark function behind `safetune bench milp --json`, on a tiny budget: the JSON has the
// promised shape and every solve agrees with brute force.
TEST(MilpBenchmark, ReportsEveryCaseWithFullAgreement) {
  MilpBenchOptions o;
  o.solves_small = 2;
  o.solves_large = 1;
  o.samples = 2000;
  o.only = {"grid_1d_2x32", "box_4d_2x32"};
  const nlohmann::json j = RunMilpBenchmark(o);
  ASSERT_TRUE(j.contains("cases"));
  ASSERT_EQ(j["cases"].size(), 2u);
  for (const nlohmann::json& c : j["cases"]) {
    for (const char* k : {"name", "action_dims", "hidden", "solves", "median_ms", "p95_ms",
                          "optimal_rate", "agree_rate"})
      EXPECT_TRUE(c.contains(k)) << k;
    EXPECT_EQ(c["hidden"].get<std::string>(), "2x32");
    EXPECT_DOUBLE_EQ(c["agree_rate"].get<double>(), 1.0) << c.dump();
  }
}

}  // namespace
}  // namespace safetune
