// The ray engines (paper 2) on synthetic worlds whose answer is known: a
// room of walls on a 5 cm grid, a robot at chosen poses, and MUSIC-like
// scans with a Gaussian peak towards each sound the robot hears.

#include <gtest/gtest.h>

#include <cmath>

#include "common/pose2.h"
#include "mapping/raytrace_engine.h"
#include "mapping/source_clustering.h"
#include "mapping/triangulation_engine.h"

namespace sonomap::mapping {
namespace {

constexpr double kRes = 0.05;

// A closed room [0, w] × [0, h], walls one cell thick, plus extra segments.
OccupancyGrid Room(double w, double h, const std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>>& extra = {}) {
  const int cw = static_cast<int>(std::lround(w / kRes)) + 2, ch = static_cast<int>(std::lround(h / kRes)) + 2;
  OccupancyGrid grid(cw, ch, kRes, {-kRes, -kRes}, Cell::kFree);
  for (int x = 0; x < cw; ++x) grid.set({x, 0}, Cell::kOccupied), grid.set({x, ch - 1}, Cell::kOccupied);
  for (int y = 0; y < ch; ++y) grid.set({0, y}, Cell::kOccupied), grid.set({cw - 1, y}, Cell::kOccupied);
  for (const auto& [a, b] : extra) {
    const int steps = static_cast<int>(std::ceil((b - a).norm() / (kRes / 2)));
    for (int i = 0; i <= steps; ++i) {
      const CellIndex c = grid.WorldToCell(a + (b - a) * (static_cast<double>(i) / steps));
      if (grid.Contains(c)) grid.set(c, Cell::kOccupied);
    }
  }
  return grid;
}

// A frame at `pose` whose MUSIC scan (72 azimuths, 5° as in paper 2) has a
// peak towards each of `heard` (world points), with the given heights in dB
// over the floor.
sensor::Frame FrameAt(uint64_t seq, const Pose2& pose, const std::vector<std::pair<Eigen::Vector2d, double>>& heard) {
  sensor::Frame f;
  f.seq = seq;
  f.pose = pose;
  sensor::AudioScan scan;
  scan.method = sensor::DoaMethod::kMusic;
  const int n = 72;
  scan.powers.assign(n, 1.0f);
  for (const auto& [at, height_db] : heard) {
    const Eigen::Vector2d d = at - pose.translation();
    const double bearing = std::atan2(d.y(), d.x()) - pose.theta;
    for (int k = 0; k < n; ++k) {
      const double off = WrapAngle(kTwoPi * k / n - bearing) / DegToRad(8);
      scan.powers[static_cast<size_t>(k)] += static_cast<float>((std::pow(10.0, height_db / 10) - 1) * std::exp(-0.5 * off * off));
    }
  }
  f.audio_scans.push_back(scan);
  return f;
}

SiteContext Site(OccupancyGrid grid, const std::string& parameters = "{}") {
  SiteContext site;
  site.site = "room";
  site.prior_map = std::move(grid);
  site.parameters = parameters;
  return site;
}

std::unique_ptr<RaytraceEngine> Engine(const SiteContext& site, RaytraceEngine::Kind kind = RaytraceEngine::Kind::kThreeLayer) {
  auto made = RaytraceEngine::Create(site, kind);
  EXPECT_TRUE(made.ok()) << made.message();
  return std::move(made).value();
}

// Poses along a line from a to b facing +x.
std::vector<Pose2> Line(Eigen::Vector2d a, Eigen::Vector2d b, int n) {
  std::vector<Pose2> out;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d p = a + (b - a) * (static_cast<double>(i) / (n - 1));
    out.push_back({p.x(), p.y(), 0.0});
  }
  return out;
}

double Nearest(const std::vector<MapSource>& sources, const Eigen::Vector2d& at) {
  double best = 1e9;
  for (const auto& s : sources) best = std::min(best, (Eigen::Vector2d(s.x, s.y) - at).norm());
  return best;
}

TEST(RaytraceEngineTest, FindsAnOnWallSourceAndKeepsEachRaysReason) {
  const Eigen::Vector2d source(2.0, 3.0 - 0.03);  // on the top wall of a 4 × 3 m room
  auto engine = Engine(Site(Room(4, 3)));
  ChangeSet changed;
  uint64_t seq = 0;
  for (const Pose2& p : Line({0.8, 1.8}, {3.2, 1.8}, 60))
    ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, FrameAt(++seq, p, {{source, 12}}), changed).ok());
  ASSERT_TRUE(engine->EndSession(1, changed).ok());
  const auto sources = engine->MapSources();
  ASSERT_FALSE(sources.empty());
  EXPECT_LT(Nearest({sources.front()}, source), 0.1) << sources.front().x << ", " << sources.front().y;
  EXPECT_TRUE(*sources.front().on_wall);
  EXPECT_GT(*sources.front().probability, 0.5);
  EXPECT_GT(*sources.front().cluster_size, 0u);
  // Every ray is kept, with its frame and reason.
  const auto rays = engine->Rays(1);
  ASSERT_EQ(rays.size(), 60u);
  EXPECT_EQ(rays.front().seq, 1u);
  EXPECT_EQ(engine->RejectionCounts()[0] + engine->RejectionCounts()[1] + engine->RejectionCounts()[2] +
                engine->RejectionCounts()[3] + engine->RejectionCounts()[4] + engine->RejectionCounts()[5],
            60u);
  // The probability layer on the prior map's cells, the top cell at 0.99.
  auto layer = engine->Layer("probability");
  ASSERT_TRUE(layer.ok());
  float top = 0;
  for (float v : layer->values)
    if (std::isfinite(v)) top = std::max(top, v);
  EXPECT_NEAR(top, 0.99, 1e-6);
  EXPECT_FALSE(engine->Layer("max").ok());
}

TEST(RaytraceEngineTest, LayerOneRejectsAnEmptyConeAGrazingConeAndAReflection) {
  // Case 1: the robot faces an open 8 m of room with r_max = 3 m.
  {
    auto engine = Engine(Site(Room(8, 3)));
    ChangeSet changed;
    ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, FrameAt(1, {1.0, 1.5, 0.0}, {{{7.9, 1.5}, 12}}), changed).ok());
    ASSERT_EQ(engine->rays().size(), 1u);
    EXPECT_EQ(engine->rays()[0].rejection, RayRejection::kWallOcclusion);
  }
  // Case 2: 0.3 m from the bottom wall, a ray down along it to a point 1 m
  // ahead: its cone lies along 2 m of wall.
  {
    auto engine = Engine(Site(Room(4, 3)));
    ChangeSet changed;
    ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, FrameAt(1, {0.5, 0.3, 0.0}, {{{1.5, 0.0}, 12}}), changed).ok());
    ASSERT_EQ(engine->rays().size(), 1u);
    EXPECT_EQ(engine->rays()[0].rejection, RayRejection::kNearWall);
  }
  // Case 3: in a 1.6 m corridor, a source on the top wall and, 6 dB down,
  // its image in the bottom wall: the ray to the image hits the bottom wall
  // where the mirror of the top wall's source is, which the robot hears
  // directly. The direct ray stays.
  {
    auto engine = Engine(Site(Room(6, 1.6)));
    ChangeSet changed;
    const Eigen::Vector2d source(3.0, 1.57), robot(2.6, 0.8);
    const Eigen::Vector2d image(3.0, -1.57);  // the mirror in y = 0
    ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, FrameAt(1, {robot.x(), robot.y(), 0.0}, {{source, 12}, {image, 6}}), changed).ok());
    ASSERT_EQ(engine->rays().size(), 2u);
    EXPECT_EQ(engine->rays()[0].rejection, RayRejection::kAccepted);  // the strongest first
    EXPECT_EQ(engine->rays()[1].rejection, RayRejection::kReflection);
  }
}

// The paper's ε2 taken alone rejects a wall across the ray from beyond
// 1.5 m (the cone's own footprint spreads more); CASE 2 measures the spread
// beyond that footprint. A machine's body with the wall close behind it is
// one obstruction for CASE 1, not an occlusion.
TEST(RaytraceEngineTest, LayerOneAcceptsAWallAcrossTheRayFromAfarAndAMachineAgainstAWall) {
  {
    auto engine = Engine(Site(Room(3.2, 3)));
    ChangeSet changed;
    // 2.65 m to the right wall, seen face on: a footprint of 0.94 m.
    ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, FrameAt(1, {0.5, 1.5, 0.0}, {{{3.17, 1.5}, 12}}), changed).ok());
    ASSERT_EQ(engine->rays().size(), 1u);
    EXPECT_EQ(engine->rays()[0].rejection, RayRejection::kAccepted) << RejectionName(engine->rays()[0].rejection);
  }
  {
    // A 0.2 m × 0.4 m machine 0.2 m in front of the right wall, 2.1 m ahead:
    // the cone takes the machine's face and the wall on both sides of it.
    const std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> box = {
        {{3.6, 1.3}, {3.8, 1.3}}, {{3.8, 1.3}, {3.8, 1.7}}, {{3.8, 1.7}, {3.6, 1.7}}, {{3.6, 1.7}, {3.6, 1.3}}};
    auto engine = Engine(Site(Room(4, 3, box)));
    ChangeSet changed;
    ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, FrameAt(1, {1.5, 1.5, 0.0}, {{{3.6, 1.5}, 12}}), changed).ok());
    ASSERT_EQ(engine->rays().size(), 1u);
    EXPECT_EQ(engine->rays()[0].rejection, RayRejection::kAccepted) << RejectionName(engine->rays()[0].rejection);
  }
}

// Layer 2's clusters need rays within 5° of one point; with a DoA error of
// ±7° (a small array) none forms, and the wall source's cluster is confirmed
// by its own rays, which come from directions well apart and meet on it.
// From one place alone they do not triangulate: no source.
TEST(RaytraceEngineTest, AWallSourceItsOwnRaysTriangulateIsConfirmedAndOneViewpointIsNot) {
  const Eigen::Vector2d source(2.0, 3.0 - 0.03);
  const auto aimed = [&](const Pose2& p, int i) {  // the bearing off by ±7°, alternately
    const double off = DegToRad(i % 2 ? 7.0 : -7.0);
    const Eigen::Vector2d d = source - p.translation();
    return Eigen::Vector2d(p.x + std::cos(off) * d.x() - std::sin(off) * d.y(), p.y + std::sin(off) * d.x() + std::cos(off) * d.y());
  };
  {
    auto engine = Engine(Site(Room(4, 3)));
    ChangeSet changed;
    int i = 0;
    for (const Pose2& p : Line({0.8, 1.8}, {3.2, 1.8}, 60))
      ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, FrameAt(static_cast<uint64_t>(++i), p, {{aimed(p, i), 12}}), changed).ok());
    ASSERT_TRUE(engine->EndSession(1, changed).ok());
    const auto sources = engine->MapSources();
    ASSERT_FALSE(sources.empty());
    EXPECT_LT(Nearest(sources, source), 0.25);
    EXPECT_TRUE(*sources.front().on_wall);
  }
  {
    auto engine = Engine(Site(Room(4, 3)));
    ChangeSet changed;
    for (int i = 1; i <= 60; ++i) {
      const Pose2 p{2.0, 1.5, 0.0};
      ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, FrameAt(static_cast<uint64_t>(i), p, {{aimed(p, i), 12}}), changed).ok());
    }
    ASSERT_TRUE(engine->EndSession(1, changed).ok());
    EXPECT_TRUE(engine->MapSources().empty()) << engine->MapSources().front().x << ", " << engine->MapSources().front().y;
  }
}

TEST(RaytraceEngineTest, LayerTwoFindsAnOffWallSourceAndRejectsItsRays) {
  // A source on a stand the laser does not see, in the middle of a 3 × 1.6 m
  // room; the robot circles it at 0.5 m, so the walls behind it are near
  // enough for layer 1 to take many of the rays.
  const Eigen::Vector2d source(1.5, 0.8);
  auto engine = Engine(Site(Room(3, 1.6)));
  auto plain = Engine(Site(Room(3, 1.6)), RaytraceEngine::Kind::kPlain);
  ChangeSet changed;
  for (int i = 0; i < 120; ++i) {
    const double a = kTwoPi * i / 120;
    const Pose2 pose{source.x() + 0.5 * std::cos(a), source.y() + 0.5 * std::sin(a), a};
    const auto frame = FrameAt(static_cast<uint64_t>(i + 1), pose, {{source, 12}});
    ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, frame, changed).ok());
    ASSERT_TRUE(plain->AddFrame({1, "r1", nullptr}, frame, changed).ok());
  }
  ASSERT_TRUE(engine->EndSession(1, changed).ok());
  const auto sources = engine->MapSources();
  ASSERT_FALSE(sources.empty());
  const auto off = std::find_if(sources.begin(), sources.end(), [](const MapSource& s) { return !*s.on_wall; });
  ASSERT_NE(off, sources.end());
  EXPECT_LT((Eigen::Vector2d(off->x, off->y) - source).norm(), 0.05);
  EXPECT_GT(engine->RejectionCounts()[static_cast<size_t>(RayRejection::kOffWallSource)], 0u);
  // Plain ray tracing puts it on the walls behind.
  EXPECT_GT(Nearest(plain->MapSources(), source), 0.5);
}

// What a session heard is its own: a free-standing source heard in
// session 1 and gone in session 2 (the robot circles the same place, its
// scans carry only the wall source) is not in session 2's list of the
// three-layer engine or of triangulation, though the site's map keeps it.
TEST(RaytraceEngineTest, ASessionsSourcesAreWhatItHeardNotTheSitesOthers) {
  const Eigen::Vector2d stand(1.5, 0.8), wall(1.5, 1.6 - 0.03);
  auto engine = Engine(Site(Room(3, 1.6)));
  auto made = TriangulationEngine::Create(Site(Room(3, 1.6)));
  ASSERT_TRUE(made.ok()) << made.message();
  auto triangulation = std::move(made).value();
  ChangeSet changed;
  for (int64_t session : {1, 2}) {
    for (int i = 0; i < 120; ++i) {
      const double a = kTwoPi * i / 120;
      const Pose2 pose{stand.x() + 0.7 * std::cos(a), stand.y() + 0.6 * std::sin(a), a};
      std::vector<std::pair<Eigen::Vector2d, double>> heard = {{wall, 9}};
      if (session == 1) heard.push_back({stand, 12});
      const auto frame = FrameAt(static_cast<uint64_t>(i + 1), pose, heard);
      ASSERT_TRUE(engine->AddFrame({session, "r1", nullptr}, frame, changed).ok());
      ASSERT_TRUE(triangulation->AddFrame({session, "r1", nullptr}, frame, changed).ok());
    }
    ASSERT_TRUE(engine->EndSession(session, changed).ok());
    ASSERT_TRUE(triangulation->EndSession(session, changed).ok());
  }
  EXPECT_LT(Nearest(engine->SessionSources(1), stand), 0.1);
  EXPECT_LT(Nearest(triangulation->SessionSources(1), stand), 0.1);
  EXPECT_GT(Nearest(engine->SessionSources(2), stand), 0.5);
  EXPECT_GT(Nearest(triangulation->SessionSources(2), stand), 0.5);
  EXPECT_LT(Nearest(triangulation->MapSources(), stand), 0.1);  // the site's map keeps it
}

TEST(RaytraceEngineTest, LayerThreeRejectsRaysStoppedByALowWallInFrontOfASource) {
  // A source on the right wall; a low wall (the laser sees it, sound passes
  // over it) stands between the source and the lower half of the room.
  const Eigen::Vector2d source(4.0 - 0.03, 1.5);
  const OccupancyGrid grid = Room(4, 3, {{{3.0, 0.2}, {3.0, 1.2}}});
  auto engine = Engine(Site(grid));
  ChangeSet changed;
  uint64_t seq = 0;
  // Heard from in front of it (clear, 0.6 m away, over a metre of y), then
  // from behind the low wall.
  for (const Pose2& p : Line({3.4, 1.0}, {3.4, 2.2}, 40))
    ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, FrameAt(++seq, p, {{source, 12}}), changed).ok());
  for (const Pose2& p : Line({1.6, 0.7}, {2.6, 0.7}, 40))
    ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, FrameAt(++seq, p, {{source, 12}}), changed).ok());
  const auto before = engine->RejectionCounts()[static_cast<size_t>(RayRejection::kOccludedSource)];
  ASSERT_TRUE(engine->EndSession(1, changed).ok());
  EXPECT_EQ(before, 0u);
  EXPECT_GT(engine->RejectionCounts()[static_cast<size_t>(RayRejection::kOccludedSource)], 0u);
  // What is left names the source, not the low wall.
  const auto sources = engine->MapSources();
  ASSERT_FALSE(sources.empty());
  EXPECT_LT(Nearest({sources.front()}, source), 0.15) << sources.front().x << ", " << sources.front().y;
  EXPECT_GT(Nearest(sources, {3.0, 0.9}), 0.3);
}

// Frames of a robot circling a room with two on-wall sources.
std::vector<sensor::Frame> Tour(int n) {
  std::vector<sensor::Frame> frames;
  const Eigen::Vector2d a(5.97, 2.0), b(2.0, 3.97);
  for (int i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) / n;
    const Pose2 pose{3.0 + 1.6 * std::cos(kTwoPi * t), 2.0 + 1.2 * std::sin(kTwoPi * t), kTwoPi * t};
    frames.push_back(FrameAt(static_cast<uint64_t>(i + 1), pose, {{a, 12}, {b, 9}}));
  }
  return frames;
}

TEST(RaytraceEngineTest, ReplayIsBitForBitAndARestartMidSessionChangesNothing) {
  const SiteContext site = Site(Room(6, 4));
  const auto frames = Tour(200);
  for (const auto kind : {RaytraceEngine::Kind::kThreeLayer, RaytraceEngine::Kind::kPlain}) {
    auto calm = Engine(site, kind);
    ChangeSet all;
    for (const auto& f : frames) ASSERT_TRUE(calm->AddFrame({1, "r1", nullptr}, f, all).ok());
    ASSERT_TRUE(calm->EndSession(1, all).ok());
    // Stopped after 120 frames, restored from its stored cells and state,
    // and fed the rest.
    auto first = Engine(site, kind);
    ChangeSet touched;
    for (size_t i = 0; i < 120; ++i) ASSERT_TRUE(first->AddFrame({1, "r1", nullptr}, frames[i], touched).ok());
    auto restored = Engine(site, kind);
    for (const CellKey& key : touched.keys()) {
      const std::string bytes = first->CellBytes(key);
      if (!bytes.empty()) {
        ASSERT_TRUE(restored->LoadCell(key, bytes).ok());
      }
    }
    ASSERT_TRUE(restored->LoadState(first->StateBytes()).ok());
    for (size_t i = 120; i < frames.size(); ++i) ASSERT_TRUE(restored->AddFrame({1, "r1", nullptr}, frames[i], touched).ok());
    ASSERT_TRUE(restored->EndSession(1, touched).ok());
    all.Merge(touched);
    for (const CellKey& key : all.keys()) EXPECT_EQ(calm->CellBytes(key), restored->CellBytes(key));
    EXPECT_EQ(calm->StateBytes(), restored->StateBytes());
    const auto a = calm->MapSources(), b = restored->MapSources();
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].x, b[i].x);
  }
  // Triangulation keeps its rays only; its points and sources come back.
  {
    auto make = [&] { return std::move(TriangulationEngine::Create(site)).value(); };
    auto calm = make(), first = make(), restored = make();
    ChangeSet all, touched;
    for (const auto& f : frames) ASSERT_TRUE(calm->AddFrame({1, "r1", nullptr}, f, all).ok());
    ASSERT_TRUE(calm->EndSession(1, all).ok());
    for (size_t i = 0; i < 120; ++i) ASSERT_TRUE(first->AddFrame({1, "r1", nullptr}, frames[i], touched).ok());
    for (const CellKey& key : touched.keys()) {
      EXPECT_TRUE(IsRecord(key));
      ASSERT_TRUE(restored->LoadCell(key, first->CellBytes(key)).ok());
    }
    ASSERT_TRUE(restored->LoadState(first->StateBytes()).ok());
    for (size_t i = 120; i < frames.size(); ++i) ASSERT_TRUE(restored->AddFrame({1, "r1", nullptr}, frames[i], touched).ok());
    ASSERT_TRUE(restored->EndSession(1, touched).ok());
    EXPECT_EQ(calm->StateBytes(), restored->StateBytes());
    EXPECT_EQ(calm->points(), restored->points());
    EXPECT_FALSE(restored->LoadCell({1, 1}, "x").ok());
  }
  auto engine = Engine(site);
  EXPECT_FALSE(engine->LoadCell(RecordKey(0), "short").ok());
  EXPECT_FALSE(engine->LoadCell({3, 3}, std::string(5, '\1')).ok());
  EXPECT_FALSE(engine->LoadState(std::string(40, '\0')).ok());
  EXPECT_FALSE(engine->LoadState("short").ok());
}

// A peak 1.5 dB over the median, under T_l (3 dB): a ray when the scan's
// floor is flat (a scatter of 0.1 dB: 3σ is 0.45 dB), none when the floor
// scatters by 1 dB (3σ is over T_l), none with floor_sigmas 0 (the paper's
// fixed thresholds alone).
TEST(RaytraceEngineTest, APeakCountsAgainstItsScansOwnFloor) {
  const OccupancyGrid grid = Room(4, 3);
  RayTracer tracer(&grid);
  const auto scan_with = [](double scatter_db) {
    sensor::Frame f = FrameAt(1, {2.0, 1.5, 0.0}, {});
    auto& powers = f.audio_scans[0].powers;
    for (size_t k = 0; k < powers.size(); ++k)  // a deterministic ripple of ±scatter_db
      powers[k] = static_cast<float>(std::pow(10.0, scatter_db * std::sin(2.7 * static_cast<double>(k)) / 10));
    for (int d = -2; d <= 2; ++d)  // a peak at 90°, 1.5 dB at its top
      powers[static_cast<size_t>(18 + d)] = static_cast<float>(std::pow(10.0, (1.5 - 0.3 * d * d) / 10));
    return f;
  };
  RayPicking picking;
  std::vector<AudioRay> rays;
  tracer.PickRays(scan_with(0.1), 1, picking, 3.0, rays, nullptr);
  ASSERT_EQ(rays.size(), 1u);
  EXPECT_NEAR(rays[0].azimuth, kPi / 2, 1e-3);
  EXPECT_NEAR(rays[0].strength_db, 1.5, 0.15);
  tracer.PickRays(scan_with(1.0), 1, picking, 3.0, rays, nullptr);
  EXPECT_TRUE(rays.empty());
  picking.floor_sigmas = 0;
  tracer.PickRays(scan_with(0.1), 1, picking, 3.0, rays, nullptr);
  EXPECT_TRUE(rays.empty());
  picking.floor_sigmas = -1;
  EXPECT_EQ(picking.Validate("raytrace").message(), "raytrace.floor_sigmas: expected a number in [0, 100], got -1");
}

TEST(RaytraceEngineTest, ParametersComeFromTheSiteAndNameWhatIsWrong) {
  auto engine = Engine(Site(Room(4, 3), R"({"raytrace": {"r_max_m": 2.5, "threshold_low_db": 2}})"));
  EXPECT_EQ(engine->parameters().r_max_m, 2.5);
  EXPECT_EQ(engine->parameters().picking.threshold_low_db, 2);
  EXPECT_EQ(engine->parameters().epsilon1, 0.7);  // Table I
  EXPECT_EQ(RaytraceEngine::Create(Site(Room(4, 3), R"({"raytrace": {"r_max_m": -1}})"), RaytraceEngine::Kind::kThreeLayer)
                .message(),
            "raytrace.r_max_m: expected a distance in (0, 100] m, got -1");
  // The plain engine has no layers.
  const std::string refused =
      RaytraceEngine::Create(Site(Room(4, 3), R"({"raytrace_plain": {"epsilon1": 0.5}})"), RaytraceEngine::Kind::kPlain).message();
  EXPECT_EQ(refused.rfind("raytrace_plain: unknown key \"epsilon1\"", 0), 0u) << refused;
  EXPECT_EQ(RaytraceEngine::Create(Site(Room(4, 3), R"({"raytrace": {"method": "beamforming"}})"),
                                   RaytraceEngine::Kind::kThreeLayer)
                .message()
                .rfind("raytrace.method: ", 0),
            0u);
  // A frame without the scan is refused, and the site says why.
  ChangeSet changed;
  sensor::Frame f = FrameAt(1, {1, 1, 0}, {});
  f.audio_scans[0].method = sensor::DoaMethod::kSrp;
  EXPECT_EQ(engine->AddFrame({1, "r1", nullptr}, f, changed).message(), "frame 1: no music scan (raytrace needs it)");
  EXPECT_NE(engine->Note().find("none of the site's 1 frames has a music scan"), std::string::npos) << engine->Note();
  EXPECT_TRUE(changed.empty());
}

TEST(TriangulationTest, FindsTheSourcesAndNotTheCrossingsBetweenThem) {
  // The baseline places a source at its intersection points' mean; refined
  // by the rays (the ray tracer's layer 2), at their least-squares point.
  for (const bool refined : {false, true}) {
    auto made = TriangulationEngine::Create(
        Site(Room(6, 4), refined ? R"({"triangulation": {"refine_by_rays": true}})" : "{}"));
    ASSERT_TRUE(made.ok()) << made.message();
    auto engine = std::move(made).value();
    ChangeSet changed;
    for (const auto& f : Tour(300)) ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, f, changed).ok());
    ASSERT_TRUE(engine->EndSession(1, changed).ok());
    const auto sources = engine->MapSources();
    ASSERT_EQ(sources.size(), 2u);
    const double tolerance = refined ? 0.05 : 0.2;
    EXPECT_LT(Nearest(sources, {5.97, 2.0}), tolerance) << refined;
    EXPECT_LT(Nearest(sources, {2.0, 3.97}), tolerance) << refined;
    EXPECT_TRUE(*sources[0].on_wall);
    EXPECT_GT(engine->points(), 1000u);
    EXPECT_TRUE(engine->Layer("points").ok());
  }
}

TEST(TriangulationTest, RaysFromOneLineGiveNoPosition) {
  // Rays from points on the x axis all aimed along it: every pair crosses
  // at a shallow angle or not at all, and RANSAC's crossing test refuses
  // the one place they share.
  TriangulationParameters params;
  params.min_crossing_deg = 1;
  Triangulator t(params, kRes, {0, 0});
  std::vector<AudioRay> rays;
  for (int i = 0; i < 50; ++i) {
    AudioRay r;
    r.session_id = 1;
    r.seq = static_cast<uint64_t>(i + 1);
    r.x = static_cast<float>(0.1 * i);
    r.y = static_cast<float>(0.01 * (i % 3));
    r.azimuth = static_cast<float>(DegToRad(i % 2 ? 2.0 : -2.0));
    t.Add(r);
    rays.push_back(r);
  }
  EXPECT_TRUE(t.Clusters(rays).empty());
}

TEST(WeightedKMeansTest, TwoBlobsAndTheMinimumDistance) {
  std::vector<WeightedPoint> points;
  for (int i = 0; i < 20; ++i) {
    points.push_back({{0.01 * i, 0}, 1.0});
    points.push_back({{3 + 0.01 * i, 0}, 0.5});
  }
  const auto two = WeightedKMeans(points, 5, 0.5);
  ASSERT_EQ(two.size(), 2u);
  EXPECT_NEAR(two[0].centre.x(), 0.095, 1e-9);  // the heavier first
  EXPECT_NEAR(two[1].centre.x(), 3.095, 1e-9);
  EXPECT_EQ(two[0].members, 20u);
  EXPECT_EQ(WeightedKMeans(points, 5, 4.0).size(), 1u);  // Δ_min wider than the gap
  EXPECT_TRUE(WeightedKMeans({}, 5, 0.5).empty());
}

}  // namespace
}  // namespace sonomap::mapping
