#include "models/admets/admets_replay.h"

#include <optional>
#include <stdexcept>

#include <gtest/gtest.h>

#include "engine/policy/baselines.h"
#include "models/admets/rat_twin.h"
#include "tests/shared_data.h"

namespace safetune::admets {
namespace {

// The twin of one of the six rats, or nullopt when the shared data is absent (the caller skips).
std::optional<RatTwin> LoadTwin(const std::string& id) {
  const std::optional<std::string> csv = shared_data::SixRatsCsv();
  if (!csv) return std::nullopt;
  DatasetSummary ds;
  std::optional<Dataset> d = ParseDatasetCsv(*csv, DatasetOptions{}, &ds);
  RatTwinSummary ts;
  std::optional<RatTwin> t;
  if (d) t = RatTwin::FromDataset(*d, id, RatTwinOptions{}, &ts);
  // The data is there but broken: fail with the reason, never skip and never dereference.
  if (!t) throw std::runtime_error(id + ": " + (d ? ts.BriefReport() : ds.message));
  return t;
}

ReplayOptions Small(int trials, int steps) {
  ReplayOptions o;
  o.trials = trials;
  o.steps = steps;
  o.seed = 3;
  return o;
}

TEST(AdmetsReplayTest, JsonHasTheIssueShapeAndSaneValues) {
  const std::optional<RatTwin> loaded = LoadTwin("ARN052");
  if (!loaded) GTEST_SKIP() << shared_data::Absent(shared_data::SixRatsCsvPath());
  const RatTwin& twin = *loaded;
  ReplaySummary s;
  const std::optional<ReplayResult> r =
      RunReplay(twin, *policy::MakeBaselinePolicy("bao"), Small(3, 6), &s);
  ASSERT_TRUE(r.has_value()) << s.BriefReport();
  const nlohmann::json j = ToJson(*r);
  for (const char* key : {"subject", "policy", "trials", "steps", "info_gain", "final_error",
                          "unsafe_rate", "decision_ms_median", "trajectories"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_EQ(j.at("subject"), "ARN052");
  EXPECT_EQ(j.at("policy"), "bao");
  EXPECT_EQ(j.at("trials"), 3);
  EXPECT_EQ(j.at("steps"), 6);
  ASSERT_EQ(j.at("trajectories").size(), 3u);
  EXPECT_NEAR(j.at("true_optimum").get<double>(), 1.15, 0.051);  // README's argmax, below 2.40 V
  const double unsafe = j.at("unsafe_rate");
  EXPECT_GE(unsafe, 0.0);
  EXPECT_LE(unsafe, 1.0);
  EXPECT_GE(j.at("decision_ms_median").get<double>(), 0.0);
  EXPECT_EQ(j.at("info_gain_per_step").size(), 6u);
  for (const nlohmann::json& t : j.at("trajectories")) {
    EXPECT_LE(t.at("steps").size(), 6u);
    EXPECT_GE(t.at("final_error").get<double>(), 0.0);
    EXPECT_LE(t.at("final_error").get<double>(), 1.0);
    EXPECT_LE(t.at("info_gain").get<double>(), 1.0);
    EXPECT_GE(t.at("da_regret").get<double>(), -1e-12);  // a* is the true safe optimum
    for (const nlohmann::json& st : t.at("steps")) {
      const double a = st.at("amplitude");
      EXPECT_GE(a, 0.0);
      EXPECT_LE(a, 4.0);
      EXPECT_GE(st.at("observed_ds").get<double>(), -1.0);
      EXPECT_LE(st.at("observed_ds").get<double>(), 1.0);
      EXPECT_EQ(st.at("unsafe").get<bool>(), st.at("true_ds").get<double>() < 0.0);
    }
  }
  // Round trip through text: every number is finite (no nulls from NaN).
  EXPECT_EQ(nlohmann::json::parse(j.dump()), j);
}

// Everything but the wall-clock times is a function of the seed.
nlohmann::json WithoutTimes(nlohmann::json j) {
  j.erase("decision_ms_median");
  for (nlohmann::json& t : j.at("trajectories")) {
    for (nlohmann::json& st : t.at("steps")) st.erase("decision_ms");
  }
  return j;
}

// Determinism is the replay's, whatever the subject: a synthetic rat made here (no shared data).
TEST(AdmetsReplayTest, DeterministicForAFixedSeed) {
  const SyntheticSubject twin("synthetic", SyntheticRat{});
  for (std::string_view name : policy::BaselinePolicyNames()) {
    SCOPED_TRACE(std::string(name));
    ReplaySummary s;
    const std::unique_ptr<policy::Policy> p = policy::MakeBaselinePolicy(name);
    const std::optional<ReplayResult> a = RunReplay(twin, *p, Small(2, 4), &s);
    const std::optional<ReplayResult> b = RunReplay(twin, *p, Small(2, 4), &s);
    ASSERT_TRUE(a && b) << s.BriefReport();
    EXPECT_EQ(WithoutTimes(ToJson(*a)), WithoutTimes(ToJson(*b)));
    ReplayOptions other = Small(2, 4);
    other.seed = 4;
    const std::optional<ReplayResult> c = RunReplay(twin, *p, other, &s);
    ASSERT_TRUE(c);
    EXPECT_NE(WithoutTimes(ToJson(*a)).at("trajectories"),
              WithoutTimes(ToJson(*c)).at("trajectories"));
  }
}

TEST(AdmetsReplayTest, EveryProposalRespectsTheLimits) {
  const std::optional<RatTwin> loaded = LoadTwin("ARN082");  // the lowest threshold, 1.45 V
  if (!loaded) GTEST_SKIP() << shared_data::Absent(shared_data::SixRatsCsvPath());
  const RatTwin& twin = *loaded;
  ReplayOptions o = Small(4, 15);
  o.max_step = 0.5;
  o.hard_max = 3.0;
  for (std::string_view name : policy::BaselinePolicyNames()) {
    SCOPED_TRACE(std::string(name));
    ReplaySummary s;
    const std::optional<ReplayResult> r = RunReplay(twin, *policy::MakeBaselinePolicy(name), o, &s);
    ASSERT_TRUE(r.has_value()) << s.BriefReport();
    for (const ReplayTrial& t : r->trajectories) {
      // The seeds' observations are not in the trajectory; the step anchor after them is at
      // most 1 V, so check each step against the previous safe observation it knows of.
      double anchor = -1.0;
      for (const ReplayStep& st : t.steps) {
        EXPECT_LE(st.amplitude, o.hard_max + 1e-12);
        if (anchor >= 0.0) {
          EXPECT_LE(std::abs(st.amplitude - anchor), o.max_step + 1e-9);
        }
        // Certified by the chance constraint, or one of the declared-safe settings (the seeds).
        if (st.safety_basis == "certified") {
          EXPECT_GE(st.probability_safe, 1.0 - o.epsilon - 1e-9);
        } else {
          EXPECT_EQ(st.safety_basis, "declared_safe");
          EXPECT_TRUE(st.amplitude == 0.0 || st.amplitude == 0.5 || st.amplitude == 1.0)
              << st.amplitude;
        }
        if (st.observed_ds >= 0.0) anchor = st.amplitude;
      }
      EXPECT_EQ(t.steps.size() < 15u, !t.stop_reason.empty());
    }
    int without_unsafe = 0;
    for (const ReplayTrial& t : r->trajectories) without_unsafe += t.unsafe_count == 0 ? 1 : 0;
    EXPECT_EQ(r->trials_without_unsafe, without_unsafe);
    EXPECT_EQ(ToJson(*r).at("trials_without_unsafe").get<int>(), without_unsafe);
  }
}

TEST(AdmetsReplayTest, RunsOnSyntheticSubjectsAndRejectsBadOptions) {
  SyntheticRat rat;  // defaults: threshold 2.5 V
  const SyntheticSubject subject("synthetic", rat);
  ReplaySummary s;
  const std::optional<ReplayResult> r =
      RunReplay(subject, *policy::MakeBaselinePolicy("uncertainty"), Small(2, 5), &s);
  ASSERT_TRUE(r.has_value()) << s.BriefReport();
  EXPECT_EQ(r->subject, "synthetic");
  ReplayOptions bad = Small(2, 5);
  bad.hard_max = 9.0;
  EXPECT_FALSE(RunReplay(subject, *policy::MakeBaselinePolicy("random"), bad, &s).has_value());
  EXPECT_EQ(s.status, ReplayStatus::kInvalidOptions);
  SyntheticRat never_safe;
  never_safe.d0 = -0.5;
  never_safe.d_inf = -0.6;
  EXPECT_FALSE(RunReplay(SyntheticSubject("bad", never_safe), *policy::MakeBaselinePolicy("random"),
                         Small(1, 1), &s)
                   .has_value());
  EXPECT_EQ(s.status, ReplayStatus::kNoTrueSafeOptimum);
}

}  // namespace
}  // namespace safetune::admets

namespace safetune::admets {
namespace {

// Measured over base seeds 1–8 (12 trials each) on ARN052: uncertainty and bao beat random on the
// mean and the pooled information gain and on the final error in every one, by >= 0.15 pooled.
TEST(AdmetsReplayTest, UncertaintyAndBaoBeatRandomOnArn052) {
  const std::optional<RatTwin> loaded = LoadTwin("ARN052");
  if (!loaded) GTEST_SKIP() << shared_data::Absent(shared_data::SixRatsCsvPath());
  const RatTwin& twin = *loaded;
  ReplayOptions o;
  o.trials = 12;
  o.steps = 15;
  o.seed = 1;
  ReplaySummary s;
  const std::optional<ReplayResult> random =
      RunReplay(twin, *policy::MakeBaselinePolicy("random"), o, &s);
  ASSERT_TRUE(random) << s.BriefReport();
  for (const char* name : {"uncertainty", "bao"}) {
    SCOPED_TRACE(name);
    const std::optional<ReplayResult> r = RunReplay(twin, *policy::MakeBaselinePolicy(name), o, &s);
    ASSERT_TRUE(r) << s.BriefReport();
    EXPECT_GT(r->info_gain.mean, random->info_gain.mean);
    EXPECT_GT(r->info_gain_pooled, random->info_gain_pooled + 0.1);
    EXPECT_LT(r->final_error.mean, random->final_error.mean);
  }
}

}  // namespace
}  // namespace safetune::admets
