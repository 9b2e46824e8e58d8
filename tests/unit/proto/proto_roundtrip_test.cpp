#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <optional>

#include "wire/map_conversions.h"
#include "wire/sensor_conversions.h"
#include "proto/sonomap/v1/agent.pb.h"

namespace sonomap {
namespace {

TEST(ProtoRoundTripTest, Pose2) {
  const Pose2 pose{1.25, -3.5, 0.75};
  const Pose2 back = FromProto(ToProto(pose));
  EXPECT_EQ(back.x, pose.x);
  EXPECT_EQ(back.y, pose.y);
  EXPECT_EQ(back.theta, pose.theta);
}

TEST(ProtoRoundTripTest, OccupancyGridThroughBytes) {
  OccupancyGrid grid(31, 17, 0.05, {-0.5, 2.0});
  std::mt19937 rng(3);
  const Cell values[] = {Cell::kFree, Cell::kOccupied, Cell::kUnknown};
  for (int y = 0; y < grid.height(); ++y)
    for (int x = 0; x < grid.width(); ++x) grid.set({x, y}, values[rng() % 3]);
  std::string wire;
  ASSERT_TRUE(ToProto(grid).SerializeToString(&wire));
  v1::OccupancyGridMap parsed;
  ASSERT_TRUE(parsed.ParseFromString(wire));
  const auto back = FromProto(parsed);
  ASSERT_TRUE(back.ok()) << back.message();
  EXPECT_EQ(*back, grid);
}

TEST(ProtoRoundTripTest, GridFromProtoRejectsBadInput) {
  v1::OccupancyGridMap m = ToProto(OccupancyGrid(4, 4, 0.1, {0, 0}, Cell::kFree));
  m.set_cells(m.cells().substr(1));
  auto r = FromProto(m);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.message(), "prior_map.cells: expected width*height = 16 bytes, got 15");
  m = ToProto(OccupancyGrid(4, 4, 0.1, {0, 0}, Cell::kFree));
  (*m.mutable_cells())[5] = 42;
  r = FromProto(m);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.message(), "prior_map.cells[5]: expected 0, 100 or 255, got 42");
  m.set_resolution(-1);
  EXPECT_FALSE(FromProto(m).ok());
}

TEST(ProtoRoundTripTest, FrameEnvelopeSurvivesTheWire) {
  v1::AgentMessage msg;
  v1::Frame& frame = *msg.mutable_frame();
  frame.set_seq(42);
  frame.set_time_unix_ns(1'700'000'000'123'456'789);
  *frame.mutable_pose()->mutable_pose() = ToProto(Pose2{1, 2, 0.5});
  for (int i = 0; i < 9; ++i) frame.mutable_pose()->add_covariance(i == 0 || i == 4 || i == 8 ? 0.01 : 0);
  auto& audio = *frame.add_audio_scans();
  audio.set_method(v1::DOA_METHOD_SRP);
  audio.set_unit(v1::SCAN_POWER_UNIT_MEAN_SQUARE_PA2);
  for (int i = 0; i < 360; ++i) audio.add_powers(static_cast<float>(i) * 1e-4f);
  auto& laser = *frame.add_lasers();
  laser.set_name("front");
  for (int i = 0; i < 1080; ++i) laser.add_ranges(i == 7 ? std::numeric_limits<float>::infinity() : 2.0f);

  std::string wire;
  ASSERT_TRUE(msg.SerializeToString(&wire));
  v1::AgentMessage back;
  ASSERT_TRUE(back.ParseFromString(wire));
  ASSERT_EQ(back.body_case(), v1::AgentMessage::kFrame);
  EXPECT_EQ(back.frame().seq(), 42u);
  EXPECT_EQ(back.frame().time_unix_ns(), 1'700'000'000'123'456'789);
  EXPECT_EQ(back.frame().audio_scans(0).powers_size(), 360);
  EXPECT_TRUE(std::isinf(back.frame().lasers(0).ranges(7)));
  EXPECT_EQ(back.SerializeAsString(), wire);
}

// Scans and sweeps travel compact (sensors.proto): levels to 0.0005 dB,
// ranges to 0.5 mm, a power of 0 and a range of +inf exactly, in about a
// third of the floats' bytes; what the compact form cannot hold (a
// negative power, a NaN range: invalid, for the server to refuse as
// before) goes as floats; a frame of either form reads the same.
TEST(CompactFormTest, ScansAndSweepsComeBackWithinTheirTolerances) {
  sensor::AudioScan scan;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> level_db(-90, 10);
  for (int i = 0; i < 360; ++i) scan.powers.push_back(static_cast<float>(std::pow(10.0, level_db(rng) / 10)));
  scan.powers[5] = 0;
  sensor::LaserScan sweep;
  std::uniform_real_distribution<double> range(0, 30);
  for (int i = 0; i < 1080; ++i) sweep.ranges.push_back(static_cast<float>(range(rng)));
  sweep.ranges[9] = std::numeric_limits<float>::infinity();
  sweep.ranges[10] = 0;
  const v1::AudioScan scan_proto = sensor::ToProto(scan);
  const v1::LaserScan sweep_proto = sensor::ToProto(sweep);
  EXPECT_EQ(scan_proto.powers_size(), 0);
  EXPECT_EQ(scan_proto.power_milli_db_steps_size(), 0);
  EXPECT_EQ(scan_proto.power_milli_db_step_changes_size(), 360);
  EXPECT_EQ(sweep_proto.ranges_size(), 0);
  EXPECT_EQ(sweep_proto.range_mm_steps_size(), 1080);
  const auto powers = sensor::FromProto(scan_proto).powers;
  const auto ranges = sensor::FromProto(sweep_proto).ranges;
  ASSERT_EQ(powers.size(), 360u);
  ASSERT_EQ(ranges.size(), 1080u);
  EXPECT_EQ(powers[5], 0.0f);
  EXPECT_TRUE(std::isinf(ranges[9]) && ranges[9] > 0);
  EXPECT_EQ(ranges[10], 0.0f);
  for (size_t i = 0; i < powers.size(); ++i)
    if (i != 5) {
      ASSERT_LE(std::abs(10 * std::log10(powers[i] / scan.powers[i])), 0.00051 + 1e-5) << i;  // and the float
    }
  for (size_t i = 0; i < ranges.size(); ++i)
    if (i != 9) {
      ASSERT_LE(std::abs(ranges[i] - sweep.ranges[i]), 0.00051) << i;
    }
  // The floats took 4 bytes a value; the steps of random values take 2 to 3
  // (of a real scan or sweep, 1 to 2: neighbours differ little).
  EXPECT_LT(scan_proto.ByteSizeLong(), 360u * 3);
  EXPECT_LT(sweep_proto.ByteSizeLong(), 1080u * 3 + 64);
  // Invalid values go as floats, so the server names them as before.
  scan.powers[7] = -1;
  sweep.ranges[3] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(sensor::ToProto(scan).powers_size(), 360);
  EXPECT_EQ(sensor::ToProto(sweep).ranges_size(), 1080);
  // Steps no agent sends decode to NaN (which validation refuses).
  v1::LaserScan hostile;
  hostile.add_range_mm_steps(-5);
  EXPECT_TRUE(std::isnan(sensor::LaserRanges(hostile)[0]));
  v1::AudioScan loud;
  loud.add_power_milli_db_steps(2'000'000'000);
  loud.add_power_milli_db_steps(2'000'000'000);
  EXPECT_TRUE(std::isnan(sensor::ScanPowers(loud)[1]));
  v1::AudioScan louder;
  louder.add_power_milli_db_step_changes(2'000'000'000);
  louder.add_power_milli_db_step_changes(0);
  EXPECT_TRUE(std::isnan(sensor::ScanPowers(louder)[1]));
  // Changes whose sums would pass int64 (UBSan's test) read as NaN too.
  v1::AudioScan runaway;
  for (int i = 0; i < 200'000; ++i) runaway.add_power_milli_db_step_changes(2'000'000'000);
  const auto read = sensor::ScanPowers(runaway);
  EXPECT_TRUE(std::isnan(read.back()));
}

// Validation checks the compact levels without decoding them: it finds
// the first power that decodes to no finite power >= 0, as decoding would,
// in every form (random codes around silence and a float's range).
TEST(CompactFormTest, TheFirstBadPowerIsTheOneDecodingFinds) {
  std::mt19937 rng(7);
  const std::vector<int32_t> near{sensor::kSilentMilliDb - 1, sensor::kSilentMilliDb, sensor::kSilentMilliDb + 1, 0, 384999, 385000, 385001, -400000};
  for (int trial = 0; trial < 300; ++trial) {
    std::vector<int32_t> codes;
    for (int i = 0; i < 40; ++i)
      codes.push_back(rng() % 8 ? static_cast<int32_t>(rng() % 600000) - 250000 : near[rng() % near.size()]);
    for (int form = 0; form < 3; ++form) {
      v1::AudioScan a;
      int32_t last = 0, last_step = 0;
      for (int32_t c : codes) {
        if (form == 0) a.add_powers(rng() % 20 ? static_cast<float>(c) / 1000 : std::numeric_limits<float>::quiet_NaN());
        if (form == 1) a.add_power_milli_db_steps(c - last);
        if (form == 2) a.add_power_milli_db_step_changes((c - last) - last_step);
        last_step = c - last;
        last = c;
      }
      const auto powers = sensor::ScanPowers(a);
      std::optional<size_t> expected;
      for (size_t i = 0; i < powers.size() && !expected; ++i)
        if (!std::isfinite(powers[i]) || powers[i] < 0) expected = i;
      const auto bad = sensor::FirstBadScanPower(a);
      ASSERT_EQ(bad.has_value(), expected.has_value()) << trial << " " << form;
      if (bad) {
        EXPECT_EQ(bad->first, *expected);
        EXPECT_EQ(std::isnan(bad->second), std::isnan(powers[*expected]));
      }
    }
  }
}

// A scan of agents of 2026-12-24 (its levels as steps) reads as the same
// powers as one of today's (as the steps' changes); a smooth scan, as
// every scan of a band-limited steered response is, takes fewer bytes as
// changes than as steps.
TEST(CompactFormTest, ScanLevelsAsStepsOrAsTheirChangesReadTheSame) {
  sensor::AudioScan scan;
  for (int i = 0; i < 360; ++i) {
    const double azimuth = i * M_PI / 180;
    scan.powers.push_back(static_cast<float>(1e-3 * (1.5 + std::cos(azimuth - 1) + 0.3 * std::cos(5 * azimuth))));
  }
  const v1::AudioScan changes = sensor::ToProto(scan);
  ASSERT_EQ(changes.power_milli_db_step_changes_size(), 360);
  v1::AudioScan steps = changes;
  steps.clear_power_milli_db_step_changes();
  int32_t step = 0;
  for (int32_t change : changes.power_milli_db_step_changes()) steps.add_power_milli_db_steps(step += change);
  EXPECT_EQ(sensor::ScanPowers(steps), sensor::ScanPowers(changes));
  EXPECT_EQ(sensor::ScanPowerCount(steps), 360u);
  EXPECT_EQ(sensor::ScanPowerCount(changes), 360u);
  EXPECT_LT(changes.ByteSizeLong() * 4, steps.ByteSizeLong() * 3);  // a quarter fewer bytes, before any compressor
  const auto powers = sensor::ScanPowers(changes);
  for (size_t i = 0; i < powers.size(); ++i) ASSERT_LE(std::abs(10 * std::log10(powers[i] / scan.powers[i])), 0.00051 + 1e-5) << i;
}

// A laser's ranges travel at its own resolution: whole millimetres up to
// 0.49 of its noise (the rounding adds at most 1 % to it), 1 mm for an
// ideal one; +inf stays, and the compact form holds the rounded values
// exactly.
TEST(CompactFormTest, LaserRangesAtTheSensorsResolution) {
  sensor::LaserMounting laser;
  laser.range_noise_std = 0.01;
  EXPECT_DOUBLE_EQ(laser.RangeResolution(), 0.004);
  laser.range_noise_std = 0.03;  // a Hokuyo UTM-30LX's datasheet
  EXPECT_DOUBLE_EQ(laser.RangeResolution(), 0.014);
  laser.range_noise_std = 0.0;
  EXPECT_DOUBLE_EQ(laser.RangeResolution(), 0.001);
  laser.range_noise_std = 0.001;
  EXPECT_DOUBLE_EQ(laser.RangeResolution(), 0.001);
  for (double noise : {0.001, 0.005, 0.01, 0.02, 0.05}) {
    laser.range_noise_std = noise;
    const double step = laser.RangeResolution();
    // The rounding's RMS error against the noise it rides on.
    EXPECT_LE(std::hypot(noise, step / std::sqrt(12.0)), 1.01 * noise + 0.001 / std::sqrt(12.0)) << noise;
  }

  laser.range_noise_std = 0.01;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> range(0.05, 30);
  std::vector<float> ranges;
  for (int i = 0; i < 1080; ++i) ranges.push_back(static_cast<float>(range(rng)));
  ranges[4] = std::numeric_limits<float>::infinity();
  laser.range_noise_std = 0.03;  // 14 mm steps: 29.999 would round to 30.002, past a 30 m maximum
  laser.max_range = 30.0;
  std::vector<float> edge = {29.999f, 30.0f};
  laser.RoundRanges(edge);
  EXPECT_EQ(edge[0], 30.0f);
  EXPECT_EQ(edge[1], 30.0f);
  laser.range_noise_std = 0.01;
  const std::vector<float> raw = ranges;
  laser.RoundRanges(ranges);
  EXPECT_TRUE(std::isinf(ranges[4]));
  sensor::LaserScan sweep;
  sweep.ranges = ranges;
  const auto back = sensor::FromProto(sensor::ToProto(sweep)).ranges;
  for (size_t i = 0; i < ranges.size(); ++i) {
    if (i == 4) continue;
    ASSERT_LE(std::abs(ranges[i] - raw[i]), 0.002 + 1e-6) << i;
    ASSERT_NEAR(std::remainder(ranges[i], 0.004), 0.0, 1e-5) << i;
    ASSERT_NEAR(back[i], ranges[i], 1e-6) << i;
  }
}

}  // namespace
}  // namespace sonomap
