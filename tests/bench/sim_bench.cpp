// Simulator speed (the Simulator issue): simulating corridor-3src (16
// channels at 48 kHz, three sources, reflection order 2) must run at least 5x
// faster than real time on one core. Each benchmark simulates `kSeconds` of
// the run and reports `x_realtime` = simulated seconds / CPU seconds. The
// variants take one part away at a time to show what dominates, as ratios
// within one run: no lasers, reflection order 0 and 1, no floor/ceiling,
// no late tail (acoustics.late_reverberation: one response per microphone,
// as long as the corridor's reverberation, convolved in 2048-sample blocks);
// and one laser sweep beside a wall of 10 or 20,000 segments.
//
//   build/bin/sonomap-bench-sim [--benchmark_filter=...]

#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <string>

#include "robot_agent/sim/simulator.h"
#include "robot_agent/sim/world.h"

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

void BM_Corridor3srcNoLateTail(benchmark::State& state) {
  Scenario s = Corridor();
  s.robot.lasers.clear();
  s.acoustics.late_reverberation = false;
  Simulate(state, s);
}

// One laser sweep (1080 rays) from the corridor's start, with one more wall
// of N short segments along the corridor: the rays walk the obstacle index,
// so their cost follows what lies along them, not the segment count (before
// the index, each ray tested every obstacle: 20,000 segments ran the
// simulation at 0.2x real time).
void BM_LaserSweepWallSegments(benchmark::State& state) {
  Scenario s = Corridor();
  sonomap::sim::Wall wavy;
  const auto n = static_cast<int>(state.range(0));
  for (int i = 0; i <= n; ++i)
    wavy.points.emplace_back(1.0 + 10.0 * i / n, 2.6 + 0.02 * std::sin(i * 0.01));
  wavy.thickness = 0.05;
  s.walls.push_back(wavy);
  const sonomap::sim::World world(s);
  const Eigen::Vector2d from = s.robot.start.translation();
  for (auto _ : state)
    for (int r = 0; r < 1080; ++r)
      benchmark::DoNotOptimize(world.CastLaser(from, -M_PI + 2 * M_PI * r / 1080, 30, 0.3));
  state.counters["rays_per_s"] = benchmark::Counter(1080.0 * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

BENCHMARK(BM_Corridor3srcFull)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK(BM_Corridor3srcNoLasers)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_Corridor3srcOrder)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_Corridor3srcNoFloorCeiling)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_Corridor3srcNoLateTail)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_LaserSweepWallSegments)->Arg(10)->Arg(20000)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
