// Simulator speed (the Simulator issue): simulating corridor-3src (16
// channels at 48 kHz, three sources, reflection order 2) must run at least 5x
// faster than real time on one core. Each benchmark simulates `kSeconds` of
// the run and reports `x_realtime` = simulated seconds / CPU seconds. The
// variants take one part away at a time to show what dominates, as ratios
// within one run: no lasers, reflection order 0 and 1, no floor/ceiling.
//
//   build/bin/sonomap-bench-sim [--benchmark_filter=...]

#include <benchmark/benchmark.h>

#include <cstdlib>
#include <string>

#include "robot_agent/sim/simulator.h"

namespace {

using sonomap::sim::Scenario;

constexpr double kSeconds = 2.0;

Scenario Corridor() {
  const char* dir = std::getenv("SONOMAP_SOURCE_DIR");
  const std::string path = std::string(dir ? dir : SONOMAP_SOURCE_DIR_DEFAULT) + "/robot_agent/scenarios/corridor-3src.json";
  auto s = sonomap::sim::LoadScenario(path);
  if (!s.ok()) {
    std::fprintf(stderr, "%s\n", s.message().c_str());
    std::abort();
  }
  return *s;
}

void Simulate(benchmark::State& state, Scenario scenario) {
  size_t paths = 0;
  for (auto _ : state) {
    sonomap::sim::SimulatorOptions options;
    options.duration_s = kSeconds;
    auto sim = sonomap::sim::Simulator::Create(scenario, options);
    sonomap::sim::SimBlock block;
    while ((*sim)->Next(block)) benchmark::DoNotOptimize(block.audio.data());
    (void)paths;
  }
  state.counters["x_realtime"] =
      benchmark::Counter(kSeconds * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["channels"] = static_cast<double>(scenario.robot.array.microphones.size());
}

void BM_Corridor3srcFull(benchmark::State& state) { Simulate(state, Corridor()); }

void BM_Corridor3srcNoLasers(benchmark::State& state) {
  Scenario s = Corridor();
  s.robot.lasers.clear();
  Simulate(state, s);
}

void BM_Corridor3srcOrder(benchmark::State& state) {
  Scenario s = Corridor();
  s.robot.lasers.clear();
  s.acoustics.reflection_order = static_cast<int>(state.range(0));
  Simulate(state, s);
}

void BM_Corridor3srcNoFloorCeiling(benchmark::State& state) {
  Scenario s = Corridor();
  s.robot.lasers.clear();
  s.acoustics.floor_ceiling.reset();
  Simulate(state, s);
}

BENCHMARK(BM_Corridor3srcFull)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK(BM_Corridor3srcNoLasers)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_Corridor3srcOrder)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_Corridor3srcNoFloorCeiling)->Unit(benchmark::kMillisecond)->MinTime(2.0);

}  // namespace

BENCHMARK_MAIN();
