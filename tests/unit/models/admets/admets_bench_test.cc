#include "models/admets/admets_bench.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <utility>

#include <gtest/gtest.h>

#include "models/admets/rat_twin.h"
#include "models/admets/subject.h"
#include "models/admets/synthetic_rat.h"

namespace safetune::admets {
namespace {

ReplayStep Step(double error, double gain, bool unsafe, double ms) {
  ReplayStep s;
  s.error = error;
  s.info_gain = gain;
  s.unsafe = unsafe;
  s.decision_ms = ms;
  return s;
}

ReplayTrial Trial(double e0, std::vector<ReplayStep> steps, double regret, std::string stop = "") {
  ReplayTrial t;
  t.initial_error = e0;
  t.steps = std::move(steps);
  t.final_error = t.steps.empty() ? e0 : t.steps.back().error;
  t.info_gain = t.steps.empty() ? 0.0 : t.steps.back().info_gain;
  t.da_regret = regret;
  for (const ReplayStep& s : t.steps) t.unsafe_count += s.unsafe ? 1 : 0;
  t.stop_reason = std::move(stop);
  return t;
}

// Two subjects x two trials, three steps requested; one trial stops after one step.
PolicyBenchResult HandMade() {
  PolicyBenchResult r;
  r.label = r.policy = "x";
  ReplayResult a;
  a.subject = "A";
  a.steps = 3;
  a.trajectories.push_back(Trial(
      0.4, {Step(0.3, 0.25, false, 1.0), Step(0.2, 0.5, true, 3.0), Step(0.1, 0.75, false, 2.0)},
      0.1));
  a.trajectories.push_back(Trial(0.2, {Step(0.2, 0.0, false, 5.0)}, 0.3, "chance"));
  ReplayResult b;
  b.subject = "B";
  b.steps = 3;
  b.trajectories.push_back(Trial(
      0.1, {Step(0.1, 0.0, false, 4.0), Step(0.0, 1.0, false, 6.0), Step(0.0, 1.0, false, 7.0)},
      0.0));
  b.trajectories.push_back(Trial(
      0.3, {Step(0.3, 0.0, true, 8.0), Step(0.6, -1.0, true, 9.0), Step(0.45, -0.5, false, 10.0)},
      0.2));
  r.per_subject = {a, b};
  return r;
}

TEST(AdmetsBenchTest, AggregatesMeansIntervalsPooledAndPerStepOverAllTrials) {
  PolicyBenchResult r = HandMade();
  AggregatePolicy(0.0125, &r);
  EXPECT_EQ(r.trials, 4);
  // Per-trial gains 0.75, 0, 1, -0.5: mean 0.3125, sample sd, t(3) = 3.182446.
  const std::vector<double> g = {0.75, 0.0, 1.0, -0.5};
  double ss = 0.0;
  for (double v : g) ss += (v - 0.3125) * (v - 0.3125);
  const double half = 3.182446305284263 * std::sqrt(ss / 3.0) / 2.0;
  EXPECT_NEAR(r.info_gain.mean, 0.3125, 1e-12);
  // engine/eval's t quantile is a table/approximation: agree to 0.05% of the half-width.
  EXPECT_NEAR(r.info_gain.lo, 0.3125 - half, 5e-4 * half);
  EXPECT_NEAR(r.info_gain.hi, 0.3125 + half, 5e-4 * half);
  // Pooled: mean e0 = 0.25, mean eM = (0.1 + 0.2 + 0 + 0.45)/4 = 0.1875 -> 1 - 0.75 = 0.25.
  EXPECT_NEAR(r.initial_error.mean, 0.25, 1e-12);
  EXPECT_NEAR(r.final_error.mean, 0.1875, 1e-12);
  EXPECT_NEAR(r.info_gain_pooled, 0.25, 1e-12);
  EXPECT_NEAR(r.da_regret.mean, 0.15, 1e-12);
  EXPECT_EQ(r.proposals, 10);
  EXPECT_EQ(r.unsafe_proposals, 3);
  EXPECT_NEAR(r.unsafe_rate, 0.3, 1e-12);
  EXPECT_EQ(r.trials_without_unsafe, 2);
  EXPECT_NEAR(r.p_no_unsafe, 0.5, 1e-12);
  EXPECT_EQ(r.stopped_trials, 1);
  ASSERT_EQ(r.stop_reasons.size(), 1u);
  EXPECT_EQ(r.stop_reasons.at("chance"), 1);
  // Decision times 1..10 except none missing: {1,3,2,5,4,6,7,8,9,10}: median 5.5, mean 5.5.
  EXPECT_NEAR(r.decision_ms_median, 5.5, 1e-12);
  EXPECT_NEAR(r.decision_ms_mean, 5.5, 1e-12);
  // Per step, the stopped trial carries its last gain (0) and error (0.2) forward.
  ASSERT_EQ(r.info_gain_per_step.size(), 3u);
  EXPECT_NEAR(r.info_gain_per_step[0], (0.25 + 0.0 + 0.0 + 0.0) / 4, 1e-12);
  EXPECT_NEAR(r.info_gain_per_step[1], (0.5 + 0.0 + 1.0 - 1.0) / 4, 1e-12);
  EXPECT_NEAR(r.info_gain_per_step[2], 0.3125, 1e-12);
  EXPECT_NEAR(r.info_gain_pooled_per_step[1], 1.0 - ((0.2 + 0.2 + 0.0 + 0.6) / 4) / 0.25, 1e-12);
  EXPECT_NEAR(r.info_gain_pooled_per_step[2], r.info_gain_pooled, 1e-12);
}

TEST(AdmetsBenchTest, PooledGainUsesTheFlooredDenominator) {
  PolicyBenchResult r;
  ReplayResult a;
  a.steps = 1;
  a.trajectories.push_back(Trial(0.0, {Step(0.025, -2.0, false, 1.0)}, 0.0));
  r.per_subject = {a};
  AggregatePolicy(0.0125, &r);
  EXPECT_NEAR(r.info_gain_pooled, -2.0, 1e-12);  // (0 - 0.025) / max(0, 0.0125)
}

TEST(AdmetsBenchTest, WilsonIntervalMatchesTheClosedForm) {
  double lo = 0.0, hi = 0.0;
  WilsonInterval95(29, 30, &lo, &hi);
  EXPECT_NEAR(lo, 0.8333, 5e-4);
  EXPECT_NEAR(hi, 0.9941, 5e-4);
  WilsonInterval95(30, 30, &lo, &hi);
  EXPECT_NEAR(hi, 1.0, 1e-12);
  EXPECT_NEAR(lo, 0.8865, 5e-4);
  WilsonInterval95(0, 10, &lo, &hi);
  EXPECT_NEAR(lo, 0.0, 1e-12);
  EXPECT_GT(hi, 0.25);
}

TEST(AdmetsBenchTest, RelativePercentAndThePaperComparisons) {
  EXPECT_NEAR(*RelativePercent(0.79, 0.5), 58.0, 1e-9);
  EXPECT_NEAR(*RelativePercent(-0.5, -1.0), 50.0, 1e-9);  // relative to |b|
  EXPECT_FALSE(RelativePercent(1.0, 0.0).has_value());
  EXPECT_FALSE(RelativePercent(std::nan(""), 1.0).has_value());

  AdmetsBenchResult r;
  auto make = [](std::string label, double gain, double pooled, double ms, double p_safe) {
    PolicyBenchResult p;
    p.label = p.policy = std::move(label);
    p.info_gain.mean = gain;
    p.info_gain_pooled = pooled;
    p.decision_ms_median = ms;
    p.p_no_unsafe = p_safe;
    return p;
  };
  r.policies = {make("meta", 0.79, 0.6, 2.0, 0.97), make("bao", 0.5, 0.4, 1.0, 0.9),
                make("metabo", 0.79 / 1.87, 0.3, 122.0, 0.9), make("lal", 0.3, 0.3, 136.0, 0.9)};
  r.unconstrained = make("meta unconstrained", 0.79 / 0.85, 0.75, 2.0, 0.6);
  PolicyBenchResult skipped = make("random", 0.0, 0.0, 0.0, 1.0);
  skipped.status = PolicyBenchResult::Status::kSkipped;
  skipped.reason = "absent";
  r.policies.push_back(skipped);
  std::vector<BenchComparison> c = PaperComparisons(r);
  auto get = [&](const std::string& key) {
    for (const BenchComparison& x : c) {
      if (x.key == key) return x;
    }
    ADD_FAILURE() << key;
    return BenchComparison{};
  };
  EXPECT_NEAR(*get("meta_vs_bao_info_gain_pct").value, 58.0, 1e-9);
  EXPECT_NEAR(*get("meta_vs_bao_info_gain_pct").value_pooled, 50.0, 1e-9);
  EXPECT_NEAR(*get("meta_vs_bao_info_gain_pct").paper, 58.0, 1e-12);
  EXPECT_TRUE(get("meta_vs_bao_info_gain_pct").caveat.empty());
  EXPECT_NEAR(*get("meta_vs_metabo_info_gain_pct").value, 87.0, 1e-9);
  EXPECT_NEAR(*get("meta_p_no_unsafe_pct").value, 97.0, 1e-9);
  EXPECT_NEAR(*get("meta_unconstrained_p_no_unsafe_pct").value, 60.0, 1e-9);
  EXPECT_NEAR(*get("meta_info_loss_vs_unconstrained_pct").value, 15.0, 1e-9);
  EXPECT_NEAR(*get("meta_info_loss_vs_unconstrained_pct").value_pooled, 20.0, 1e-9);
  EXPECT_NEAR(*get("lal_over_meta_decision_time").value, 68.0, 1e-9);
  EXPECT_NEAR(*get("metabo_over_meta_decision_time").value, 61.0, 1e-9);
  EXPECT_NEAR(*get("bao_over_meta_decision_time").value, 0.5, 1e-9);
  EXPECT_FALSE(get("bao_over_meta_decision_time").paper.has_value());

  // A negative base gain still gives a number, relative to |base|, with a caveat.
  r.policies[1].info_gain.mean = -0.5;
  c = PaperComparisons(r);
  EXPECT_NEAR(*get("meta_vs_bao_info_gain_pct").value, 258.0, 1e-9);
  EXPECT_FALSE(get("meta_vs_bao_info_gain_pct").caveat.empty());

  // Without meta every comparison that involves it is absent with a reason, never a number.
  r.policies.erase(r.policies.begin());
  for (const BenchComparison& x : PaperComparisons(r)) {
    if (x.key == "meta_unconstrained_p_no_unsafe_pct") continue;  // needs the variant only
    EXPECT_FALSE(x.value.has_value()) << x.key;
    EXPECT_FALSE(x.missing.empty()) << x.key;
  }
}

// Two synthetic rats made here: the bench's mechanics need no shared data.
std::pair<SyntheticSubject, SyntheticSubject> TwoSyntheticRats() {
  std::mt19937_64 rng(7);
  SyntheticRat a = SampleSyntheticRat(SyntheticRatOptions{}, rng);
  SyntheticRat b = SampleSyntheticRat(SyntheticRatOptions{}, rng);
  return {SyntheticSubject("synthetic-a", a), SyntheticSubject("synthetic-b", b)};
}

// Drops every wall-clock field so that two runs can be compared exactly.
void StripTimings(nlohmann::json* j) {
  if (j->is_object()) {
    for (const char* k :
         {"decision_ms", "decision_ms_median", "decision_ms_mean", "wall_seconds", "cpu_seconds"}) {
      j->erase(k);
    }
    for (auto& [key, value] : j->items()) StripTimings(&value);
  } else if (j->is_array()) {
    for (nlohmann::json& v : *j) StripTimings(&v);
  }
}

TEST(AdmetsBenchTest, DeterministicForAnyWorkerCountAndEqualToTheReplay) {
  const auto [a, b] = TwoSyntheticRats();
  const std::vector<const Subject*> subjects = {&a, &b};
  std::string why;
  const std::optional<AdmetsArtifacts> art =
      LoadAdmetsArtifacts(SAFETUNE_SOURCE_DIR "/models/admets", &why);
  ASSERT_TRUE(art.has_value()) << why;
  AdmetsBenchOptions o;
  o.replay.trials = 2;
  o.replay.steps = 3;
  o.replay.seed = 11;
  o.policies = {"random", "uncertainty"};
  // Sweep a policy that ignores lambda1: lambda1 = 1 reuses the main run, 0 is replayed and must
  // agree with it.
  o.sweep_policy = "uncertainty";
  o.lambda_sweep = {0.0, 1.0};
  o.run_unconstrained = false;
  o.keep_trajectories = true;
  std::vector<int> seen_done;
  auto run = [&](int workers) {
    o.workers = workers;
    AdmetsBenchSummary s;
    std::optional<AdmetsBenchResult> r = RunAdmetsBench(
        subjects, *art, o, &s, [&](const BenchProgress& p) { seen_done.push_back(p.done); });
    EXPECT_TRUE(r.has_value()) << s.BriefReport();
    return r.value_or(AdmetsBenchResult{});
  };
  const AdmetsBenchResult one = run(1);
  ASSERT_EQ(seen_done.size(), 6u);  // 2 policies x 2 rats + the lambda1 = 0 sweep point x 2 rats
  std::sort(seen_done.begin(), seen_done.end());
  EXPECT_EQ(seen_done.front(), 1);
  EXPECT_EQ(seen_done.back(), 6);
  const AdmetsBenchResult two = run(2);
  EXPECT_EQ(one.jobs, 6);
  nlohmann::json j1 = ToJson(one), j2 = ToJson(two);
  StripTimings(&j1);
  StripTimings(&j2);
  j1["options"].erase("workers");
  j2["options"].erase("workers");
  EXPECT_EQ(j1, j2);

  ASSERT_EQ(one.policies.size(), 2u);
  for (const PolicyBenchResult& p : one.policies) {
    ASSERT_EQ(p.status, PolicyBenchResult::Status::kOk) << p.reason;
    EXPECT_EQ(p.trials, 4);
    EXPECT_EQ(p.info_gain_per_step.size(), 3u);
    ASSERT_EQ(p.per_subject.size(), 2u);
  }
  ASSERT_EQ(one.lambda_sweep.size(), 2u);
  const nlohmann::json main_u = j1["policies"]["uncertainty"];
  for (const PolicyBenchResult& p : one.lambda_sweep) {
    nlohmann::json js = ToJson(p);
    StripTimings(&js);
    EXPECT_EQ(js["per_subject"], main_u["per_subject"]) << p.label;
  }
  EXPECT_FALSE(one.unconstrained.has_value());

  // Each cell is exactly `safetune replay` on that subject with the same options.
  ReplaySummary rs;
  std::unique_ptr<policy::Policy> random =
      MakeAdmetsPolicy("random", *art, AdmetsPolicyOptions{}, &why);
  ASSERT_TRUE(random) << why;
  std::optional<ReplayResult> direct = RunReplay(b, *random, o.replay, &rs);
  ASSERT_TRUE(direct.has_value()) << rs.BriefReport();
  nlohmann::json jd = ToJson(*direct).at("trajectories");
  nlohmann::json jb = j1["policies"]["random"]["per_subject"][1]["trajectories"];
  StripTimings(&jd);
  EXPECT_EQ(jd, jb);
}

// seed_per_subject: subject k replays with DeriveSeed(seed, k), so two copies of the same rat get
// different noise streams (they get the same with the shared seed), and each cell is the replay
// with that derived seed.
TEST(AdmetsBenchTest, SeedPerSubjectGivesEachSubjectItsOwnStreams) {
  std::mt19937_64 rng(5);
  const SyntheticRat rat = SampleSyntheticRat(SyntheticRatOptions{}, rng);
  const SyntheticSubject a("a", rat), b("b", rat);
  AdmetsBenchOptions o;
  o.replay.trials = 2;
  o.replay.steps = 4;
  o.replay.seed = 3;
  o.policies = {"random"};
  o.lambda_sweep.clear();
  o.run_unconstrained = false;
  o.keep_trajectories = true;
  o.workers = 1;
  auto trajectories = [&](bool per_subject, int k) {
    o.seed_per_subject = per_subject;
    AdmetsBenchSummary s;
    const std::optional<AdmetsBenchResult> r =
        RunAdmetsBench({&a, &b}, AdmetsArtifacts{}, o, &s, nullptr);
    EXPECT_TRUE(r.has_value()) << s.BriefReport();
    nlohmann::json j =
        ToJson(r->policies.at(0).per_subject.at(static_cast<std::size_t>(k))).at("trajectories");
    StripTimings(&j);
    return j;
  };
  EXPECT_EQ(trajectories(false, 0), trajectories(false, 1));
  EXPECT_NE(trajectories(true, 0), trajectories(true, 1));
  std::string why;
  std::unique_ptr<policy::Policy> random =
      MakeAdmetsPolicy("random", AdmetsArtifacts{}, AdmetsPolicyOptions{}, &why);
  ASSERT_TRUE(random) << why;
  ReplayOptions ro = o.replay;
  ro.seed = eval::DeriveSeed(3, 1);
  ReplaySummary rs;
  const std::optional<ReplayResult> direct = RunReplay(b, *random, ro, &rs);
  ASSERT_TRUE(direct.has_value()) << rs.BriefReport();
  nlohmann::json jd = ToJson(*direct).at("trajectories");
  StripTimings(&jd);
  EXPECT_EQ(jd, trajectories(true, 1));
}

TEST(AdmetsBenchTest, RefusedPoliciesAreSkippedWithTheFactoryReason) {
  const SyntheticSubject a = TwoSyntheticRats().first;
  AdmetsBenchOptions o;
  o.replay.trials = 1;
  o.replay.steps = 2;
  o.policies = {"random", "meta", "no_such_policy"};
  o.lambda_sweep = {0.0, 1.0};
  AdmetsBenchSummary s;
  // No artifacts at all: meta (whatever the factory says about it) cannot be built.
  std::optional<AdmetsBenchResult> r = RunAdmetsBench({&a}, AdmetsArtifacts{}, o, &s, nullptr);
  ASSERT_TRUE(r.has_value()) << s.BriefReport();
  ASSERT_EQ(r->policies.size(), 3u);
  EXPECT_EQ(r->policies[0].status, PolicyBenchResult::Status::kOk);
  for (int i : {1, 2}) {
    EXPECT_EQ(r->policies[i].status, PolicyBenchResult::Status::kSkipped);
    EXPECT_FALSE(r->policies[i].reason.empty());
  }
  ASSERT_EQ(r->lambda_sweep.size(), 2u);
  for (const PolicyBenchResult& p : r->lambda_sweep) {
    EXPECT_EQ(p.status, PolicyBenchResult::Status::kSkipped) << p.label;
  }
  ASSERT_TRUE(r->unconstrained.has_value());
  EXPECT_EQ(r->unconstrained->status, PolicyBenchResult::Status::kSkipped);
  EXPECT_EQ(r->jobs, 1);
  const nlohmann::json j = ToJson(*r);
  EXPECT_EQ(j["policies"]["meta"]["status"], "skipped");
  EXPECT_TRUE(j["comparisons"]["meta_vs_bao_info_gain_pct"]["value"].is_null());
  EXPECT_FALSE(j["comparisons"]["meta_vs_bao_info_gain_pct"]["missing"].get<std::string>().empty());

  AdmetsBenchOptions bad = o;
  bad.workers = 0;
  EXPECT_FALSE(RunAdmetsBench({&a}, AdmetsArtifacts{}, bad, &s, nullptr).has_value());
  EXPECT_EQ(s.status, AdmetsBenchStatus::kInvalidOptions);
  EXPECT_FALSE(RunAdmetsBench({}, AdmetsArtifacts{}, o, &s, nullptr).has_value());
  EXPECT_EQ(s.status, AdmetsBenchStatus::kNoSubjects);
}

}  // namespace
}  // namespace safetune::admets
