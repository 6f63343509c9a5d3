#include "models/aircraft/aircraft_bench.h"

#include <memory>
#include <string>

#include <gtest/gtest.h>

#include "engine/milp/cbc_solver.h"
#include "models/aircraft/plant.h"

namespace safetune::aircraft {
namespace {

// The realized return to the L1 sphere on the true GTM plant (not the model) at several ε: every
// usable decision's x_{t+T} is checked with the sphere the chance row encodes. A few decisions on a
// 15 % left tip from its own trim; the rows are conservative (triangle and union bounds), so the
// realized rate must be at least 1 − ε less a small-sample allowance.
TEST(AircraftReturn, RealizedReturnOnTheGtmPlantAtSeveralEpsilons) {
  std::string why;
  std::unique_ptr<LearningFrame> frame = LearningFrame::Create(LearningFrameOptions{}, &why);
  ASSERT_NE(frame, nullptr) << why;
  DamageVector damage;
  damage.wing_tip_fraction = 0.15;
  TrimOptions t;
  const TrimResult trim = TrimLevelFlight(GtmAircraft(damage), t);
  ASSERT_TRUE(trim.summary.IsUsable());
  const Eigen::VectorXd hold =
      (trim.controls - frame->trim().controls).cwiseQuotient(frame->options().control_half_range);
  CbcMilpSolver cbc;
  for (double eps : {0.05, 0.3}) {
    GtmPlantOptions po;
    po.start_from_damaged_trim = true;
    std::unique_ptr<GtmPlant> plant = GtmPlant::Create(po, &why);
    ASSERT_NE(plant, nullptr) << why;
    ASSERT_TRUE(plant->Reset(PlantDamage{damage}).ok());
    Eigen::VectorXd x = frame->StateFromObservation(plant->Observe());
    TransitionLog log;
    auto apply = [&](const Eigen::VectorXd& u) {
      for (int k = 0; k < frame->plant_steps_per_action(); ++k)
        ASSERT_TRUE(plant->StepFixed(frame->PhysicalControls(u)).ok());
      const Eigen::VectorXd next = frame->StateFromObservation(plant->Observe());
      log.Add(x, u, next, frame->NominalNext(x, u));
      x = next;
    };
    Eigen::VectorXd u = hold;
    for (int i = 0; i < 6; ++i) {
      u = hold;
      u(i % 4) += (i % 2 == 0 ? 0.1 : -0.1);
      apply(u);
    }
    DecisionOptions opt;
    opt.policy = AircraftPolicy::kPassive;
    opt.epsilon = eps;
    opt.ensemble.adam.max_epochs = 60;
    int usable = 0, returned = 0;
    for (int d = 0; d < 8; ++d) {
      opt.seed = 100 + d;
      const Decision dec = Decide(*frame, log, x, u, opt, nullptr, cbc);
      const Eigen::VectorXd U = dec.IsUsable() ? dec.action : Eigen::VectorXd(hold.replicate(2, 1));
      for (int s = 0; s < 2; ++s) {
        u = U.segment(4 * s, 4);
        apply(u);
      }
      if (!dec.IsUsable()) continue;
      ++usable;
      returned += frame->L1Distance(x) <= 1.0 ? 1 : 0;
    }
    ASSERT_GE(usable, 4) << "eps " << eps;
    EXPECT_GE(static_cast<double>(returned) / usable, 1.0 - eps - 0.15) << "eps " << eps;
  }
}

// The bench runs end to end on a tiny protocol: rules present, meta absent without a network,
// every metric finite.
TEST(AircraftBench, RunsAndReportsEveryRuleButAbsentMeta) {
  AircraftBenchOptions o;
  o.held_out = HeldOutKind::kSynthetic;
  o.synthetic_cases = 1;
  o.trials = 1;
  o.decisions = 2;
  o.held_out_transitions = 50;
  o.policies = {AircraftPolicy::kRandom, AircraftPolicy::kPassive};
  o.decision.ensemble.adam.max_epochs = 40;
  std::string why;
  ASSERT_TRUE(o.IsValid(&why)) << why;
  CbcMilpSolver cbc;
  const nlohmann::json j = RunAircraftBench(o, cbc, &why);
  ASSERT_FALSE(j.is_null()) << why;
  EXPECT_EQ(j.at("meta").get<std::string>().rfind("absent", 0), 0u);
  for (const char* p : {"random", "passive"}) {
    const nlohmann::json& s = j.at("policies").at(p);
    EXPECT_TRUE(s.at("gain_pooled").is_number()) << p;
    EXPECT_EQ(s.at("gain_per_decision").size(), 3u) << p;
    EXPECT_GE(s.at("return_l1_per_decision").get<double>(), 0.0);
  }
  o.policies = {AircraftPolicy::kMeta};
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("meta"), std::string::npos);
  o.policies = {AircraftPolicy::kRandom};
  o.plant = "747";
  EXPECT_FALSE(o.IsValid(&why));
}

}  // namespace
}  // namespace safetune::aircraft
