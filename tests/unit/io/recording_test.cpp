#include "robot_agent/io/recording.h"

#include <gtest/gtest.h>

#include "tests/test_dir.h"

#include <filesystem>
#include <functional>
#include <fstream>
#include <sstream>

#include "robot_agent/io/recording_source.h"
#include "robot_agent/sim/simulated_source.h"

namespace sonomap::io {
namespace {

namespace fs = std::filesystem;

class RecordingTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::sonomap::testing::FreshTestDir("rec");
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Simulates 0.5 s of room7x4-mixed into dir_ through the SensorSource
  // seam; returns what was written.
  void Record(std::vector<float>* audio = nullptr, std::vector<sensor::TimedPose>* truth = nullptr) {
    sim::SimulatorOptions options;
    options.duration_s = 0.5;
    auto source = sim::OpenSimulation("robot_agent/scenarios/room7x4-mixed.json", options);
    ASSERT_TRUE(source.ok()) << source.message();
    start_time_ = (*source)->setup().start_time;
    auto writer = RecordingWriter::Create(dir_.string(), (*source)->setup(), /*replace_existing=*/true);
    ASSERT_TRUE(writer.ok()) << writer.message();
    seams::SensorChunk chunk;
    while (true) {
      auto more = (*source)->Next(chunk);
      ASSERT_TRUE(more.ok()) << more.message();
      if (!*more) break;
      ASSERT_TRUE((*writer)->Write(chunk).ok());
      if (audio) audio->insert(audio->end(), chunk.audio.begin(), chunk.audio.end());
      if (truth) truth->insert(truth->end(), chunk.ground_truth.begin(), chunk.ground_truth.end());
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
  Time start_time_;
};

TEST_F(RecordingTest, RoundTrip) {
  std::vector<float> audio;
  std::vector<sensor::TimedPose> truth;
  Record(&audio, &truth);
  auto reader = RecordingReader::Open(dir_.string());
  ASSERT_TRUE(reader.ok()) << reader.message();
  const auto& r = **reader;
  EXPECT_EQ(r.setup().name, "room7x4-mixed");
  EXPECT_EQ(r.channels(), 7u);
  EXPECT_DOUBLE_EQ(r.setup().array.sample_rate_hz, 16000);
  EXPECT_EQ(r.audio_frames(), 8000);
  EXPECT_EQ(r.setup().start_time, start_time_);
  std::vector<float> back(audio.size());
  auto read = (*reader)->ReadAudio(back.data(), 8000);
  ASSERT_TRUE(read.ok()) << read.message();
  EXPECT_EQ(*read, 8000u);
  EXPECT_EQ(back, audio);  // float32 WAV: bit for bit
  ASSERT_EQ(r.ground_truth().size(), truth.size());
  EXPECT_EQ(r.ground_truth().back().pose.x, truth.back().pose.x);  // shortest round-trip text
  EXPECT_EQ(r.ground_truth().back().time, truth.back().time);        // to the nanosecond
  EXPECT_EQ(r.laser_scan_count(0), 20u);  // 40 Hz for 0.5 s
  Time t;
  std::vector<float> ranges;
  auto sweep = (*reader)->ReadLaser(0, t, ranges);
  ASSERT_TRUE(sweep.ok() && *sweep);
  EXPECT_EQ(ranges.size(), 1080u);
  EXPECT_EQ(r.setup().map.width(), 160);
  // The scenario says "method": "music": music first, then the other default.
  EXPECT_EQ(sensor::MethodNames(r.setup().processing.methods), "music,srp");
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
  std::string header = "t";
  for (int i = 0; i < 1080; ++i) header += ",r" + std::to_string(i);
  Write("laser_front.csv", header + "\n0.0,1.0\n");
  EXPECT_NE(OpenError().find("laser_front.csv: line 2: expected 1081 columns, got 2"), std::string::npos) << OpenError();
  Record();
  Write("laser_front.csv", "t,r0\n0.0,1.0\n");
  EXPECT_NE(OpenError().find("laser_front.csv: line 1: the header has 2 names; expected t and 1080 ranges (meta.json's rays)"),
            std::string::npos)
      << OpenError();
  Record();
  Write("laser_front.csv", header + "\n");
  EXPECT_NE(OpenError().find("laser_front.csv: no sweeps (a header only)"), std::string::npos) << OpenError();
  Record();
  Write("meta.json", "{\"format\": \"something-else\"}");
  EXPECT_NE(OpenError().find("meta.json: format: expected \"sonomap-recording/1\""), std::string::npos);
}

// A recording checked on open and then cut short (a copy still running, a
// full disk) ends the replay with an error that names the file, instead of
// reading as a shorter session.
TEST_F(RecordingTest, AFileCutShortAfterItWasCheckedIsAnError) {
  const auto replay_error = [&](const std::function<void()>& damage) -> std::string {
    auto source = OpenRecording(dir_.string());
    if (!source.ok()) return "open: " + source.message();
    damage();
    seams::SensorChunk chunk;
    while (true) {
      auto more = (*source)->Next(chunk);
      if (!more.ok()) return more.message();
      if (!*more) return "";
    }
  };
  Record();
  const auto wav_bytes = fs::file_size(dir_ / "audio.wav");
  std::string error = replay_error([&] { fs::resize_file(dir_ / "audio.wav", wav_bytes / 2); });
  EXPECT_NE(error.find("audio.wav: ends at frame "), std::string::npos) << error;
  EXPECT_NE(error.find(" of the 8000 its header declared"), std::string::npos) << error;
  Record();
  const std::string laser = Read("laser_front.csv");
  error = replay_error([&] { Write("laser_front.csv", laser.substr(0, laser.find('\n', laser.size() / 2) + 1)); });
  EXPECT_NE(error.find("laser_front.csv: ends after "), std::string::npos) << error;
  EXPECT_NE(error.find(" of its 20 sweeps"), std::string::npos) << error;
  Record();
  error = replay_error([] {});
  EXPECT_EQ(error, "");  // undamaged, it replays to its end
}

// meta.json is read with the scenarios' field-path reader: a wrong type, an
// unknown value or a file name that is not the one written is one line
// naming the field and the value (never an exception).
TEST_F(RecordingTest, BadMetaFieldsAreNamed) {
  const auto with = [&](const std::string& from, const std::string& to) {
    Record();
    std::string meta = Read("meta.json");
    const auto at = meta.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    meta.replace(at, from.size(), to);
    Write("meta.json", meta);
  };
  with("\"start_pose\":[", "\"start_pose\":\"x\",\"unused\":[");
  EXPECT_NE(OpenError().find("meta.json: "), std::string::npos) << OpenError();
  with("\"methods\":[\"music\",\"srp\"]", "\"methods\":[\"musik\"]");
  EXPECT_NE(OpenError().find("meta.json: processing.methods[0]: expected srp, srp_phat or music, got \"musik\""),
            std::string::npos) << OpenError();
  with("\"band_hz\":[", "\"band_hz\":[\"low\",");
  EXPECT_NE(OpenError().find("meta.json: processing.band_hz: expected 2 numbers"), std::string::npos) << OpenError();
  with("\"seed\":1,", "\"seed\":-1,");
  EXPECT_NE(OpenError().find("meta.json: seed: expected an integer in [0, "), std::string::npos) << OpenError();
  with("\"file\":\"laser_front.csv\"", "\"file\":\"other.csv\"");
  EXPECT_NE(OpenError().find("meta.json: lasers[0].file: expected \"laser_front.csv\""), std::string::npos) << OpenError();
  with("\"rays\":1080", "\"rays\":\"many\"");
  EXPECT_NE(OpenError().find("meta.json: lasers[0].rays: expected an integer in [1, 100000], got \"many\""),
            std::string::npos) << OpenError();
}

}  // namespace
}  // namespace sonomap::io
