// The intensity engine's cost per frame (issue 11: at most 50 µs on one core
// for 360 azimuths and two 1080-ray scans), as Google Benchmark runs. The
// world: a 10 m x 8 m room of 5 cm cells, the robot driving a loop 1.5 m
// inside its walls, two 270° lasers (front and back) that see the walls,
// an SRP scan with a source and a floor, and its DoA peaks as the agent
// gives them (one strong, three weak).

#include <benchmark/benchmark.h>

#include <cmath>

#include "server/mapping/intensity_engine.h"

namespace sonomap::mapping {
namespace {

constexpr double kW = 10.0, kH = 8.0;

double WallRange(const Eigen::Vector2d& from, double angle) {
  const Eigen::Vector2d d(std::cos(angle), std::sin(angle));
  double best = std::numeric_limits<double>::infinity();
  if (d.x() > 1e-9) best = std::min(best, (kW - from.x()) / d.x());
  if (d.x() < -1e-9) best = std::min(best, -from.x() / d.x());
  if (d.y() > 1e-9) best = std::min(best, (kH - from.y()) / d.y());
  if (d.y() < -1e-9) best = std::min(best, -from.y() / d.y());
  return best;
}

std::vector<sensor::Frame> Frames(int count, double peak_spread = 1.0) {
  std::vector<sensor::Frame> frames;
  const Eigen::Vector2d source(5.0, 0.1);
  for (int i = 0; i < count; ++i) {
    sensor::Frame f;
    f.seq = static_cast<uint64_t>(i + 1);
    const double u = static_cast<double>(i) / count;
    f.pose = {1.5 + 7.0 * u, 1.5 + 5.0 * std::sin(u * kPi), kTwoPi * u};
    for (double yaw : {0.0, kPi}) {
      sensor::LaserScan laser;
      laser.mounting = {yaw == 0 ? 0.2 : -0.2, 0.0, yaw};
      laser.angle_min = -0.75 * kPi;
      laser.angle_increment = 1.5 * kPi / 1079;
      const Pose2 world = f.pose * laser.mounting;
      for (int r = 0; r < 1080; ++r)
        laser.ranges.push_back(static_cast<float>(WallRange(world.translation(), world.theta + laser.angle_min + r * laser.angle_increment)));
      f.lasers.push_back(std::move(laser));
    }
    sensor::AudioScan scan;
    scan.calibrated = true;
    const Eigen::Vector2d to = source - f.pose.translation();
    const double bearing = WrapAnglePositive(std::atan2(to.y(), to.x()) - f.pose.theta);
    for (int k = 0; k < 360; ++k) {
      const double d = WrapAngle(kTwoPi * k / 360 - bearing);
      scan.powers.push_back(static_cast<float>(1e-5 * (1 + std::exp(-0.5 * d * d / 0.1))));
    }
    for (int p = 0; p < 4; ++p)
      scan.peaks.push_back({WrapAnglePositive(bearing + p * peak_spread), 2e-5, 0.3});
    f.audio_scans.push_back(std::move(scan));
    frames.push_back(std::move(f));
  }
  return frames;
}

void Run(benchmark::State& state, const char* parameters) {
  SiteContext site;
  site.prior_map = OccupancyGrid(200, 160, 0.05, {0, 0}, Cell::kFree);
  site.parameters = parameters;
  auto engine = std::move(IntensityEngine::Create(site)).value();
  const auto frames = Frames(500);
  size_t i = 0;
  ChangeSet changed;
  for (auto _ : state) {
    changed.Clear();
    benchmark::DoNotOptimize(engine->AddFrame({1, "r1", nullptr}, frames[i++ % frames.size()], changed));
  }
  state.counters["cells"] = static_cast<double>(engine->observed_cells());
  state.counters["changed_per_frame"] = static_cast<double>(changed.size());
}

// The default: the scan's peaks (four here).
void BM_IntensityFramePeaks(benchmark::State& state) { Run(state, "{}"); }
// The paper's rule: every azimuth (the upper bound of the cost).
void BM_IntensityFrameEveryAzimuth(benchmark::State& state) {
  Run(state, R"({"intensity": {"peak_halfwidth_steps": 0}})");
}
BENCHMARK(BM_IntensityFramePeaks)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_IntensityFrameEveryAzimuth)->Unit(benchmark::kMicrosecond);

void BM_IntensitySources(benchmark::State& state) {
  SiteContext site;
  site.prior_map = OccupancyGrid(200, 160, 0.05, {0, 0}, Cell::kFree);
  site.parameters = R"({"intensity": {"peak_halfwidth_steps": 0}})";
  auto engine = std::move(IntensityEngine::Create(site)).value();
  ChangeSet changed;
  for (const auto& f : Frames(300)) (void)engine->AddFrame({1, "r1", nullptr}, f, changed);
  for (auto _ : state) benchmark::DoNotOptimize(engine->Sources());
  state.counters["cells"] = static_cast<double>(engine->observed_cells());
}
BENCHMARK(BM_IntensitySources)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace sonomap::mapping

BENCHMARK_MAIN();
