// The mapping engines' costs, as Google Benchmark runs: the intensity
// engine's per frame (issue 11: at most 50 µs on one core for 360 azimuths
// and two 1080-ray scans); the ray engines' per scan with five DoA peaks
// (issue 12: at most 100 µs), and layer 3 with the re-clustering at the end
// of a 10-minute session (at most 1 s). The
// world: a 10 m x 8 m room of 5 cm cells, the robot driving a loop 1.5 m
// inside its walls, two 270° lasers (front and back) that see the walls,
// an SRP scan with a source and a floor, and its DoA peaks as the agent
// gives them (one strong, three weak). And fusion (issue 21: a site of 50
// sources, four engines' lists, in at most 10 ms).

#include <benchmark/benchmark.h>

#include <malloc.h>

#include <cmath>

#include "mapping/intensity_engine.h"
#include "mapping/raytrace_engine.h"
#include "mapping/source_fusion.h"
#include "mapping/triangulation_engine.h"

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
    scan.band_min_hz = 1000;
    scan.band_max_hz = 5000;
    const Eigen::Vector2d to = source - f.pose.translation();
    const double bearing = WrapAnglePositive(std::atan2(to.y(), to.x()) - f.pose.theta);
    // Four sources' lobes (the first the loudest) over a floor, and the
    // agent's four peaks at them.
    for (int k = 0; k < 360; ++k) {
      double p = 1.0;
      for (int s = 0; s < 4; ++s) {
        const double d = WrapAngle(kTwoPi * k / 360 - bearing - s * peak_spread);
        p += (s == 0 ? 1.0 : 0.5) * std::exp(-0.5 * d * d / 0.1);
      }
      scan.powers.push_back(static_cast<float>(1e-5 * p));
    }
    for (int p = 0; p < 4; ++p)
      scan.peaks.push_back({WrapAnglePositive(bearing + p * peak_spread), 2e-5, 0.3});
    f.audio_scans.push_back(std::move(scan));
    frames.push_back(std::move(f));
  }
  return frames;
}

// The session's Hello as the feed gives it to the engine: a 16-microphone
// 0.31 m circle 0.9 m up, lasers 0.3 m up (corridor-3src's robot), so that
// the heights and the array's response are part of the cost.
std::shared_ptr<const sensor::SessionShape> Shape() {
  auto shape = std::make_shared<sensor::SessionShape>();
  shape->array.sample_rate_hz = 48000;
  for (int i = 0; i < 16; ++i)
    shape->array.microphones.push_back({0.155 * std::cos(kTwoPi * i / 16), 0.155 * std::sin(kTwoPi * i / 16), 0.9});
  for (const char* name : {"front", "back"}) {
    sensor::LaserMounting m;
    m.name = name;
    m.height = 0.3;
    shape->lasers.push_back(m);
  }
  return shape;
}

void Run(benchmark::State& state, const char* parameters) {
  SiteContext site;
  site.prior_map = OccupancyGrid(200, 160, 0.05, {0, 0}, Cell::kFree);
  site.parameters = parameters;
  auto engine = std::move(IntensityEngine::Create(site)).value();
  auto frames = Frames(500);
  for (size_t k = 0; k < frames.size(); ++k) {
    frames[k].lasers[0].name = "front";
    frames[k].lasers[1].name = "back";
  }
  const FrameOrigin origin{1, "r1", Shape()};
  ChangeSet warm;
  (void)engine->AddFrame(origin, frames[0], warm);  // the array's response table, once per session
  size_t i = 0;
  ChangeSet changed;
  double updated = 0;
  for (auto _ : state) {
    changed.Clear();
    benchmark::DoNotOptimize(engine->AddFrame(origin, frames[i++ % frames.size()], changed));
    updated += static_cast<double>(changed.size());
  }
  state.counters["cells"] = static_cast<double>(engine->observed_cells());
  state.counters["changed_per_frame"] = updated / static_cast<double>(std::max<size_t>(i, 1));
}

// The default: the scan's peaks (four here).
void BM_IntensityFramePeaks(benchmark::State& state) { Run(state, "{}"); }
// The paper's rule: every azimuth (the upper bound of the cost).
void BM_IntensityFrameEveryAzimuth(benchmark::State& state) {
  Run(state, R"({"intensity": {"peak_halfwidth_steps": 0}})");
}
// What the same frames let the robot observe, with each place's least
// audible level (the feed calls it beside AddFrame for every frame).
void BM_IntensitySeenCells(benchmark::State& state) {
  SiteContext site;
  site.prior_map = OccupancyGrid(200, 160, 0.05, {0, 0}, Cell::kFree);
  auto engine = std::move(IntensityEngine::Create(site)).value();
  const auto frames = Frames(500);
  const FrameOrigin origin{1, "r1", Shape()};
  size_t i = 0;
  double places = 0;
  for (auto _ : state) {
    SeenLevels seen;
    engine->SeenCells(origin, frames[i++ % frames.size()], seen);
    places += static_cast<double>(seen.levels().size());
  }
  state.counters["places_per_frame"] = places / static_cast<double>(std::max<size_t>(i, 1));
}
BENCHMARK(BM_IntensityFramePeaks)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_IntensityFrameEveryAzimuth)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_IntensitySeenCells)->Unit(benchmark::kMicrosecond);

// Sources over a map of every wall cell (every azimuth mapped), and the
// heap the map takes per observed cell (glibc's count of bytes in use; run
// it alone, --benchmark_filter=Sources, so that no other benchmark's freed
// chunks sit in the count).
void BM_IntensitySources(benchmark::State& state) {
  SiteContext site;
  site.prior_map = OccupancyGrid(200, 160, 0.05, {0, 0}, Cell::kFree);
  site.parameters = R"({"intensity": {"peak_halfwidth_steps": 0}})";
  const size_t heap_before = mallinfo2().uordblks;
  auto engine = std::move(IntensityEngine::Create(site)).value();
  ChangeSet changed;
  for (const auto& f : Frames(300)) (void)engine->AddFrame({1, "r1", nullptr}, f, changed);
  changed = ChangeSet();
  const size_t heap_after = mallinfo2().uordblks;
  for (auto _ : state) benchmark::DoNotOptimize(engine->Sources());
  state.counters["cells"] = static_cast<double>(engine->observed_cells());
  state.counters["heap_bytes_per_cell"] =
      static_cast<double>(heap_after - heap_before) / static_cast<double>(engine->observed_cells());
}
BENCHMARK(BM_IntensitySources)->Unit(benchmark::kMillisecond);

// A 10 m x 8 m room whose walls the prior map holds, five sources on them,
// and MUSIC scans (72 azimuths, paper 2's 5°) with a lobe towards each.
OccupancyGrid WalledRoom() {
  OccupancyGrid grid(202, 162, 0.05, {-0.05, -0.05}, Cell::kFree);
  for (int x = 0; x < 202; ++x) grid.set({x, 0}, Cell::kOccupied), grid.set({x, 161}, Cell::kOccupied);
  for (int y = 0; y < 162; ++y) grid.set({0, y}, Cell::kOccupied), grid.set({201, y}, Cell::kOccupied);
  return grid;
}

std::vector<sensor::Frame> MusicFrames(int count) {
  const std::vector<Eigen::Vector2d> sources = {{5.0, 0.02}, {9.98, 4.0}, {2.0, 7.98}, {0.02, 2.0}, {7.5, 7.98}};
  std::vector<sensor::Frame> frames;
  for (int i = 0; i < count; ++i) {
    sensor::Frame f;
    f.seq = static_cast<uint64_t>(i + 1);
    const double u = static_cast<double>(i % 600) / 600;  // a loop a minute
    f.pose = {5.0 + 3.5 * std::cos(kTwoPi * u), 4.0 + 2.5 * std::sin(kTwoPi * u), kTwoPi * u + kPi / 2};
    sensor::AudioScan scan;
    scan.method = sensor::DoaMethod::kMusic;
    scan.powers.assign(72, 1.0f);
    for (size_t s = 0; s < sources.size(); ++s) {
      const Eigen::Vector2d to = sources[s] - f.pose.translation();
      const double bearing = std::atan2(to.y(), to.x()) - f.pose.theta;
      for (int k = 0; k < 72; ++k) {
        const double d = WrapAngle(kTwoPi * k / 72 - bearing) / DegToRad(8);
        scan.powers[static_cast<size_t>(k)] += static_cast<float>((10 + 3 * s) * std::exp(-0.5 * d * d));
      }
    }
    f.audio_scans.push_back(std::move(scan));
    frames.push_back(std::move(f));
  }
  return frames;
}

template <typename Make>
void RunRays(benchmark::State& state, Make make) {
  SiteContext site;
  site.prior_map = WalledRoom();
  auto engine = make(site);
  auto frames = MusicFrames(600);
  ChangeSet changed;
  size_t i = 0, rays = 0;
  for (auto _ : state) {
    changed.Clear();
    sensor::Frame& f = frames[i % frames.size()];
    f.seq = ++i;  // a session's frames come in order: the loop goes round, the seq on
    benchmark::DoNotOptimize(engine->AddFrame({1, "r1", nullptr}, f, changed));
  }
  rays = engine->Rays(std::nullopt).size();
  state.counters["rays_per_scan"] = static_cast<double>(rays) / static_cast<double>(std::max<size_t>(i, 1));
}

void BM_RaytraceScan(benchmark::State& state) {
  RunRays(state, [](const SiteContext& s) { return std::move(RaytraceEngine::Create(s, RaytraceEngine::Kind::kThreeLayer)).value(); });
}
void BM_RaytracePlainScan(benchmark::State& state) {
  RunRays(state, [](const SiteContext& s) { return std::move(RaytraceEngine::Create(s, RaytraceEngine::Kind::kPlain)).value(); });
}
void BM_TriangulationScan(benchmark::State& state) {
  RunRays(state, [](const SiteContext& s) { return std::move(TriangulationEngine::Create(s)).value(); });
}

BENCHMARK(BM_RaytraceScan)->Unit(benchmark::kMicrosecond);

BENCHMARK(BM_RaytracePlainScan)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_TriangulationScan)->Unit(benchmark::kMicrosecond);

// The end of a 10-minute session (6000 scans of five peaks): layer 3 over
// its rays, then the sources clustered from the map.
void BM_RaytraceEndOfTenMinutes(benchmark::State& state) {
  SiteContext site;
  site.prior_map = WalledRoom();
  const auto frames = MusicFrames(6000);
  for (auto _ : state) {
    state.PauseTiming();
    auto engine = std::move(RaytraceEngine::Create(site, RaytraceEngine::Kind::kThreeLayer)).value();
    ChangeSet changed;
    for (const auto& f : frames) (void)engine->AddFrame({1, "r1", nullptr}, f, changed);
    state.ResumeTiming();
    benchmark::DoNotOptimize(engine->EndSession(1, changed));
    benchmark::DoNotOptimize(engine->MapSources());
    state.counters["rays"] = static_cast<double>(engine->rays().size());
  }
}
BENCHMARK(BM_RaytraceEndOfTenMinutes)->Unit(benchmark::kMillisecond)->Iterations(2);

// A frame of the three-layer engine after a history of N ended 10-minute
// sessions (some 30,000 rays each). The engine keeps every ray (issue 26:
// the retention bounds the frames, not the ray log); its layer 2 (every 50
// frames) tests at most max_rays_considered of them and walks them all only
// when the off-wall sources change, so a frame's cost should not grow with
// the history the way the log does. Compare the rows of one run.
void BM_RaytraceFrameAfterSessions(benchmark::State& state) {
  SiteContext site;
  site.prior_map = WalledRoom();
  const auto frames = MusicFrames(6000);
  auto engine = std::move(RaytraceEngine::Create(site, RaytraceEngine::Kind::kThreeLayer)).value();
  ChangeSet changed;
  const int64_t history = state.range(0);
  for (int64_t s = 1; s <= history; ++s) {
    for (const auto& f : frames) (void)engine->AddFrame({s, "r1", nullptr}, f, changed);
    (void)engine->EndSession(s, changed);
    changed.Clear();
  }
  const size_t rays_before = engine->rays().size();
  size_t i = 0;
  for (auto _ : state) {
    changed.Clear();
    sensor::Frame f = frames[i % frames.size()];
    f.seq = ++i;
    benchmark::DoNotOptimize(engine->AddFrame({history + 1, "r1", nullptr}, f, changed));
  }
  state.counters["rays_before"] = static_cast<double>(rays_before);
}
BENCHMARK(BM_RaytraceFrameAfterSessions)->Arg(0)->Arg(2)->Arg(8)->Arg(32)->Unit(benchmark::kMicrosecond)->Iterations(1000);

}  // namespace
}  // namespace sonomap::mapping

// The array response's table (array_response.h), built once per session and
// laser height: its cost grows with the microphones only (a Hello may declare
// 256; issue 24 found such a session stalling every site's mapping).
void BM_ArrayResponseTable(benchmark::State& state) {
  using namespace sonomap;
  using mapping::ArrayResponse;
  sensor::ArrayGeometry array;
  array.sample_rate_hz = 48000;
  const int mics = static_cast<int>(state.range(0));
  for (int i = 0; i < mics; ++i)
    array.microphones.emplace_back(0.155 * std::cos(kTwoPi * i / mics), 0.155 * std::sin(kTwoPi * i / mics), 0.9);
  for (auto _ : state) {
    ArrayResponse table(array, 1000, 5000, 343, 0.6, 20);
    benchmark::DoNotOptimize(table.Response(0.3, 1.0));
  }
}
BENCHMARK(BM_ArrayResponseTable)->Arg(4)->Arg(16)->Arg(64)->Arg(256)->Unit(benchmark::kMillisecond);

namespace sonomap::mapping {
namespace {

// Fusion of a 50-source site: four engines, each finding 40 of the 50
// (scattered by 0.1-0.3 m), with 10 false sources each, on a 30 m x 20 m
// plant's map (walls around, 50 machine bodies).
void BM_FuseFiftySources(benchmark::State& state) {
  OccupancyGrid map(600, 400, 0.05, {0, 0}, Cell::kFree);
  for (int x = 0; x < 600; ++x) map.set({x, 0}, Cell::kOccupied), map.set({x, 399}, Cell::kOccupied);
  for (int y = 0; y < 400; ++y) map.set({0, y}, Cell::kOccupied), map.set({599, y}, Cell::kOccupied);
  std::vector<Eigen::Vector2d> truth;
  for (int k = 0; k < 50; ++k) {
    const Eigen::Vector2d at(2.5 + 2.8 * (k % 10), 2.5 + 3.6 * (k / 10));
    truth.push_back(at);
    const CellIndex c = map.WorldToCell(at);
    for (int dy = -6; dy <= 6; ++dy)
      for (int dx = -6; dx <= 6; ++dx) map.set({c.x + dx, c.y + dy}, Cell::kOccupied);
  }
  std::vector<EngineSources> lists;
  int draw = 1;
  const auto jitter = [&] { return 0.1 + 0.2 * ((draw = draw * 1103515245 + 12345) >> 8 & 1023) / 1023.0; };
  for (const char* engine : {"intensity", "raytrace", "raytrace_plain", "triangulation"}) {
    EngineSources e{engine, {}};
    for (int k = 0; k < 50; ++k) {
      if ((k + e.engine.size()) % 5 == 0) continue;  // each engine misses 10
      MapSource s;
      s.x = truth[k].x() + jitter(), s.y = truth[k].y() - jitter(), s.confidence = jitter(), s.level_db = 60;
      e.sources.push_back(s);
    }
    for (int k = 0; k < 10; ++k) {
      MapSource s;
      s.x = 1 + 2.7 * k, s.y = 18.5, s.confidence = 0.1;
      e.sources.push_back(s);
    }
    lists.push_back(std::move(e));
  }
  size_t fused = 0;
  for (auto _ : state) {
    auto out = FuseSources(lists, map);
    fused = out.size();
    benchmark::DoNotOptimize(out);
  }
  state.counters["fused"] = static_cast<double>(fused);
}
BENCHMARK(BM_FuseFiftySources)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace sonomap::mapping

BENCHMARK_MAIN();
