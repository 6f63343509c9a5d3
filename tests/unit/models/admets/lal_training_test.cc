// The models side of the metabo and lal baselines: the prior from synthetic rats, the LAL training
// loop, and the factory rows that load their artifacts.
#include <filesystem>
#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include "models/admets/admets_policies.h"
#include "models/admets/admets_surrogate.h"
#include "models/admets/lal_training.h"
#include "models/admets/metabo_prior.h"

namespace safetune::admets {
namespace {

TEST(MetaBoPriorTest, SyntheticRatPriorIsValidAndDeterministic) {
  AdmetsMetaBoPriorOptions o;
  std::string why;
  ASSERT_TRUE(o.IsValid(&why)) << why;
  const policy::MetaBoPrior a = EstimateAdmetsMetaBoPrior(o);
  ASSERT_TRUE(a.IsValid(&why)) << why;
  EXPECT_EQ(a.size(), 141);  // [0, 7] V at 0.05 V
  EXPECT_EQ(a.num_tasks, 1000);
  const policy::MetaBoPrior b = EstimateAdmetsMetaBoPrior(o);
  EXPECT_EQ(a.mean, b.mean);
  EXPECT_EQ(a.covariance, b.covariance);
  // The family's facts: DS starts below d0 ~ U[0.3, 0.85] (mean 0.575; early thresholds pull
  // DS(0) down a little) and ends near d_inf ~ U[−0.6, 0.1] (mean −0.25); noise std 0.3.
  EXPECT_GT(a.mean(0), 0.5);
  EXPECT_LT(a.mean(0), 0.575);
  EXPECT_NEAR(a.mean(140), -0.25, 0.05);
  EXPECT_NEAR(std::sqrt(a.noise_variance(0)), 0.3, 0.03);
  // Latent variance at 0 V: Var(U[0.3, 0.85]) = 0.55²/12.
  EXPECT_NEAR(a.covariance(0, 0), 0.55 * 0.55 / 12.0, 0.008);
  o.num_tasks = 10;
  EXPECT_FALSE(o.IsValid(&why));
}

LalTrainingOptions TinyTraining() {
  LalTrainingOptions o;
  o.states = 6;
  o.candidates = 3;
  o.draws = 1;
  o.max_random_steps = 3;
  o.seed = 42;
  o.forest.num_trees = 5;
  o.forest.min_samples_per_leaf = 2;
  return o;
}

TEST(LalTrainingTest, GeneratesTheSameDataForAnyWorkerCount) {
  LalTrainingOptions o = TinyTraining();
  o.workers = 1;
  const LalTrainingData one = GenerateLalTrainingData(o, {});
  o.workers = 2;
  int calls = 0;
  const LalTrainingData two = GenerateLalTrainingData(o, [&](int, int) { ++calls; });
  EXPECT_GT(calls, 0);
  ASSERT_GT(one.y.size(), 6);
  EXPECT_EQ(one.x, two.x);
  EXPECT_EQ(one.y, two.y);
  EXPECT_EQ(one.x.cols(), policy::kLalFeatureCount);
  // Targets are error reductions: bounded by the error range [−1, 1].
  EXPECT_LE(one.y.cwiseAbs().maxCoeff(), 1.0);
  EXPECT_TRUE(one.x.allFinite());
}

TEST(LalTrainingTest, TrainsAForestWithItsTrainingRecord) {
  LalTrainingReport report;
  std::optional<policy::LalRegressor> forest = TrainLalRegressor(TinyTraining(), {}, &report);
  ASSERT_TRUE(forest) << report.message;
  EXPECT_TRUE(report.ok);
  EXPECT_EQ(forest->num_trees(), 5);
  EXPECT_EQ(forest->metadata().at("states"), 6);
  EXPECT_EQ(forest->metadata().at("seed"), 42);
  std::string why;
  EXPECT_TRUE(policy::LalRegressor::Deserialize(forest->Serialize(), &why)) << why;
  LalTrainingOptions bad = TinyTraining();
  bad.draws = 0;
  EXPECT_FALSE(TrainLalRegressor(bad, {}, &report));
  EXPECT_FALSE(report.message.empty());
}

TEST(BaselineArtifactsTest, AbsentForestIsRefusedWithAReason) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / "safetune_lal_training_test_empty";
  std::filesystem::create_directories(dir);
  std::string why;
  std::optional<AdmetsArtifacts> art = LoadAdmetsArtifacts(dir, &why);
  ASSERT_TRUE(art) << why;
  EXPECT_EQ(art->lal, nullptr);
  EXPECT_EQ(MakeAdmetsPolicy("lal", *art, {}, &why), nullptr);
  EXPECT_NE(why.find("lal_forest.dat"), std::string::npos) << why;
  ASSERT_NE(art->metabo_prior, nullptr);
  EXPECT_NE(MakeAdmetsPolicy("metabo", *art, {}, &why), nullptr) << why;
  // A malformed forest fails the load, never silently drops the policy.
  {
    std::ofstream f(dir / "lal_forest.dat", std::ios::binary);
    f << "not a forest";
  }
  EXPECT_FALSE(LoadAdmetsArtifacts(dir, &why));
  EXPECT_NE(why.find("lal_forest.dat"), std::string::npos) << why;
  std::filesystem::remove_all(dir);
}

// The committed artifacts load, and both policies propose inside the safe set on a synthetic rat.
TEST(BaselineArtifactsTest, ShippedArtifactsGiveSafeProposals) {
  std::string why;
  std::optional<AdmetsArtifacts> art =
      LoadAdmetsArtifacts(SAFETUNE_SOURCE_DIR "/models/admets", &why);
  ASSERT_TRUE(art) << why;
  ASSERT_NE(art->lal, nullptr) << "models/admets/lal_forest.dat is committed";
  EXPECT_EQ(art->lal->metadata().at("features").size(),
            static_cast<std::size_t>(policy::kLalFeatureCount));
  std::mt19937_64 rng(8);
  const SyntheticRat rat = SampleSyntheticRat(SyntheticRatOptions{}, rng);
  ReplayOptions ro;
  AdmetsSurrogate surrogate(ro.space, ro.surrogate);
  policy::History h;
  for (double a : ro.seed_amplitudes) h.push_back({a, std::max(0.05, rat.Observe(a, rng))});
  ASSERT_TRUE(surrogate.Update(h, nullptr));
  for (const char* name : {"metabo", "lal"}) {
    const std::unique_ptr<policy::Policy> p = MakeAdmetsPolicy(name, *art, {}, &why);
    ASSERT_NE(p, nullptr) << why;
    const policy::Proposal prop = p->Propose(h, surrogate.model(), ro.limits(), {});
    ASSERT_TRUE(prop.IsUsable()) << prop.BriefReport();
    const policy::SafeSet safe = policy::ComputeSafeSet(surrogate.model(), ro.limits(), h);
    EXPECT_TRUE(safe.IsAllowed(prop.grid_index)) << name;
  }
}

}  // namespace
}  // namespace safetune::admets
