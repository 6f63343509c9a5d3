// The ADMETS Meta BO prior (models/admets/metabo_prior.h): deterministic in its seed, a valid
// MetaBoPrior on the requested grid, a noise estimate that recovers the synthetic rats' noise,
// its provenance, and options that refuse what the estimator cannot use.
#include "models/admets/metabo_prior.h"

#include <cmath>

#include <gtest/gtest.h>

#include "models/admets/admets_surrogate.h"

namespace safetune::admets {
namespace {

// A small grid (0, 0.5, ..., 2 V: 5 points) so that the estimate is quick.
AdmetsMetaBoPriorOptions Small(std::uint64_t seed) {
  AdmetsMetaBoPriorOptions o;
  o.space = {0.0, 2.0, 0.5};
  o.num_tasks = std::max(400, policy::MetaBoPrior::MinTasks(5));
  o.seed = seed;
  return o;
}

TEST(AdmetsMetaBoPrior, IsValidOnTheGridAndDeterministicInTheSeed) {
  const AdmetsMetaBoPriorOptions o = Small(5);
  std::string why;
  ASSERT_TRUE(o.IsValid(&why)) << why;
  const policy::MetaBoPrior a = EstimateAdmetsMetaBoPrior(o);
  EXPECT_TRUE(a.IsValid(&why)) << why;
  EXPECT_EQ(a.grid, GridOf(o.space));
  EXPECT_EQ(a.num_tasks, o.num_tasks);
  EXPECT_EQ(a.ToJson(), EstimateAdmetsMetaBoPrior(o).ToJson());
  EXPECT_NE(a.mean, EstimateAdmetsMetaBoPrior(Small(6)).mean);
}

TEST(AdmetsMetaBoPrior, RecoversTheRatsNoiseAndRecordsItsProvenance) {
  const AdmetsMetaBoPriorOptions o = Small(5);
  const policy::MetaBoPrior p = EstimateAdmetsMetaBoPrior(o);
  const double noise_var = o.rats.noise_std * o.rats.noise_std;
  for (int g = 0; g < p.size(); ++g) {
    // The pooled within-rat variance of 400 rats x 2 sweeps: relative sd ~ sqrt(2 / 400) = 7 %.
    EXPECT_NEAR(p.noise_variance(g), noise_var, 0.25 * noise_var) << g;
    EXPECT_GE(p.noise_variance(g), o.noise_floor);
  }
  EXPECT_EQ(p.provenance["seed"], 5);
  EXPECT_EQ(p.provenance["num_tasks"], o.num_tasks);
  EXPECT_EQ(p.provenance["replicates"], 2);
  EXPECT_EQ(p.provenance["space"]["step"], 0.5);
  EXPECT_NE(p.provenance["source"].get<std::string>().find("never the six real rats"),
            std::string::npos);
}

TEST(AdmetsMetaBoPrior, OptionsRefuseWhatTheEstimatorCannotUse) {
  std::string why;
  AdmetsMetaBoPriorOptions o = Small(1);
  o.replicates = 1;  // the noise cannot be separated from the latent covariance
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("replicates"), std::string::npos) << why;
  o = Small(1);
  o.num_tasks = policy::MetaBoPrior::MinTasks(5) - 1;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("num_tasks"), std::string::npos) << why;
  o = Small(1);
  o.noise_floor = 0.0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("noise_floor"), std::string::npos) << why;
  o = Small(1);
  o.space = {1.0, 1.0, 0.1};  // min == max
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("space"), std::string::npos) << why;
  o = Small(1);
  o.space = {0.0, 7.0, 0.001};  // 7001 grid points
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_TRUE(AdmetsMetaBoPriorOptions{}.IsValid(&why)) << why;  // the shipped defaults
}

}  // namespace
}  // namespace safetune::admets
