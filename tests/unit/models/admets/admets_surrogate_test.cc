// AdmetsSurrogate and its helpers (models/admets/admets_surrogate.h): the grid, the policy
// limits of a session's SafetySpec, and the GP the policies see: the incremental update agrees
// with conditioning from scratch, a changed history is conditioned from scratch, the objective
// is DA = a·DS, and a history the GP cannot take leaves the model as it was.
#include "models/admets/admets_surrogate.h"

#include <cmath>
#include <limits>
#include <stdexcept>

#include <gtest/gtest.h>

namespace safetune::admets {
namespace {

TEST(AdmetsSurrogate, GridOfIncludesTheMaxWithinHalfAStep) {
  const Eigen::VectorXd g = GridOf({.min = 0.0, .max = 4.0, .step = 0.05});
  ASSERT_EQ(g.size(), 81);
  EXPECT_DOUBLE_EQ(g(0), 0.0);
  EXPECT_DOUBLE_EQ(g(80), 4.0);
  EXPECT_DOUBLE_EQ(g(1) - g(0), 0.05);
  // A max off the step's lattice: rounded to the nearest grid count.
  EXPECT_EQ(GridOf({.min = 0.0, .max = 1.02, .step = 0.25}).size(), 5);  // 0 .. 1.0
  EXPECT_EQ(GridOf({.min = 0.0, .max = 1.2, .step = 0.25}).size(), 6);   // 0 .. 1.25
  EXPECT_EQ(GridOf({.min = 1.0, .max = 1.0, .step = 0.1}).size(), 1);
}

TEST(AdmetsSurrogate, LimitsFromSpecCarriesEveryField) {
  SafetySpec spec;
  spec.threshold = 0.1;
  spec.epsilon = 0.2;
  spec.hard_max = 3.0;
  spec.max_step = 0.5;
  spec.safe_settings = {0.0, 0.5};
  spec.safe_below = 0.25;
  const policy::SafetyLimits l = LimitsFromSpec(spec, {.min = 0.5, .max = 4.0, .step = 0.05});
  EXPECT_EQ(l.threshold, 0.1);
  EXPECT_EQ(l.epsilon, 0.2);
  EXPECT_EQ(l.hard_min, 0.5);  // the space's min, not the spec's
  EXPECT_EQ(l.hard_max, 3.0);
  EXPECT_EQ(l.max_step, 0.5);
  EXPECT_EQ(l.declared_safe, (std::vector<double>{0.0, 0.5}));
  EXPECT_EQ(l.declared_safe_below, 0.25);
  EXPECT_EQ(l.confidence.quantile, AdmetsConfidence().quantile);  // no stored rule: the default
  EXPECT_EQ(l.confidence.beta_scale, AdmetsConfidence().beta_scale);
  spec.safe_below.reset();
  EXPECT_TRUE(std::isnan(LimitsFromSpec(spec, {}).declared_safe_below));
}

TEST(AdmetsSurrogate, AStoredRuleIsUsedAndACorruptOneThrows) {
  SafetySpec spec;
  spec.confidence = {{"rule", "student_t"}};
  EXPECT_EQ(ConfidenceOf(spec).quantile, policy::ConfidenceOptions::Quantile::kStudentT);
  spec.confidence = {{"rule", "cauchy"}};
  EXPECT_THROW(ConfidenceOf(spec), std::runtime_error);
}

policy::History Seeds() { return {{0.0, 0.05}, {0.5, 0.2}, {1.0, 0.3}}; }

TEST(AdmetsSurrogate, OneMoreObservationAgreesWithConditioningFromScratch) {
  const AmplitudeSpace space;
  AdmetsSurrogate incremental(space, {});
  AdmetsSurrogate scratch(space, {});
  policy::History h = Seeds();
  gp::FitSummary fit;
  ASSERT_TRUE(incremental.Update(h, &fit)) << fit.message;
  h.push_back({1.5, 0.25});
  ASSERT_TRUE(incremental.Update(h, &fit)) << fit.message;  // the rank-one path
  ASSERT_TRUE(scratch.Update(h, nullptr));                  // from nothing: SetData
  EXPECT_EQ(fit.status, gp::FitStatus::kConverged);
  EXPECT_EQ(fit.message, "hyperparameters held fixed");
  ASSERT_EQ(incremental.gp().num_observations(), 4);
  const policy::GridModel& a = incremental.model();
  const policy::GridModel& b = scratch.model();
  ASSERT_EQ(a.size(), b.size());
  for (int g = 0; g < a.size(); ++g) {
    EXPECT_NEAR(a.mean(g), b.mean(g), 1e-9) << g;
    EXPECT_NEAR(a.std(g), b.std(g), 1e-9) << g;
  }
  // The objective is DA = a · DS: its scale is the grid itself.
  EXPECT_EQ(a.objective_scale, incremental.grid());
  EXPECT_DOUBLE_EQ(a.ObjectiveMean(20), a.grid(20) * a.mean(20));
  EXPECT_EQ(a.gp, &incremental.gp());
}

TEST(AdmetsSurrogate, AHistoryThatIsNoExtensionIsConditionedFromScratch) {
  AdmetsSurrogate s({}, {});
  ASSERT_TRUE(s.Update(Seeds(), nullptr));
  // Same length + 1 but an earlier outcome changed: not a prefix, so the data are replaced.
  policy::History changed = Seeds();
  changed[1].outcome = -0.4;
  changed.push_back({1.5, 0.25});
  ASSERT_TRUE(s.Update(changed, nullptr));
  AdmetsSurrogate fresh({}, {});
  ASSERT_TRUE(fresh.Update(changed, nullptr));
  EXPECT_EQ(s.gp().outputs(), fresh.gp().outputs());
  for (int g = 0; g < s.model().size(); ++g) {
    EXPECT_NEAR(s.model().mean(g), fresh.model().mean(g), 1e-9) << g;
  }
  // A shorter history replaces the data too.
  ASSERT_TRUE(s.Update({{0.0, 0.05}}, nullptr));
  EXPECT_EQ(s.gp().num_observations(), 1);
}

TEST(AdmetsSurrogate, ANonFiniteOutcomeFailsAndKeepsTheModel) {
  AdmetsSurrogate s({}, {});
  ASSERT_TRUE(s.Update(Seeds(), nullptr));
  const Eigen::VectorXd before = s.model().mean;
  policy::History bad = Seeds();
  bad.push_back({1.5, std::numeric_limits<double>::quiet_NaN()});
  gp::FitSummary fit;
  EXPECT_FALSE(s.Update(bad, &fit));
  EXPECT_EQ(fit.status, gp::FitStatus::kFailed);
  EXPECT_FALSE(fit.message.empty());
  EXPECT_EQ(s.model().mean, before);
}

}  // namespace
}  // namespace safetune::admets
