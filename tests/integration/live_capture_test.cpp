// `sonomap-agent live` through the real ALSA capture path, with no sound
// card: ALSA's file plugin over its null PCM plays a recording's samples into
// the capture stream (an ALSA configuration written for the test, through
// ALSA_CONFIG_PATH). The frames' audio scans must equal a replay's of the
// same recording, sample for sample.

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "common/time.h"
#include "wire/frame_file.h"
#include "robot_agent/io/recording.h"
#include "tests/read_frames.h"
#include "tests/run_command.h"
#include "tests/test_dir.h"
#include "wire/sensor_conversions.h"

namespace {

namespace fs = std::filesystem;
using sonomap::testing::ReadFrames;
using sonomap::testing::RunCommand;

constexpr double kFullScalePa = 20;

// Two scans' powers, in whichever form they travel, to 1e-4 of the power
// (Pa -> full scale -> Pa in float) and one step of the compact form
// (0.001 dB: 2.3e-4 of the power).
void ExpectSamePowers(const sonomap::v1::AudioScan& a, const sonomap::v1::AudioScan& b, const std::string& where) {
  const std::vector<float> pa = sonomap::sensor::ScanPowers(a), pb = sonomap::sensor::ScanPowers(b);
  ASSERT_EQ(pa.size(), pb.size()) << where;
  ASSERT_FALSE(pa.empty()) << where;
  for (size_t k = 0; k < pa.size(); ++k)
    ASSERT_NEAR(pa[k], pb[k], 3.4e-4 * std::abs(pb[k]) + 1e-12) << where << " azimuth " << k;
}

class LiveCaptureTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = sonomap::testing::FreshTestDir("live-capture"); }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  std::string Agent(const std::string& args) const {
    return "ALSA_CONFIG_PATH=" + Path("alsa.conf") + " " + SONOMAP_AGENT + " " + args;
  }

  // A recording, its samples at full scale as raw float, its array as an
  // array file, and ALSA PCMs that capture them: sonomap_test with every
  // channel, sonomap_two with two, sonomap_16k at 16 kHz only (ALSA's plug
  // over null at a fixed rate, with resampling off).
  void Prepare(const std::string& scenario, double seconds) {
    const auto rec = RunCommand(std::string(SONOMAP_AGENT) + " record --quiet --seed 3 --duration " + std::to_string(seconds) +
                                " --scenario " + scenario + " --out " + Path("rec"));
    ASSERT_EQ(rec.code, 0) << rec.text;
    auto reader = sonomap::io::RecordingReader::Open(Path("rec"));
    ASSERT_TRUE(reader.ok()) << reader.message();
    const auto& setup = (*reader)->setup();
    channels_ = setup.array.channels();
    std::vector<float> block(4800 * channels_);
    std::ofstream raw(Path("in.raw"), std::ios::binary);
    while (true) {
      auto got = (*reader)->ReadAudio(block.data(), 4800);
      ASSERT_TRUE(got.ok()) << got.message();
      if (*got == 0) break;
      for (size_t i = 0; i < *got * channels_; ++i) block[i] = static_cast<float>(block[i] / kFullScalePa);
      raw.write(reinterpret_cast<const char*>(block.data()), static_cast<std::streamsize>(*got * channels_ * sizeof(float)));
    }
    raw.close();
    std::ofstream array(Path("array.json"));
    array << "{\"format\": \"sonomap-array/1\", \"name\": \"test\", \"fs\": " << setup.array.sample_rate_hz
          << ", \"full_scale_pa\": " << kFullScalePa << ", \"microphones\": [";
    for (size_t i = 0; i < channels_; ++i) {
      const auto& m = setup.array.microphones[i];
      char buf[96];
      std::snprintf(buf, sizeof buf, "%s[%.17g, %.17g, %.17g]", i ? ", " : "", m.x(), m.y(), m.z());
      array << buf;
    }
    array << "]}\n";
    start_pose_ = std::to_string(setup.start_pose.x) + "," + std::to_string(setup.start_pose.y) + ",0";
    std::ofstream conf(Path("alsa.conf"));
    conf << "</usr/share/alsa/alsa.conf>\n"
         << "pcm.sonomap_test { type file slave.pcm \"null\" file \"/dev/null\" infile \"" << Path("in.raw")
         << "\" format \"raw\" }\n"
         << "pcm.sonomap_two { type multi slaves.a.pcm \"null\" slaves.a.channels 2\n"
         << "  bindings.0 { slave a channel 0 } bindings.1 { slave a channel 1 } }\n"
         << "pcm.sonomap_16k { type plug slave { pcm \"null\" rate 16000 } }\n";
  }

  fs::path dir_;
  size_t channels_ = 0;
  std::string start_pose_;
};

TEST_F(LiveCaptureTest, AlsaCaptureGivesTheScansOfAReplaySampleForSample) {
  ASSERT_NO_FATAL_FAILURE(Prepare("robot_agent/scenarios/room-1src.json", 3));
  const auto live = RunCommand(Agent("live --quiet --audio alsa:sonomap_test --array " + Path("array.json") + " --map " +
                                     Path("rec/map.yaml") + " --pose " + start_pose_ + " --duration 3 --out " +
                                     Path("live.frames")));
  ASSERT_EQ(live.code, 0) << live.text;
  EXPECT_NE(live.text.find("capture: 0 overruns, 0 disconnects, 0 gaps"), std::string::npos) << live.text;
  // The file plugin is not paced: the source says so and times by the count.
  EXPECT_NE(live.text.find("not real time"), std::string::npos) << live.text;
  const auto replay = RunCommand(std::string(SONOMAP_AGENT) + " replay --quiet --recording " + Path("rec") + " --out " +
                                 Path("replay.frames"));
  ASSERT_EQ(replay.code, 0) << replay.text;

  const auto a = ReadFrames(Path("live.frames"));
  const auto b = ReadFrames(Path("replay.frames"));
  ASSERT_EQ(a.size(), b.size());
  ASSERT_GE(a.size(), 30u);  // Hello, 28+ frames, EndSession
  const int64_t a0 = a.front().hello().started_at_unix_ns(), b0 = b.front().hello().started_at_unix_ns();
  EXPECT_EQ(a.front().hello().array().microphones_size(), static_cast<int>(channels_));
  for (size_t i = 1; i + 1 < a.size(); ++i) {
    const auto& fa = a[i].frame();
    const auto& fb = b[i].frame();
    EXPECT_EQ(fa.time_unix_ns() - a0, fb.time_unix_ns() - b0) << "frame " << i;
    ASSERT_EQ(fa.audio_scans_size(), fb.audio_scans_size());
    for (int s = 0; s < fa.audio_scans_size(); ++s) {
      auto sa = fa.audio_scans(s), sb = fb.audio_scans(s);
      EXPECT_EQ(sa.window_start_unix_ns() - a0, sb.window_start_unix_ns() - b0);
      sa.clear_window_start_unix_ns();
      sa.clear_window_end_unix_ns();
      sb.clear_window_start_unix_ns();
      sb.clear_window_end_unix_ns();
      // Pa -> full scale -> Pa in float rounds the last bit of some samples:
      // the scans agree to that rounding, their peaks to the azimuth.
      ExpectSamePowers(sa, sb, "frame " + std::to_string(i) + " scan " + std::to_string(s));
      ASSERT_EQ(sa.peaks_size(), sb.peaks_size()) << "frame " << i;
      for (int k = 0; k < sa.peaks_size(); ++k) EXPECT_NEAR(sa.peaks(k).azimuth(), sb.peaks(k).azimuth(), 1e-3);
    }
  }
}

// `ros --audio alsa:DEVICE`: the array on this machine's sound card, the
// lasers and odometry from the ROS node's stream (here written from the
// recording, stamped from now, as the node would forward them). The audio
// scans are the replay's; the frames carry the stream's sweeps.
TEST_F(LiveCaptureTest, AlsaAudioWithTheRosStreamsLasersAndOdometry) {
  ASSERT_NO_FATAL_FAILURE(Prepare("robot_agent/scenarios/room-1src.json", 3));
  auto reader = sonomap::io::RecordingReader::Open(Path("rec"));
  ASSERT_TRUE(reader.ok()) << reader.message();
  const int64_t offset_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                                std::chrono::system_clock::now().time_since_epoch()).count() -
                            sonomap::ToUnixNanos((*reader)->setup().start_time);
  const auto stream = RunCommand("/usr/bin/python3 tests/integration/recording_to_bag.py " + Path("rec") + " " +
                                 Path("lasers.stream") + " --stream --no-audio --offset-ns " + std::to_string(offset_ns));
  ASSERT_EQ(stream.code, 0) << stream.text;
  const auto ros = RunCommand(Agent("ros --quiet --audio alsa:sonomap_test --input " + Path("lasers.stream") + " --array " +
                                    Path("array.json") + " --map " + Path("rec/map.yaml") + " --start-pose " + start_pose_ +
                                    " --scan /scan_front,/scan_back --odom /odom --out " + Path("ros.frames")));
  ASSERT_EQ(ros.code, 0) << ros.text;
  EXPECT_NE(ros.text.find("capture: 0 overruns, 0 disconnects, 0 gaps"), std::string::npos) << ros.text;
  const auto replay = RunCommand(std::string(SONOMAP_AGENT) + " replay --quiet --recording " + Path("rec") + " --out " +
                                 Path("replay.frames"));
  ASSERT_EQ(replay.code, 0) << replay.text;
  const auto a = ReadFrames(Path("ros.frames"));
  const auto b = ReadFrames(Path("replay.frames"));
  ASSERT_GE(a.size(), 20u);
  ASSERT_LE(a.size(), b.size());  // the run ends with the stream: no later than the audio
  EXPECT_EQ(a.front().hello().lasers_size(), 2);
  const int64_t a0 = a.front().hello().started_at_unix_ns(), b0 = b.front().hello().started_at_unix_ns();
  size_t with_lasers = 0;
  for (size_t i = 1; i + 1 < a.size(); ++i) {
    if (!a[i].has_frame()) continue;
    const auto& fa = a[i].frame();
    const auto& fb = b[i].frame();
    ASSERT_EQ(fa.time_unix_ns() - a0, fb.time_unix_ns() - b0) << "frame " << i;
    if (fa.lasers_size() > 0) ++with_lasers;
    ASSERT_EQ(fa.audio_scans_size(), fb.audio_scans_size());
    for (int s = 0; s < fa.audio_scans_size(); ++s) {
      const auto& sa = fa.audio_scans(s);
      const auto& sb = fb.audio_scans(s);
      ExpectSamePowers(sa, sb, "frame " + std::to_string(i) + " scan " + std::to_string(s));
    }
  }
  EXPECT_GE(with_lasers, (a.size() - 2) / 2) << "frames with the stream's sweeps";
}

TEST_F(LiveCaptureTest, ADeviceThatDoesNotFitTheArrayIsOneClearLine) {
  ASSERT_NO_FATAL_FAILURE(Prepare("robot_agent/scenarios/room-1src.json", 1));
  const std::string common = " --array " + Path("array.json") + " --map " + Path("rec/map.yaml") + " --duration 1";
  auto out = RunCommand(Agent("live --quiet --audio alsa:sonomap_two" + common));
  EXPECT_EQ(out.code, 1);
  EXPECT_EQ(out.text, "sonomap-agent live: alsa: sonomap_two: the array file asks for " + std::to_string(channels_) +
                          " channels, and the device offers 2 channels (is --array the right file, or the device the "
                          "array's?)\n");
  // A device at another rate: refused, not resampled (a resampler's delay and
  // filter would shift the channels' phases the DoA reads).
  out = RunCommand(Agent("live --quiet --audio alsa:sonomap_16k" + common));
  EXPECT_EQ(out.code, 1);
  EXPECT_EQ(out.text, "sonomap-agent live: alsa: sonomap_16k: the array is sampled at 48000 Hz, and the device offers 16000 Hz "
                      "without resampling\n");
  out = RunCommand(Agent("live --quiet --audio alsa:no_such_pcm" + common));
  EXPECT_EQ(out.code, 1);
  EXPECT_EQ(out.text, "sonomap-agent live: alsa: no_such_pcm: cannot open it for capture: No such file or directory\n");
  out = RunCommand(Agent("live --quiet --audio pulse:default" + common));
  EXPECT_EQ(out.code, 1);
  EXPECT_NE(out.text.find("--audio: expected alsa:DEVICE"), std::string::npos) << out.text;
  out = RunCommand(Agent("live --quiet --audio alsa:sonomap_test --array " + Path("array.json") + " --duration 1"));
  EXPECT_EQ(out.code, 2);
  EXPECT_NE(out.text.find("--map FILE.yaml is required"), std::string::npos) << out.text;
}

}  // namespace
