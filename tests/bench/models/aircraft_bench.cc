// Step cost of the GTM T2 simulator: one agent step is 0.05 s of flight = 10 RK4 substeps of
// 0.005 s (40 evaluations of the state equation). Target: <= 20 us per agent step.
//
//   build/<dir>/tests/bench/models/models_aircraft_bench --benchmark_min_time=2
#include <benchmark/benchmark.h>

#include "models/aircraft/gtm_simulator.h"
#include "models/aircraft/linear_747.h"
#include "models/aircraft/modes.h"
#include "models/aircraft/plant.h"
#include "models/aircraft/trim.h"

namespace safetune::aircraft {
namespace {

DamageVector CombinedDamage() {
  DamageVector d;
  d.wing_tip_fraction = 0.2;
  d.stabilizer_fraction = 0.5;
  d.vertical_tail_fraction = 0.3;
  return d;
}

void BM_GtmDerivative(benchmark::State& state) {
  const GtmAircraft ac(state.range(0) ? CombinedDamage() : DamageVector{});
  const TrimResult t = TrimLevelFlight(GtmAircraft(), TrimOptions{});
  GtmState x = t.state, xdot;
  x[GtmIndex::kP] = 0.1;
  for (auto _ : state) {
    ac.Derivative(x, t.controls, &xdot);
    benchmark::DoNotOptimize(xdot);
  }
}
BENCHMARK(BM_GtmDerivative)->Arg(0)->Arg(1)->ArgName("damaged");

void BM_GtmAgentStep(benchmark::State& state) {
  GtmSimulation sim;
  const TrimResult t = TrimLevelFlight(GtmAircraft(), TrimOptions{});
  sim.Reset(t.state);
  if (state.range(0)) sim.ApplyDamage(CombinedDamage());
  // Small oscillating commands keep the aircraft near trim for the whole run.
  GtmControls u = t.controls;
  long long k = 0;
  for (auto _ : state) {
    u[kAileronCmd] = t.controls[kAileronCmd] + ((k++ & 16) ? 0.5 : -0.5);
    sim.Step(u);
    benchmark::DoNotOptimize(sim.state());
    if ((k & 1023) == 0) {
      state.PauseTiming();
      sim.Reset(t.state);
      if (state.range(0)) sim.ApplyDamage(CombinedDamage());
      state.ResumeTiming();
    }
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_GtmAgentStep)->Arg(0)->Arg(1)->ArgName("damaged");

void BM_GtmPlantStep(benchmark::State& state) {
  std::string why;
  std::unique_ptr<GtmPlant> plant = GtmPlant::Create(GtmPlant::Options{}, &why);
  plant->Reset(PlantDamage{CombinedDamage()});
  const GtmControls u = plant->nominal_trim().controls;
  Eigen::VectorXd y(plant->observation_size());
  long long k = 0;
  for (auto _ : state) {
    plant->StepFixed(u);
    plant->Observe(y);
    benchmark::DoNotOptimize(y.data());
    if ((++k & 255) == 0) {
      state.PauseTiming();
      plant->Reset(PlantDamage{CombinedDamage()});
      state.ResumeTiming();
    }
  }
}
BENCHMARK(BM_GtmPlantStep);

void BM_Trim(benchmark::State& state) {
  const GtmAircraft ac(state.range(0) ? CombinedDamage() : DamageVector{});
  for (auto _ : state) {
    TrimResult t = TrimLevelFlight(ac, TrimOptions{});
    benchmark::DoNotOptimize(t.alpha_deg);
  }
}
BENCHMARK(BM_Trim)->Arg(0)->Arg(1)->ArgName("damaged")->Unit(benchmark::kMicrosecond);

void BM_LinearizeAndModes(benchmark::State& state) {
  const GtmAircraft ac;
  const TrimResult t = TrimLevelFlight(ac, TrimOptions{});
  for (auto _ : state) {
    ModeSet m = ExtractModes(Linearize(ac, t));
    benchmark::DoNotOptimize(m.short_period.freq_hz);
  }
}
BENCHMARK(BM_LinearizeAndModes)->Unit(benchmark::kMicrosecond);

void BM_Linear747Step(benchmark::State& state) {
  std::string why;
  std::unique_ptr<Linear747Plant> p = Linear747Plant::Create(Linear747Plant::Options{}, &why);
  p->Reset(PlantDamage{Linear747Damage::kWing});
  Eigen::VectorXd u = Eigen::VectorXd::Zero(4);
  long long k = 0;
  for (auto _ : state) {
    p->Step(u);
    benchmark::DoNotOptimize(p->state());
    if ((++k & 1023) == 0) p->Reset(PlantDamage{Linear747Damage::kWing});
  }
}
BENCHMARK(BM_Linear747Step);

}  // namespace
}  // namespace safetune::aircraft

BENCHMARK_MAIN();
