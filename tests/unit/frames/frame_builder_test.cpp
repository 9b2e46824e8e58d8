// The frame pipeline: frame contents and timing, and localisation accuracy
// on a simulated scenario (lasers and odometry; audio silent where it plays
// no part).

#include "robot_agent/frames/frame_builder.h"

#include "robot_agent/sim/simulated_source.h"
#include "wire/sensor_conversions.h"

#include <gtest/gtest.h>

namespace sonomap::frames {
namespace {

struct PipelineRun {
  std::vector<v1::Frame> frames;
  LocalisationStats stats;
  v1::Hello hello;
};

PipelineRun BuildAll(const std::string& scenario, double seconds, bool audio, FrameBuilderOptions options = {}) {
  sim::SimulatorOptions sim_options;
  sim_options.duration_s = seconds;
  sim_options.render_audio = audio;
  auto source = sim::OpenSimulation("robot_agent/scenarios/" + scenario + ".json", sim_options);
  EXPECT_TRUE(source.ok()) << source.message();
  auto builder = FrameBuilder::Create((*source)->setup(), options);
  EXPECT_TRUE(builder.ok()) << builder.message();
  PipelineRun run;
  run.hello = (*builder)->MakeHello();
  seams::SensorChunk chunk;
  std::vector<sensor::Frame> frames;
  // A simulation cannot end early (Result::value asserts that it did not).
  while ((*source)->Next(chunk).value()) (*builder)->Push(chunk, frames);
  (*builder)->Finish(frames);
  for (const auto& f : frames) run.frames.push_back(sensor::ToProto(f));
  run.stats = (*builder)->stats();
  return run;
}

TEST(FrameBuilderTest, FramesAtTenHertzWithEverythingAligned) {
  const PipelineRun run = BuildAll("room7x4-mixed", 3.0, true);
  ASSERT_GE(run.frames.size(), 28u);
  EXPECT_EQ(run.hello.array().microphones_size(), 7);
  EXPECT_EQ(run.hello.lasers_size(), 1);
  EXPECT_EQ(run.hello.prior_map().width(), 160u);
  const int64_t start = run.hello.started_at_unix_ns();
  for (size_t i = 0; i < run.frames.size(); ++i) {
    const v1::Frame& f = run.frames[i];
    EXPECT_EQ(f.seq(), i + 1);
    // Scans of 10 frames of 10 ms: one every 100 ms, centred on their samples.
    const double t = static_cast<double>(f.time_unix_ns() - start) * 1e-9;
    EXPECT_NEAR(t, 0.1 * static_cast<double>(i) + (0.09 + 0.032) / 2, 1e-4);
    // The scenario's method first, then the other default: one scan each,
    // over the same samples.
    ASSERT_EQ(f.audio_scans_size(), 2);
    EXPECT_EQ(f.audio_scans(0).method(), v1::DOA_METHOD_MUSIC);
    EXPECT_EQ(f.audio_scans(1).method(), v1::DOA_METHOD_SRP);
    EXPECT_EQ(f.audio_scans(1).unit(), v1::SCAN_POWER_UNIT_MEAN_SQUARE_PA2);
    for (const auto& a : f.audio_scans()) {
      EXPECT_EQ(sensor::ScanPowers(a).size(), 72u);
      EXPECT_LE(a.window_start_unix_ns(), f.time_unix_ns());
      EXPECT_GE(a.window_end_unix_ns(), f.time_unix_ns());
      EXPECT_EQ(a.window_start_unix_ns(), f.audio_scans(0).window_start_unix_ns());
    }
    ASSERT_EQ(f.lasers_size(), 1);
    EXPECT_EQ(sensor::LaserRanges(f.lasers(0)).size(), 1080u);
    EXPECT_LE(std::abs(f.lasers(0).time_unix_ns() - f.time_unix_ns()), 12'500'001);  // nearest sweep at 40 Hz
    EXPECT_EQ(f.pose().covariance_size(), 9);
    EXPECT_TRUE(f.has_true_pose());
  }
}

TEST(FrameBuilderTest, LocalisesWithinFiveCentimetres) {
  const PipelineRun run = BuildAll("room-1src", 30.0, false);
  ASSERT_GT(run.stats.frames, 250u);
  EXPECT_LT(run.stats.rms_position(), 0.05);
  EXPECT_LT(RadToDeg(run.stats.rms_heading()), 1.0);
  EXPECT_LT(run.stats.rms_position(), 0.5 * run.stats.rms_odometry());  // the odometry alone drifts
}

TEST(FrameBuilderTest, RecoversFromAnOffStartingGuess) {
  FrameBuilderOptions options;
  options.initial_guess = Pose2{1.0 + 0.5, 1.0, DegToRad(10)};  // room-1src starts at (1, 1, 0)
  options.score_after_s = 5.0;
  const PipelineRun run = BuildAll("room-1src", 20.0, false, options);
  ASSERT_GT(run.stats.frames, 100u);
  EXPECT_LT(run.stats.max_position, 0.1);
  EXPECT_LT(run.stats.rms_position(), 0.05);
}

TEST(FrameBuilderTest, BadProcessingIsAnErrorNamingTheField) {
  sim::SimulatorOptions sim_options;
  sim_options.duration_s = 0.1;
  auto source = sim::OpenSimulation("robot_agent/scenarios/room-1src.json", sim_options);
  ASSERT_TRUE(source.ok());
  FrameBuilderOptions options;
  options.processing = (*source)->setup().processing;
  options.processing->azimuths = 1;
  EXPECT_EQ(FrameBuilder::Create((*source)->setup(), options).message(),
            "processing: azimuths: expected an integer in [4, 36000], got 1");
  options.processing->azimuths = 360;
  options.processing->methods = {};
  EXPECT_EQ(FrameBuilder::Create((*source)->setup(), options).message(),
            "processing: methods: expected at least one of srp, srp_phat, music");
  options = {};
  options.localization.particles = 3;
  EXPECT_EQ(FrameBuilder::Create((*source)->setup(), options).message(),
            "localisation: particles: expected an integer in [10, 1000000], got 3");
}

}  // namespace
}  // namespace sonomap::frames
