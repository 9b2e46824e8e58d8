#include "robot_agent/io/recording.h"

#include <gtest/gtest.h>

#include "tests/test_dir.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "robot_agent/sim/simulator.h"

namespace sonomap::io {
namespace {

namespace fs = std::filesystem;

class RecordingTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::sonomap::testing::FreshTestDir("rec");
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Simulates 0.5 s of room7x4-mixed into dir_; returns what was written.
  void Record(std::vector<float>* audio = nullptr, std::vector<TimedPose>* truth = nullptr) {
    auto scenario = sim::LoadScenario("robot_agent/scenarios/room7x4-mixed.json");
    ASSERT_TRUE(scenario.ok()) << scenario.message();
    sim::SimulatorOptions options;
    options.duration_s = 0.5;
    auto sim = sim::Simulator::Create(*scenario, options);
    ASSERT_TRUE(sim.ok());
    RecordingMeta meta;
    meta.scenario = scenario->name;
    meta.fs = scenario->robot.array.fs;
    meta.microphones = scenario->robot.array.positions;
    meta.lasers = scenario->robot.lasers;
    meta.start_time = FromUnixNanos(1'700'000'000'000'000'000);
    meta.processing = scenario->processing;
    auto writer = RecordingWriter::Create(dir_.string(), meta, (*sim)->world().prior_map());
    ASSERT_TRUE(writer.ok()) << writer.message();
    sim::SimBlock block;
    while ((*sim)->Next(block)) {
      ASSERT_TRUE((*writer)->WriteAudio(block.audio.data(), block.samples).ok());
      ASSERT_TRUE((*writer)->WriteGroundTruth({block.truth.t_s, block.truth.pose}).ok());
      ASSERT_TRUE((*writer)->WriteOdometry({block.odometry.t_s, block.odometry.pose}).ok());
      for (const auto& s : block.sweeps) ASSERT_TRUE((*writer)->WriteLaser(0, {s.t_s, s.ranges}).ok());
      if (audio) audio->insert(audio->end(), block.audio.begin(), block.audio.end());
      if (truth) truth->push_back({block.truth.t_s, block.truth.pose});
    }
    ASSERT_TRUE((*writer)->Close().ok());
  }

  std::string Read(const std::string& name) {
    std::ifstream f(dir_ / name);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
  }
  void Write(const std::string& name, const std::string& text) { std::ofstream(dir_ / name) << text; }
  std::string OpenError() {
    auto r = RecordingReader::Open(dir_.string());
    return r.ok() ? "(no error)" : r.message();
  }

  fs::path dir_;
};

TEST_F(RecordingTest, RoundTrip) {
  std::vector<float> audio;
  std::vector<TimedPose> truth;
  Record(&audio, &truth);
  auto reader = RecordingReader::Open(dir_.string());
  ASSERT_TRUE(reader.ok()) << reader.message();
  const auto& r = **reader;
  EXPECT_EQ(r.meta().scenario, "room7x4-mixed");
  EXPECT_EQ(r.channels(), 7u);
  EXPECT_DOUBLE_EQ(r.meta().fs, 16000);
  EXPECT_EQ(r.audio_frames(), 8000);
  EXPECT_EQ(ToUnixNanos(r.meta().start_time), 1'700'000'000'000'000'000);
  std::vector<float> back(audio.size());
  EXPECT_EQ((*reader)->ReadAudio(back.data(), 8000), 8000u);
  EXPECT_EQ(back, audio);  // float32 WAV: bit for bit
  ASSERT_EQ(r.ground_truth().size(), truth.size());
  EXPECT_NEAR(r.ground_truth().back().pose.x, truth.back().pose.x, 1e-6);
  EXPECT_EQ(r.laser_scan_count(0), 20u);  // 40 Hz for 0.5 s
  TimedRanges scan;
  ASSERT_TRUE((*reader)->ReadLaser(0, scan));
  EXPECT_EQ(scan.ranges.size(), 1080u);
  EXPECT_EQ(r.map().width(), 160);
  EXPECT_EQ(r.meta().processing.method, "music");
}

TEST_F(RecordingTest, MissingFilesAreNamed) {
  Record();
  fs::remove(dir_ / "odometry.csv");
  EXPECT_NE(OpenError().find("odometry.csv: missing"), std::string::npos) << OpenError();
  Record();
  fs::remove(dir_ / "map.pgm");
  EXPECT_NE(OpenError().find("image: file not found"), std::string::npos) << OpenError();
  Record();
  fs::remove(dir_ / "audio.wav");
  EXPECT_NE(OpenError().find("audio.wav: missing"), std::string::npos);
}

TEST_F(RecordingTest, ChannelCountMustMatchGeometry) {
  Record();
  std::string meta = Read("meta.json");
  // Drop the last microphone position.
  const auto end = meta.find("]]", meta.find("\"microphones\""));
  const auto last = meta.rfind(",[", end);
  meta = meta.substr(0, last) + meta.substr(end + 1);
  const auto channels = meta.find("\"channels\":7");
  ASSERT_NE(channels, std::string::npos);
  meta.replace(channels, 12, "\"channels\":6");
  Write("meta.json", meta);
  EXPECT_NE(OpenError().find("audio.wav: 7 channels, but meta.json has 6 microphones"), std::string::npos) << OpenError();
}

TEST_F(RecordingTest, NonMonotonicTimestampsAreNamedWithTheLine) {
  Record();
  std::string odom = Read("odometry.csv");
  // Swap rows 2 and 3 (lines 3 and 4 of the file).
  std::vector<std::string> lines;
  std::stringstream s(odom);
  for (std::string line; std::getline(s, line);) lines.push_back(line);
  std::swap(lines[2], lines[3]);
  std::string out;
  for (const auto& l : lines) out += l + "\n";
  Write("odometry.csv", out);
  EXPECT_NE(OpenError().find("odometry.csv: line 4: t = 0.010000 is not after the previous row's 0.020000"),
            std::string::npos)
      << OpenError();
}

TEST_F(RecordingTest, MalformedRowsAreNamed) {
  Record();
  Write("ground_truth.csv", "t,x,y,theta\n0.0,1.0,abc,0.0\n");
  EXPECT_NE(OpenError().find("ground_truth.csv: line 2: column y: expected a number, got \"abc\""), std::string::npos)
      << OpenError();
  Record();
  Write("laser_front.csv", "t,r0\n0.0,1.0\n");
  EXPECT_NE(OpenError().find("laser_front.csv: line 2: expected 1081 columns, got 2"), std::string::npos) << OpenError();
  Record();
  Write("meta.json", "{\"format\": \"something-else\"}");
  EXPECT_NE(OpenError().find("meta.json: format: expected \"sonomap-recording/1\""), std::string::npos);
}

}  // namespace
}  // namespace sonomap::io
