// The intensity engine (paper 1) on a synthetic world whose answer is known:
// a straight wall 3 m in front of a robot that drives along it, a source on
// the wall, SRP scans that follow the 1/r² law and a beam pattern, and a
// 360° laser that sees the wall.

#include "mapping/intensity_engine.h"

#include <gtest/gtest.h>

#include <cmath>
#include <optional>

namespace sonomap::mapping {
namespace {

constexpr double kWallX = 3.0;
const Eigen::Vector2d kSource(kWallX, 0.5);
constexpr double kLevelAt1m = 80.0;  // dB SPL

OccupancyGrid WallGrid() {
  OccupancyGrid grid(100, 160, 0.05, {-1.0, -4.0}, Cell::kFree);
  for (int y = 0; y < 160; ++y) grid.set({80, y}, Cell::kOccupied);  // x in [3, 3.05)
  return grid;
}

// A frame at (0, y) facing +x: a 720-ray laser and a 360-azimuth SRP scan.
// With `facing` the source is a cardioid (in pressure) radiating that way
// (world radians), else omnidirectional.
sensor::Frame FrameAt(uint64_t seq, double y, std::optional<double> facing = std::nullopt) {
  sensor::Frame f;
  f.seq = seq;
  f.pose = {0.0, y, 0.0};
  sensor::LaserScan laser;
  laser.name = "all";
  laser.angle_min = -kPi;
  laser.angle_increment = kTwoPi / 720;
  laser.range_max = 30;
  for (int i = 0; i < 720; ++i) {
    const double a = laser.angle_min + laser.angle_increment * i;
    const double r = std::cos(a) > 1e-6 ? kWallX / std::cos(a) : std::numeric_limits<double>::infinity();
    laser.ranges.push_back(static_cast<float>(r <= 30 ? r : std::numeric_limits<double>::infinity()));
  }
  f.lasers.push_back(laser);
  sensor::AudioScan scan;
  scan.method = sensor::DoaMethod::kSrp;
  scan.calibrated = true;
  scan.band_min_hz = 1000;
  scan.band_max_hz = 5000;
  const Eigen::Vector2d to_source = kSource - f.pose.translation();
  const double bearing = std::atan2(to_source.y(), to_source.x());
  const double p2_at_1m = 20e-6 * 20e-6 * std::pow(10.0, kLevelAt1m / 10);
  const double gain = facing ? 0.5 * (1 + std::cos(std::atan2(-to_source.y(), -to_source.x()) - *facing)) : 1.0;
  const double received = gain * gain * p2_at_1m / to_source.squaredNorm();
  for (int k = 0; k < 360; ++k) {
    const double d = WrapAngle(kTwoPi * k / 360 - bearing);
    const double beam = std::exp(-0.5 * (d / DegToRad(8)) * (d / DegToRad(8)));
    scan.powers.push_back(static_cast<float>(received * beam + 1e-9));
  }
  scan.peaks.push_back({WrapAnglePositive(bearing), received, DegToRad(19)});
  f.audio_scans.push_back(scan);
  return f;
}

std::unique_ptr<IntensityEngine> Engine(const std::string& parameters = "{}") {
  SiteContext site;
  site.site = "wall";
  site.prior_map = WallGrid();
  site.parameters = parameters;
  auto engine = IntensityEngine::Create(site);
  EXPECT_TRUE(engine.ok()) << engine.message();
  return std::move(engine).value();
}

void Drive(IntensityEngine& engine, ChangeSet* changed = nullptr) {
  ChangeSet scratch;
  for (int i = 0; i <= 100; ++i) {
    ASSERT_TRUE(engine.AddFrame({1, "r1", nullptr}, FrameAt(static_cast<uint64_t>(i + 1), -1.0 + 0.02 * i), changed ? *changed : scratch).ok());
  }
}

TEST(IntensityEngineTest, FindsTheSourceOnTheWallWithItsLevelAndDirection) {
  auto engine = Engine();
  Drive(*engine);
  const auto sources = engine->Sources();
  ASSERT_FALSE(sources.empty());
  const IntensitySource& s = sources.front();
  EXPECT_LT((Eigen::Vector2d(s.x, s.y) - kSource).norm(), 0.1) << s.x << ", " << s.y;
  // z = (ρ/ρ0)² J: the level at ρ0 = 5 cm is 26 dB above the level at 1 m.
  EXPECT_NEAR(s.level_db_re_1m, kLevelAt1m, 1.0);
  EXPECT_NEAR(s.level_db, kLevelAt1m + 20 * std::log10(1 / 0.05), 1.0);
  // The robot saw it from the -x side: it radiates towards 180°.
  ASSERT_TRUE(s.direction.has_value());
  EXPECT_LT(std::abs(AngleDifference(*s.direction, kPi)), DegToRad(30)) << RadToDeg(*s.direction);
  // Unobserved sectors are marked as such (count 0): the wall's far side.
  EXPECT_EQ(s.sectors.size(), 6u);
  EXPECT_EQ(s.sectors[0].count, 0u);
  // Sparse: only cells at the wall were touched, none in the free space.
  EXPECT_LT(engine->observed_cells(), 1600u);  // a tenth of the grid
  EXPECT_FALSE(engine->MaxLevel({40, 80}).has_value());  // (1, 0): free space
}

TEST(IntensityEngineTest, TheDirectionUsesTheAnglesEachSectorWasSeenFrom) {
  // A cardioid facing 200°, passed on one side only: seen from 225° down to
  // 162°, so with 30° sectors each is seen (last, and so mostly) near its
  // lower edge: from 165°, 184° and 214°. Their levels stand at those
  // angles; at the sectors' middles (165°, 195°, 225°) the direction would
  // read 210°.
  auto engine = Engine(R"({"intensity": {"sectors": 12}})");
  ChangeSet changed;
  const double facing = DegToRad(200);
  for (int i = 0; i <= 200; ++i)
    ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, FrameAt(static_cast<uint64_t>(i + 1), -2.5 + 0.02 * i, facing), changed).ok());
  const auto sources = engine->Sources();
  ASSERT_FALSE(sources.empty());
  ASSERT_TRUE(sources.front().direction.has_value());
  EXPECT_LT(std::abs(RadToDeg(AngleDifference(*sources.front().direction, facing))), 4.0)
      << RadToDeg(*sources.front().direction);
}

TEST(IntensityEngineTest, ReplayIsBitForBitAndCellsRoundTrip) {
  auto a = Engine(), b = Engine();
  ChangeSet changed;
  Drive(*a, &changed);
  Drive(*b);
  auto restored = Engine();
  for (const CellKey& key : changed.keys()) {
    EXPECT_EQ(a->CellBytes(key), b->CellBytes(key));
    ASSERT_TRUE(restored->LoadCell(key, a->CellBytes(key)).ok());
  }
  EXPECT_EQ(changed.size(), a->observed_cells());
  const auto sa = a->Sources(), sr = restored->Sources();
  ASSERT_EQ(sa.size(), sr.size());
  for (size_t i = 0; i < sa.size(); ++i) {
    EXPECT_EQ(sa[i].cell, sr[i].cell);
    EXPECT_EQ(sa[i].level_db, sr[i].level_db);
  }
  EXPECT_FALSE(restored->LoadCell({0, 0}, "short").ok());
  // A cell stored before sectors kept where they were seen from (20 bytes a
  // sector), and before the header, still loads, seen from each sector's
  // middle.
  const CellKey key = sa.front().cell;
  const std::string stored = a->CellBytes(key);
  const std::string header = stored.substr(0, 8), body = stored.substr(8);
  std::string old_bytes = body.substr(0, 4);
  for (int t = 0; t < 6; ++t) {
    const std::string sector = body.substr(4 + 24 * t, 24);
    old_bytes += sector.substr(0, 12) + sector.substr(16, 8);
  }
  auto old = Engine();
  ASSERT_TRUE(old->LoadCell(key, old_bytes).ok());
  std::string expected = body;
  const float middle = static_cast<float>(kPi / 6);
  for (int t = 0; t < 6; ++t) expected.replace(4 + 24 * t + 12, 4, reinterpret_cast<const char*>(&middle), 4);
  // Nor did it count sessions: its best session is taken as all its updates,
  // and no session is open on it (a's session 1 still is).
  ASSERT_EQ(expected.size(), 4 + 24 * 6 + 8 + 12u);
  expected = header + expected.substr(0, 4 + 24 * 6) + expected.substr(0, 4) + std::string(4, '\0');
  EXPECT_EQ(old->CellBytes(key), expected);
  // The last unversioned layout (the body alone) loads as the cell itself.
  auto unversioned = Engine();
  ASSERT_TRUE(unversioned->LoadCell(key, body).ok());
  EXPECT_EQ(unversioned->CellBytes(key), stored);
}

// The header names what a cell is: a site whose sector count changed, or a
// cell of a newer format, is refused with the reason, where a cell told
// apart by its size alone could be read as another layout.
TEST(IntensityEngineTest, AStoredCellSaysItsFormatAndSectors) {
  auto a = Engine();
  Drive(*a);
  const CellKey key = a->Sources().front().cell;
  const std::string stored = a->CellBytes(key);
  ASSERT_EQ(stored.substr(0, 4), "CINS");
  auto twelve = Engine(R"({"intensity": {"sectors": 12}})");
  const Status refused = twelve->LoadCell(key, stored);
  EXPECT_NE(refused.message().find("stored with 6 sectors, the site's engine has 12"), std::string::npos)
      << refused.message();
  std::string newer = stored;
  newer[6] = 2;  // the version's low byte
  EXPECT_NE(Engine()->LoadCell(key, newer).message().find("format version 2, this server reads 1"), std::string::npos);
  EXPECT_NE(Engine()->LoadCell(key, stored.substr(0, stored.size() - 1)).message().find("bytes, expected"),
            std::string::npos);
}

// K_min holds against one session's updates of a cell: two sessions that
// each update a cell fewer than K_min times make no source there, in the
// site's map or in either session's, though together they pass K_min; a
// session that passes it alone does.
TEST(IntensityEngineTest, MinUpdatesCountsOneSessionsEvidence) {
  // One pass along the wall: the source's cell and how often it was updated.
  auto one = Engine();
  Drive(*one);
  ASSERT_FALSE(one->Sources().empty());
  // The most updates one pass gave any cell within 0.3 m of the source (the
  // grid's cell (80, 90) holds it).
  CellKey key{0, 0};
  uint32_t pass = 0;
  for (int dx = -6; dx <= 6; ++dx)
    for (int dy = -6; dy <= 6; ++dy)
      if (const uint32_t n = one->Evidence({80 + dx, 90 + dy}); n > pass) pass = n, key = {80 + dx, 90 + dy};
  ASSERT_GT(pass, 10u);
  const auto near_source = [](const std::vector<IntensitySource>& sources) {
    return std::any_of(sources.begin(), sources.end(),
                       [](const IntensitySource& s) { return (Eigen::Vector2d(s.x, s.y) - kSource).norm() < 0.2; });
  };
  // K_min = one pass: two sessions of one pass each pass it together only.
  auto engine = Engine("{\"intensity\": {\"min_updates\": " + std::to_string(pass) + "}}");
  ChangeSet changed;
  uint64_t seq = 0;
  const auto session = [&](int64_t id, int passes) {
    for (int p = 0; p < passes; ++p)
      for (int i = 0; i <= 100; ++i)
        ASSERT_TRUE(engine->AddFrame({id, "r1", nullptr}, FrameAt(++seq, -1.0 + 0.02 * i), changed).ok());
    ASSERT_TRUE(engine->EndSession(id, changed).ok());
  };
  session(1, 1);
  session(2, 1);
  EXPECT_EQ(engine->Evidence(key), pass);  // not 2 * pass
  EXPECT_FALSE(near_source(engine->Sources())) << "the sum of two sessions' updates is no one's evidence";
  EXPECT_FALSE(near_source(engine->Sources(1)));
  EXPECT_FALSE(near_source(engine->Sources(2)));
  // A session of two passes has the evidence on its own; then a session
  // that passes once hears the source too (its sectors), as one that does
  // not come near it does not.
  session(3, 2);
  EXPECT_EQ(engine->Evidence(key), 2 * pass);
  EXPECT_TRUE(near_source(engine->Sources()));
  EXPECT_TRUE(near_source(engine->Sources(3)));
  EXPECT_FALSE(near_source(engine->Sources(2)));
  session(4, 1);
  EXPECT_TRUE(near_source(engine->Sources(4)));
  // The counts survive storage, open sessions' too: a cell stored mid-session
  // and loaded into a new engine goes on counting that session.
  auto restored = Engine("{\"intensity\": {\"min_updates\": " + std::to_string(pass) + "}}");
  ASSERT_TRUE(engine->AddFrame({5, "r1", nullptr}, FrameAt(++seq, 0.5), changed).ok());
  const std::string stored = engine->CellBytes(key);
  ASSERT_TRUE(restored->LoadCell(key, stored).ok());
  EXPECT_EQ(restored->CellBytes(key), stored);
  EXPECT_EQ(restored->Evidence(key), 2 * pass);
  ChangeSet ended;
  ASSERT_TRUE(restored->EndSession(5, ended).ok());
  EXPECT_EQ(ended.keys().size(), 1u);  // the cell's open entry went
  EXPECT_LT(restored->CellBytes(key).size(), stored.size());
}

TEST(IntensityEngineTest, NeedsACalibratedSrpScanAndLeavesTheMapAsItWas) {
  auto engine = Engine();
  sensor::Frame f = FrameAt(1, 0);
  f.audio_scans[0].method = sensor::DoaMethod::kMusic;
  ChangeSet changed;
  EXPECT_EQ(engine->AddFrame({1, "r1", nullptr}, f, changed).message(), "frame 1: no srp scan (the intensity map needs it)");
  f.audio_scans[0].method = sensor::DoaMethod::kSrp;
  f.audio_scans[0].calibrated = false;
  EXPECT_FALSE(engine->AddFrame({1, "r1", nullptr}, f, changed).ok());
  EXPECT_TRUE(changed.empty());
  // The site says why it has no map, and says it again after a restart.
  EXPECT_EQ(engine->Note(),
            "no intensity map: none of the site's 2 frames has a calibrated srp scan (the last had an srp scan that "
            "is not calibrated (Pa²)); stream with --methods srp (or srp,music)");
  auto restored = Engine();
  ASSERT_TRUE(restored->LoadState(engine->StateBytes()).ok());
  EXPECT_EQ(restored->Note(), engine->Note());
  EXPECT_FALSE(restored->LoadState("short").ok());
  EXPECT_EQ(engine->observed_cells(), 0u);
}

TEST(IntensityEngineTest, KeepsTheLevelsBandAcrossARestartAndSaysWhenBandsDiffer) {
  auto engine = Engine();
  Drive(*engine);
  ASSERT_FALSE(engine->MapSources().empty());
  EXPECT_EQ(engine->MapSources().front().level_band, (LevelBand{1000, 5000, false}));
  EXPECT_EQ(engine->EmptyReason(), "");  // it has sources
  auto restored = Engine();
  ASSERT_TRUE(restored->LoadState(engine->StateBytes()).ok());
  EXPECT_EQ(restored->Layer("max")->unit, "dB SPL re 1 m, 1-5 kHz");
  // A state stored before the band was (two counters and a text) still loads, without a band.
  std::string old(16, '\0');
  old[0] = 7;
  ASSERT_TRUE(restored->LoadState(old).ok());
  EXPECT_EQ(restored->Layer("max")->unit, "dB SPL re 1 m");
  // A session in another band: the union, marked.
  sensor::Frame f = FrameAt(1000, 0);
  f.audio_scans[0].band_min_hz = 500;
  f.audio_scans[0].band_max_hz = 4000;
  ChangeSet changed;
  ASSERT_TRUE(engine->AddFrame({9, "r9", nullptr}, f, changed).ok());
  EXPECT_EQ(engine->Layer("max")->unit, "dB SPL re 1 m, 500 Hz-5 kHz, mixed bands");
  std::string bad = engine->StateBytes();
  bad[36] = 9;  // the band's kind
  EXPECT_EQ(restored->LoadState(bad).message(), "intensity state: band kind 9, expected 0, 1 or 2");
}

TEST(IntensityEngineTest, SaysWhyItFoundNoSource) {
  auto engine = Engine();
  ChangeSet changed;
  ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, FrameAt(1, 0), changed).ok());
  ASSERT_TRUE(engine->MapSources().empty());
  const std::string reason = engine->EmptyReason();
  EXPECT_EQ(reason.rfind("intensity: no source: ", 0), 0u) << reason;
  EXPECT_NE(reason.find(" cells heard in 1 frames, none more than K_min = 100 times in one session"), std::string::npos) << reason;
}

TEST(IntensityEngineTest, OneRayUpdatesTheCellAndItsFourNeighbours) {
  // δ = one cell (Table I): the cell and its 4-neighbours. A scan of four
  // azimuths (the fewest a session may declare), loud straight ahead, and
  // one laser ray straight ahead.
  auto engine = Engine();
  sensor::Frame f = FrameAt(1, 0);
  f.lasers[0].angle_min = 0;
  f.lasers[0].ranges = {2.0f};
  f.audio_scans[0].powers = {1e-3f, 1e-6f, 1e-6f, 1e-6f};
  f.audio_scans[0].peaks = {{0.0, 1e-3, 0.1}};
  ChangeSet changed;
  ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, f, changed).ok());
  EXPECT_EQ(changed.size(), 5u);
  // Gated: a return nearer than d_min is not used.
  f.lasers[0].ranges = {0.3f};
  ChangeSet none;
  ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, f, none).ok());
  EXPECT_TRUE(none.empty());
}

// A source's body 1.5 m in front of a wall 4 m away, heard through a wide
// main lobe (40° std) over a diffuse floor: the scans barely change with
// azimuth. Mapping every azimuth (the paper's rule) lets the wall beside and
// behind the body win by (ρ/ρ0)²; mapping the peaks finds the body.
TEST(IntensityEngineTest, AWideLobeDoesNotMoveTheSourceOntoTheWallBehindIt) {
  OccupancyGrid grid(140, 160, 0.05, {-1.0, -4.0}, Cell::kFree);
  for (int y = 0; y < 160; ++y) grid.set({100, y}, Cell::kOccupied);  // the wall, x = 4
  const Eigen::Vector2d body(1.5, 0.0);
  const auto frame_at = [&](uint64_t seq, double y) {
    sensor::Frame f;
    f.seq = seq;
    f.pose = {0.0, y, 0.0};
    sensor::LaserScan laser;
    laser.angle_min = -kPi;
    laser.angle_increment = kTwoPi / 720;
    for (int i = 0; i < 720; ++i) {
      const double a = laser.angle_min + laser.angle_increment * i;
      const Eigen::Vector2d d(std::cos(a), std::sin(a));
      double r = std::numeric_limits<double>::infinity();
      if (d.x() > 1e-6) r = 4.0 / d.x();
      // The body: a 0.2 m square around (1.5, 0).
      for (double t = 0.5; t < r && t < 3; t += 0.005) {
        const Eigen::Vector2d p = f.pose.translation() + t * d;
        if (std::abs(p.x() - body.x()) <= 0.1 && std::abs(p.y() - body.y()) <= 0.1) {
          r = t;
          break;
        }
      }
      laser.ranges.push_back(static_cast<float>(r));
    }
    f.lasers.push_back(laser);
    sensor::AudioScan scan;
    scan.calibrated = true;
    const Eigen::Vector2d to = body - f.pose.translation();
    const double bearing = std::atan2(to.y(), to.x());
    const double received = 1e-4 / to.squaredNorm();
    for (int k = 0; k < 360; ++k) {
      const double d = WrapAngle(kTwoPi * k / 360 - bearing);
      scan.powers.push_back(static_cast<float>(received * (0.5 + std::exp(-0.5 * (d / DegToRad(40)) * (d / DegToRad(40))))));
    }
    scan.peaks.push_back({WrapAnglePositive(bearing), received, DegToRad(90)});
    f.audio_scans.push_back(scan);
    return f;
  };
  SiteContext site;
  site.prior_map = grid;
  for (const char* parameters : {"{}", R"({"intensity": {"peak_halfwidth_steps": 0}})"}) {
    site.parameters = parameters;
    auto engine = std::move(IntensityEngine::Create(site)).value();
    ChangeSet changed;
    for (int i = 0; i <= 100; ++i) ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, frame_at(static_cast<uint64_t>(i + 1), -1.0 + 0.02 * i), changed).ok());
    const auto sources = engine->Sources();
    ASSERT_FALSE(sources.empty());
    const double error = (Eigen::Vector2d(sources[0].x, sources[0].y) - body).norm();
    if (std::string(parameters) == "{}") EXPECT_LT(error, 0.15) << "mapping the peaks";
    else EXPECT_GT(error, 1.0) << "the paper's rule, on this geometry, puts it on the wall";
  }
}

TEST(IntensityEngineTest, ParametersComeFromTheSiteAndNameWhatIsWrong) {
  auto seven = Engine(R"({"intensity": {"sectors": 8, "min_updates": 5}})");
  EXPECT_EQ(seven->parameters().sectors, 8);
  EXPECT_EQ(seven->parameters().min_updates, 5);
  EXPECT_EQ(seven->parameters().d_max_m, 6.0);  // the rest from Table I
  SiteContext site;
  site.prior_map = WallGrid();
  site.parameters = R"({"intensity": {"sector": 8}})";
  EXPECT_NE(IntensityEngine::Create(site).message().find("sector"), std::string::npos);
  site.parameters = R"({"intensity": {"d_max_m": 0.1}})";
  EXPECT_EQ(IntensityEngine::Create(site).message(), "intensity.d_max_m: expected a distance in (d_min_m, 100], got 0.1");
  site.parameters = R"({"intensity": {"method": "music"}})";
  EXPECT_EQ(IntensityEngine::Create(site).message(),
            "intensity.method: expected srp or srp_phat (MUSIC has no power to map), got music");
  site.parameters = R"({"intensity": {"sector_profile": "median"}})";
  EXPECT_EQ(IntensityEngine::Create(site).message(),
            "intensity.sector_profile: expected loudest, count_weighted or inverse_variance, got \"median\"");
  auto loudest = Engine(R"({"intensity": {"sector_profile": "loudest", "noise_grows_with_range": false}})");
  EXPECT_EQ(loudest->parameters().sector_profile, SectorProfile::kLoudest);
  EXPECT_FALSE(loudest->parameters().noise_grows_with_range);
}

}  // namespace
}  // namespace sonomap::mapping

namespace sonomap::mapping {
namespace {

TEST(IntensityEngineTest, WhatIsNotAboveTheScansFloorIsNotMapped) {
  // A flat scan (a diffuse field, no source) with the agent's peak list
  // (which names a peak anyway) maps nothing: the median is the floor. With
  // the floor kept (the paper's rule) the azimuths near the agent's peak are
  // mapped, at (ρ/ρ0)² times the diffuse power. (The engine's own peaks,
  // the default, find no peak in a flat scan at all.)
  for (const bool subtract : {true, false}) {
    auto engine = Engine(subtract ? R"({"intensity": {"peak_prominence_db": 0}})"
                                  : R"({"intensity": {"peak_prominence_db": 0, "subtract_scan_floor": false}})");
    sensor::Frame f = FrameAt(1, 0);
    for (auto& p : f.audio_scans[0].powers) p = 1e-6f;
    ChangeSet changed;
    ASSERT_TRUE(engine->AddFrame({1, "r1", nullptr}, f, changed).ok());
    EXPECT_EQ(changed.empty(), subtract);
  }
}

TEST(IntensityEngineTest, ASessionsSourcesAndWhatItSaw) {
  auto engine = Engine();
  Drive(*engine);
  EXPECT_EQ(engine->Note(), "");  // frames were mapped
  // Session 1 heard the source; session 2, driving past with it switched
  // off (a flat scan: nothing above the floor), heard nothing.
  EXPECT_EQ(engine->SessionSources(1).size(), engine->MapSources().size());
  ChangeSet changed;
  for (int i = 0; i <= 100; ++i) {
    sensor::Frame f = FrameAt(static_cast<uint64_t>(i + 1), -1.0 + 0.02 * i);
    for (auto& p : f.audio_scans[0].powers) p = 1e-9f;
    ASSERT_TRUE(engine->AddFrame({2, "r1", nullptr}, f, changed).ok());
  }
  EXPECT_TRUE(engine->SessionSources(2).empty());
  EXPECT_FALSE(engine->MapSources().empty());  // the site's map keeps what was last heard
  // What a frame saw: the wall within [d_min, d_max] of the robot, and the
  // open floor in front of it, nothing behind it or beyond d_max.
  SeenLevels seen;
  engine->SeenCells({1, "r1", nullptr}, FrameAt(1, 0), seen);
  ASSERT_FALSE(seen.empty());
  int wall = 0, open = 0;
  for (const auto& [key, level] : seen.levels()) {
    EXPECT_LE(key.x, 80) << key.x;  // the wall's face is at x = 3 (a float range lands either side)
    (key.x >= 79 ? wall : open) += 1;
    const double x = -1.0 + 0.05 * (key.x + 0.5), y = -4.0 + 0.05 * (key.y + 0.5);
    EXPECT_LE(std::hypot(x, y), 6.0 + 0.1);
  }
  EXPECT_GT(wall, 0);
  EXPECT_GT(open, 0);
}

// A place's least audible level is what the scan held from its direction,
// back to 1 m from it: at the source's own place its level re 1 m, beside
// the beam the floor's, and without a calibrated scan any level.
TEST(IntensityEngineTest, SeenCellsSayHowLoudASourceThereWouldHaveHadToBe) {
  auto engine = Engine();
  SeenLevels seen;
  engine->SeenCells({1, "r1", nullptr}, FrameAt(1, 0), seen);
  const auto centre = [](const CellKey& key) { return Eigen::Vector2d(-1.0 + 0.05 * (key.x + 0.5), -4.0 + 0.05 * (key.y + 0.5)); };
  const auto floor_level = [](double rho) { return 10 * std::log10(rho * rho * 1e-9 / (20e-6 * 20e-6)); };
  int at_source = 0, beside = 0;
  for (const auto& [key, level] : seen.levels()) {
    const Eigen::Vector2d place = centre(key);
    const double off_beam = std::abs(WrapAngle(std::atan2(place.y(), place.x()) - std::atan2(kSource.y(), kSource.x())));
    if ((place - kSource).norm() < 0.05) {
      EXPECT_NEAR(level, kLevelAt1m, 0.5);
      ++at_source;
    } else if (off_beam > DegToRad(60) && place.norm() > 1.5) {  // a cell's half-diagonal is 0.2 dB of its range
      EXPECT_NEAR(level, floor_level(place.norm()), 0.25);
      ++beside;
    }
  }
  EXPECT_GT(at_source, 0);
  EXPECT_GT(beside, 10);
  sensor::Frame unheard = FrameAt(2, 0);
  unheard.audio_scans.clear();
  SeenLevels any;
  engine->SeenCells({1, "r1", nullptr}, unheard, any);
  ASSERT_FALSE(any.empty());
  for (const auto& [key, level] : any.levels()) EXPECT_EQ(level, kHeardAnything);
}

TEST(IntensityEngineTest, LayersOnThePriorMapsCells) {
  auto engine = Engine();
  Drive(*engine);
  auto max = engine->Layer("max");
  ASSERT_TRUE(max.ok()) << max.message();
  ASSERT_EQ(max->values.size(), 100u * 160u);
  EXPECT_EQ(max->unit, "dB SPL re 1 m, 1-5 kHz");  // the band the scans integrated
  const auto source = engine->Sources().front();
  const float at_source = max->values[static_cast<size_t>(source.cell.y) * 100 + static_cast<size_t>(source.cell.x)];
  EXPECT_NEAR(at_source, source.level_db_re_1m, 1e-4);
  EXPECT_TRUE(std::isnan(max->values[80 * 100 + 40]));  // free space
  // The robot was on the -x side: sector 4 (180-240°) holds values, sector 1 none.
  auto four = engine->Layer("4"), one = engine->Layer("1");
  ASSERT_TRUE(four.ok() && one.ok());
  EXPECT_TRUE(std::any_of(four->values.begin(), four->values.end(), [](float v) { return std::isfinite(v); }));
  EXPECT_TRUE(std::none_of(one->values.begin(), one->values.end(), [](float v) { return std::isfinite(v); }));
  EXPECT_EQ(engine->Layer("7").message(), "sector: expected max or 1..6, got \"7\"");
  EXPECT_EQ(engine->LayerNames().size(), 7u);
}

}  // namespace
}  // namespace sonomap::mapping
