// Localisation (the Localisation issue): accuracy on the shipped scenarios
// against ground truth, and the particle filter's speed.
//
// Accuracy: a table per scenario, the agent's frame pipeline on the
// simulator (lasers, odometry with the scenario's noise; audio not rendered,
// it plays no part): RMS and max position and heading error, and the same
// for odometry alone (dead reckoning from the start pose). A second row per
// scenario starts the filter 0.5 m and 10 degrees off and scores the frames
// after the first 5 s (recovery).
//
// Speed (Google Benchmark): one second of data = 40 pairs of sweeps of
// 2 x 1080 rays, 500 particles.
//
//   build/bin/sonomap-bench-localization [--benchmark_filter=...]

#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "robot_agent/frames/frame_builder.h"
#include "robot_agent/sim/simulated_source.h"
#include "robot_agent/sim/simulator.h"

namespace {

using namespace sonomap;

std::string ScenarioPath(const std::string& name) {
  const char* dir = std::getenv("SONOMAP_SOURCE_DIR");
  return std::string(dir ? dir : SONOMAP_SOURCE_DIR_DEFAULT) + "/robot_agent/scenarios/" + name + ".json";
}

frames::LocalisationStats Score(const std::string& name, bool offset_start) {
  sim::SimulatorOptions sim_options;
  sim_options.render_audio = false;
  auto source = sim::OpenSimulation(ScenarioPath(name), sim_options);
  if (!source.ok()) {
    std::fprintf(stderr, "%s\n", source.message().c_str());
    std::exit(1);
  }
  frames::FrameBuilderOptions options;
  if (offset_start) {
    const Pose2 s = (*source)->setup().start_pose;
    options.initial_guess = Pose2{s.x + 0.5 * std::cos(0.7), s.y + 0.5 * std::sin(0.7), s.theta + DegToRad(10)};
    options.score_after_s = 5.0;
  }
  auto builder = frames::FrameBuilder::Create((*source)->setup(), options);
  if (!builder.ok()) {
    std::fprintf(stderr, "%s\n", builder.message().c_str());
    std::exit(1);
  }
  seams::SensorChunk chunk;
  std::vector<sensor::Frame> out;
  while ((*source)->Next(chunk).value()) {  // a simulation cannot end early
    (*builder)->Push(chunk, out);
    out.clear();
  }
  (*builder)->Finish(out);
  return (*builder)->stats();
}

void PrintAccuracyTable() {
  std::printf("%-28s %-14s %7s %9s %9s %9s %9s %11s %11s\n", "scenario", "start", "frames", "rms_m", "max_m",
              "rms_deg", "max_deg", "odom_rms_m", "odom_max_m");
  for (const char* name : {"corridor-3src", "room-1src", "corridor-reflective", "room7x4-mixed"}) {
    for (bool offset : {false, true}) {
      const auto s = Score(name, offset);
      std::printf("%-28s %-14s %7zu %9.3f %9.3f %9.2f %9.2f %11.3f %11.3f\n", name,
                  offset ? "0.5m/10deg off" : "true", s.frames, s.rms_position(), s.max_position,
                  RadToDeg(s.rms_heading()), RadToDeg(s.max_heading), s.rms_odometry(), s.max_odometry);
    }
  }
  std::printf("targets: rms <= 0.05 m and <= 1 deg on corridor-3src and room-1src\n\n");
}

// One second of corridor data, captured once from the simulator.
struct Recorded {
  std::vector<seams::SensorChunk> chunks;
  seams::SensorSetup setup;
};

const Recorded& CorridorSecond() {
  static const Recorded recorded = [] {
    Recorded r;
    sim::SimulatorOptions o;
    o.render_audio = false;
    o.duration_s = 1.0;
    auto source = sim::OpenSimulation(ScenarioPath("corridor-3src"), o);
    r.setup = (*source)->setup();
    seams::SensorChunk chunk;
    while ((*source)->Next(chunk).value()) r.chunks.push_back(chunk);
    return r;
  }();
  return recorded;
}

void BM_ParticleFilterOneSecond(benchmark::State& state) {
  const Recorded& data = CorridorSecond();
  localization::ParticleFilterOptions options;
  options.particles = static_cast<int>(state.range(0));
  auto filter = localization::ParticleFilter::Create(data.setup.map, options);
  filter->Initialise(data.setup.start_pose);
  size_t sweeps = 0;
  for (auto _ : state) {
    Pose2 odom = data.chunks.front().odometry.front().pose;
    for (const auto& chunk : data.chunks) {
      std::vector<localization::LaserSweepView> views;
      for (const auto& s : chunk.sweeps) {
        const auto& l = data.setup.lasers[static_cast<size_t>(s.laser)];
        views.push_back({l.pose, l.RayAngle(0), l.AngleIncrement(), s.ranges.data(),
                         static_cast<int>(s.ranges.size()), l.max_range});
      }
      filter->Predict(odom, chunk.odometry.front().pose);
      odom = chunk.odometry.front().pose;
      if (!views.empty()) {
        filter->Correct(views);
        sweeps += views.size();
      }
      benchmark::DoNotOptimize(filter->Estimate());
    }
  }
  state.counters["sweeps_per_s_of_data"] = static_cast<double>(sweeps) / static_cast<double>(state.iterations());
  state.counters["x_realtime"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ParticleFilterOneSecond)->Arg(500)->Arg(2000)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  PrintAccuracyTable();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
