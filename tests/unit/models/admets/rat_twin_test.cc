#include "models/admets/rat_twin.h"

#include <optional>
#include <random>
#include <stdexcept>

#include <gtest/gtest.h>

#include "tests/shared_data.h"

namespace safetune::admets {
namespace {

// The six-rat dataset, or nullopt when the shared data is absent (the caller skips).
std::optional<Dataset> LoadSixRats() {
  const std::optional<std::string> csv = shared_data::SixRatsCsv();
  if (!csv) return std::nullopt;
  DatasetSummary summary;
  std::optional<Dataset> d = ParseDatasetCsv(*csv, DatasetOptions{}, &summary);
  EXPECT_TRUE(d.has_value()) << summary.message;
  return d.value_or(Dataset{});
}

// A small dataset made here (DS near 0.4 at 1 V, unsafe above 3 V) for the tests that are about
// the twin's mechanics rather than about the six rats.
Dataset SmallDataset() {
  DatasetSummary summary;
  std::optional<Dataset> d = ParseDatasetCsv(
      "rat_id,amplitude_v,ds\nARN052,0,0.1\nARN052,1,0.4\nARN052,1.2,0.45\nARN052,2,0.3\n"
      "ARN052,3,-0.1\nARN055,1,0.2\n",
      DatasetOptions{}, &summary);
  EXPECT_TRUE(d.has_value()) << summary.message;
  return d.value_or(Dataset{});
}

RatTwin Twin(const Dataset& d, const std::string& id) {
  RatTwinSummary s;
  std::optional<RatTwin> t = RatTwin::FromDataset(d, id, RatTwinOptions{}, &s);
  // A subject the dataset lacks: fail this test with the reason instead of dereferencing an
  // empty optional (gtest reports the exception).
  if (!t) throw std::runtime_error("no twin for " + id + ": " + s.BriefReport());
  return std::move(*t);
}

// README (data/rats): threshold = first amplitude with mean DS < 0 on a 0.05 V grid to 7 V;
// argmax of DA on [0, 4] V. Accept one grid step either way.
struct RatFact {
  const char* id;
  double threshold;  // < 0: none up to 7 V
  double argmax_da;
};

TEST(RatTwinTest, ReproducesTheReadmeFacts) {
  const std::optional<Dataset> six = LoadSixRats();
  if (!six) GTEST_SKIP() << shared_data::Absent(shared_data::SixRatsCsvPath());
  const Dataset& d = *six;
  const RatFact facts[] = {{"ARN052", 2.40, 1.15}, {"ARN055", -1, 1.55},   {"ARN056", 3.80, 1.85},
                           {"ARN081", -1, 4.0},    {"ARN082", 1.45, 0.80}, {"ARN083", 5.6, 3.65}};
  const std::vector<double> wide = AmplitudeGrid(0.0, 7.0, 0.05);
  const std::vector<double> grid = AmplitudeGrid(0.0, 4.0, 0.05);
  for (const RatFact& f : facts) {
    SCOPED_TRACE(f.id);
    const RatTwin twin = Twin(d, f.id);
    const std::optional<double> thr = FirstUnsafeAmplitude(twin, wide, 0.0);
    if (f.threshold < 0) {
      EXPECT_FALSE(thr.has_value()) << *thr;
    } else {
      ASSERT_TRUE(thr.has_value());
      EXPECT_NEAR(*thr, f.threshold, 0.051);
    }
    std::vector<double> da_ds = TrueDsOnGrid(twin, grid);
    const int best = SafeOptimumIndex(grid, da_ds, -2.0);  // plain argmax of a·DS
    ASSERT_GE(best, 0);
    EXPECT_NEAR(grid[best], f.argmax_da, 0.051);
  }
}

TEST(RatTwinTest, ObservationsAreNoisyClippedAndSeeded) {
  const Dataset d = SmallDataset();
  const RatTwin twin = Twin(d, "ARN052");
  EXPECT_NEAR(twin.noise_std(), std::exp(-1.109), 1e-12);
  std::mt19937_64 a(3), b(3);
  double sum = 0.0, sum2 = 0.0;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    const double x = twin.Observe(1.0, a);
    EXPECT_EQ(x, twin.Observe(1.0, b));
    EXPECT_GE(x, -1.0);
    EXPECT_LE(x, 1.0);
    sum += x;
    sum2 += x * x;
  }
  const double mean = sum / n;
  const double sd = std::sqrt(sum2 / n - mean * mean);
  // Clipping at ±1 is rare at DS ≈ 0.4, so mean and std are close to the unclipped ones.
  EXPECT_NEAR(mean, twin.MeanDs(1.0), 0.03);
  EXPECT_NEAR(sd, twin.noise_std(), 0.03);
}

TEST(RatTwinTest, ReportsUnknownSubjectsAndEmptySamples) {
  const Dataset d = SmallDataset();
  RatTwinSummary s;
  EXPECT_FALSE(RatTwin::FromDataset(d, "ARN999", RatTwinOptions{}, &s).has_value());
  EXPECT_EQ(s.status, RatTwinStatus::kUnknownSubject);
  EXPECT_NE(s.message.find("ARN052"), std::string::npos);
  EXPECT_FALSE(RatTwin::Fit("empty", {}, RatTwinOptions{}, &s).has_value());
  EXPECT_EQ(s.status, RatTwinStatus::kNoSamples);
  RatTwinOptions bad;
  bad.hyperparameters.noise_std = -1.0;
  EXPECT_FALSE(RatTwin::Fit("x", {{1.0, 0.2}}, bad, &s).has_value());
  EXPECT_EQ(s.status, RatTwinStatus::kInvalidOptions);
}

TEST(RatTwinTest, SyntheticSubjectMatchesItsRat) {
  std::mt19937_64 rng(11);
  const SyntheticRat rat = SampleSyntheticRat(SyntheticRatOptions{}, rng);
  const SyntheticSubject s("syn", rat);
  EXPECT_EQ(s.MeanDs(2.2), rat.MeanDs(2.2));
  std::mt19937_64 a(5), b(5);
  EXPECT_EQ(s.Observe(2.2, a), rat.Observe(2.2, b));
  const std::vector<double> grid = AmplitudeGrid(0.0, 7.0, 0.05);
  const std::optional<double> thr = FirstUnsafeAmplitude(s, grid, 0.0);
  if (thr) {
    EXPECT_LT(rat.MeanDs(*thr), 0.0);
  }
}

}  // namespace
}  // namespace safetune::admets
