// Live capture without a sound card: the sample clock against a simulated
// crystal, and the live source through the frame builder on a capture device
// scripted to overrun and to vanish (which no ALSA plugin here can do; the
// real ALSA path is tests/integration/live_capture_test.cpp).

#include <gtest/gtest.h>

#include <cmath>
#include <deque>
#include <random>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "robot_agent/capture/array_file.h"
#include "robot_agent/capture/live_source.h"
#include "robot_agent/capture/sample_clock.h"
#include "robot_agent/frames/frame_builder.h"
#include "robot_agent/sim/scenario.h"

namespace sonomap::capture {
namespace {

const Time kEpoch = FromUnixNanos(1'790'000'000'000'000'000);

// A crystal `ppm` fast whose drift changes by `ppm_per_hour`, read every 10 ms
// with the timestamps ALSA gives: the hardware pointer's time, jittered by
// up to `jitter_s`. Returns the worst error of TimeOf over the run, after the
// first `settle_s`.
double WorstClockError(double ppm, double ppm_per_hour, double hours, double jitter_s, double settle_s,
                       double* last_drift_ppm) {
  const double fs = 48000;
  SampleClock clock(fs);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-jitter_s, jitter_s);
  double true_t = 0, worst = 0;
  uint64_t n = 0;
  const double end = hours * 3600;
  while (true_t < end) {
    const double drift = (ppm + ppm_per_hour * true_t / 3600) * 1e-6;
    const uint64_t step = 480;
    true_t += static_cast<double>(step) / (fs * (1 + drift));
    n += step;
    clock.Observe(n, kEpoch + FromSeconds(true_t + jitter(rng)));
    if (true_t >= settle_s) worst = std::max(worst, std::abs(ToSeconds(clock.TimeOf(n) - (kEpoch + FromSeconds(true_t)))));
  }
  *last_drift_ppm = clock.drift_ppm();
  return worst;
}

TEST(SampleClockTest, FollowsACrystalThatDriftsForAnHour) {
  double drift = 0;
  // 80 ppm fast is 0.29 s an hour by the count; the fit keeps within 1 ms.
  EXPECT_LT(WorstClockError(80, 0, 1, 0.002, 10, &drift), 0.001);
  EXPECT_NEAR(drift, 80, 2);
  // A card warming up: its drift goes from -50 to +50 ppm over the hour.
  EXPECT_LT(WorstClockError(-50, 100, 1, 0.002, 10, &drift), 0.001);
  // The drift read at the end lags the card by about half the memory (1.7 ppm)
  // and the jitter adds about one: the times, which matter, stay within 1 ms.
  EXPECT_NEAR(drift, 50, 5);
}

TEST(SampleClockTest, AFileIsTimedByItsCount) {
  SampleClock clock(16000);
  // 2 s of samples within 20 ms of the system clock: not real time.
  for (uint64_t n = 160; n <= 32000; n += 160) clock.Observe(n, kEpoch + FromSeconds(1e-5 * static_cast<double>(n / 160)));
  EXPECT_FALSE(clock.real_time());
  EXPECT_EQ(clock.TimeOf(16160) - clock.TimeOf(160), FromSeconds(1.0));
}

TEST(SampleClockTest, ARestartKeepsTheRateItFound) {
  SampleClock clock(48000);
  const double rate = 48000 * (1 + 100e-6);
  for (uint64_t n = 480; n <= 480000; n += 480) clock.Observe(n, kEpoch + FromSeconds(static_cast<double>(n) / rate));
  EXPECT_NEAR(clock.drift_ppm(), 100, 0.5);
  // 0.5 s lost; the count goes on from 480000 at the new time.
  const Time resumed = kEpoch + FromSeconds(480000 / rate + 0.5);
  clock.Restart(480000, resumed);
  EXPECT_NEAR(clock.drift_ppm(), 100, 0.5);
  EXPECT_NEAR(ToSeconds(clock.TimeOf(480000 + 4800) - resumed), 4800 / rate, 1e-6);
}

// A 4-microphone device whose every sample says which true sample and which
// channel it is, so that a shift or a lost sample shows.
constexpr int kChannels = 4;
constexpr double kFs = 16000;
float Code(uint64_t true_sample, int channel) {
  return static_cast<float>(static_cast<double>((true_sample % 8192) * kChannels + static_cast<uint64_t>(channel)) / 65536.0);
}

struct Script {
  uint64_t true_sample = 0;   // the next sample the microphones make
  int reads = 0;
  int overrun_at = -1;        // this read loses 0.3 s first
  int gone_at = -1;           // this read fails
  int failed_opens = 0;       // opens to fail while gone
  double gone_s = 1.0;        // true time the device is away
};

class ScriptedDevice : public CaptureDevice {
 public:
  explicit ScriptedDevice(Script* script) : script_(script) {}
  Result<CaptureRead> Read(float* interleaved, size_t frames) override {
    CaptureRead read;
    const int index = script_->reads++;
    if (index == script_->gone_at) {
      script_->true_sample += static_cast<uint64_t>(script_->gone_s * kFs);
      return Status::Error("scripted: No such device");
    }
    if (index == script_->overrun_at) {
      script_->true_sample += static_cast<uint64_t>(0.3 * kFs);
      read.overrun = true;
      captured_ = 0;
    }
    for (size_t i = 0; i < frames; ++i, ++script_->true_sample)
      for (int c = 0; c < kChannels; ++c) interleaved[i * kChannels + static_cast<size_t>(c)] = Code(script_->true_sample, c);
    read.frames = frames;
    captured_ += frames;
    read.captured = captured_;
    read.at = kEpoch + FromSeconds(static_cast<double>(script_->true_sample) / kFs);
    return read;
  }

 private:
  Script* script_;
  uint64_t captured_ = 0;
};

LiveOptions Options(std::vector<std::string>* log) {
  LiveOptions o;
  o.device_label = "scripted";
  for (int c = 0; c < kChannels; ++c) {
    const double a = 2 * M_PI * c / kChannels;
    o.array.microphones.emplace_back(0.05 * std::cos(a), 0.05 * std::sin(a), 0.3);
  }
  o.array.sample_rate_hz = kFs;
  o.full_scale_pa = 1;
  o.processing.methods = {sensor::DoaMethod::kSrp};
  o.duration_s = 3;
  o.reopen_interval_s = 0.01;
  o.log = [log](const std::string& line) { log->push_back(line); };
  return o;
}

TEST(LiveSourceTest, OverrunsAndALostDeviceLeaveGapsButNeverShiftChannels) {
  Script script;
  script.overrun_at = 50;
  script.gone_at = 150;
  script.failed_opens = 2;
  std::vector<std::string> log;
  int opens = 0;
  auto source = LiveSource::Open(Options(&log), [&]() -> Result<std::unique_ptr<CaptureDevice>> {
    if (opens++ > 0 && script.failed_opens-- > 0) return Status::Error("scripted: not there");
    return std::unique_ptr<CaptureDevice>(new ScriptedDevice(&script));
  });
  ASSERT_TRUE(source.ok()) << source.message();

  seams::SensorChunk chunk;
  uint64_t delivered = 0;
  std::optional<uint64_t> previous_true;  // true index of the last sample handed out
  std::optional<Time> previous_end;
  std::vector<double> gaps_s;
  while (true) {
    auto more = (*source)->Next(chunk);
    ASSERT_TRUE(more.ok()) << more.message();
    if (!*more) break;
    ASSERT_EQ(chunk.audio.size(), chunk.samples * kChannels);
    for (size_t i = 0; i < chunk.samples; ++i) {
      const auto code = static_cast<uint64_t>(std::lround(chunk.audio[i * kChannels] * 65536.0));
      for (int c = 1; c < kChannels; ++c)
        ASSERT_EQ(std::lround(chunk.audio[i * kChannels + static_cast<size_t>(c)] * 65536.0), static_cast<long>(code + static_cast<uint64_t>(c)))
            << "channel " << c << " shifted at sample " << delivered + i;
      const uint64_t true_mod = code / kChannels;
      if (previous_true && !(i == 0 && chunk.gap_before)) {
        ASSERT_EQ(true_mod, (*previous_true + 1) % 8192) << "a sample lost without a gap, at " << delivered + i;
      }
      previous_true = true_mod;
    }
    if (chunk.gap_before) {
      ASSERT_TRUE(previous_end);
      gaps_s.push_back(ToSeconds(chunk.start - *previous_end));
    } else if (previous_end) {
      EXPECT_LT(std::abs(ToSeconds(chunk.start - *previous_end)), 1e-6);
    }
    delivered += chunk.samples;
    previous_end = chunk.start + FromSeconds(static_cast<double>(chunk.samples) / kFs);
  }
  EXPECT_EQ(delivered, static_cast<uint64_t>(3 * kFs));
  ASSERT_EQ(gaps_s.size(), 2u);
  EXPECT_NEAR(gaps_s[0], 0.3, 1e-4);  // the overrun's 0.3 s
  EXPECT_NEAR(gaps_s[1], 1.0, 1e-4);  // the second the device was away
  const LiveStats& stats = (*source)->stats();
  EXPECT_EQ(stats.overruns, 1u);
  EXPECT_EQ(stats.disconnects, 1u);
  EXPECT_EQ(stats.gaps, 2u);
  EXPECT_NEAR(stats.lost_s, 1.3, 1e-3);
  std::string all;
  for (const auto& l : log) all += l + "\n";
  EXPECT_NE(all.find("0.300 s of audio lost"), std::string::npos) << all;
  EXPECT_NE(all.find("scripted: No such device; waiting for the device to come back"), std::string::npos) << all;
  EXPECT_NE(all.find("scripted: back"), std::string::npos) << all;
}

TEST(LiveSourceTest, TheFramesSkipTheScansAcrossAGapAndKeepTheDevicesTime) {
  Script script;
  script.overrun_at = 120;  // 1.2 s in
  std::vector<std::string> log;
  auto source = LiveSource::Open(Options(&log), [&]() -> Result<std::unique_ptr<CaptureDevice>> {
    return std::unique_ptr<CaptureDevice>(new ScriptedDevice(&script));
  });
  ASSERT_TRUE(source.ok()) << source.message();
  auto builder = frames::FrameBuilder::Create((*source)->setup(), {});
  ASSERT_TRUE(builder.ok()) << builder.message();
  std::vector<sensor::Frame> frames;
  seams::SensorChunk chunk;
  while (true) {
    auto more = (*source)->Next(chunk);
    ASSERT_TRUE(more.ok());
    if (!*more) break;
    (*builder)->Push(chunk, frames);
  }
  (*builder)->Finish(frames);
  ASSERT_GE(frames.size(), 20u);
  EXPECT_GE((*builder)->gap_scans(), 1u);
  // The frames' times are the device's: a hole of the scan period plus the
  // 0.3 s lost, and nowhere else.
  const Time start = (*source)->setup().start_time;
  double largest = 0, at = 0;
  for (size_t i = 1; i < frames.size(); ++i) {
    const double step = ToSeconds(frames[i].time - frames[i - 1].time);
    EXPECT_GT(step, 0);
    if (step > largest) {
      largest = step;
      at = ToSeconds(frames[i].time - start);
    }
  }
  EXPECT_GT(largest, 0.3 + 0.09);
  EXPECT_NEAR(at, 1.2 + 0.3, 0.25);
  // Each scan's window is within the samples' own times.
  for (const auto& f : frames)
    for (const auto& a : f.audio_scans) EXPECT_LE(a.window_end - a.window_start, std::chrono::milliseconds(200));
}

std::string SourceDir() {
  const char* dir = std::getenv("SONOMAP_SOURCE_DIR");
  return dir ? dir : ".";
}

TEST(ArrayFileTest, EveryShippedArrayLoadsAndSaysWhichChannelIsWhich) {
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(SourceDir() + "/robot_agent/arrays")) {
    if (entry.path().extension() != ".json") continue;
    ++files;
    auto file = LoadArrayFile(entry.path().string());
    ASSERT_TRUE(file.ok()) << file.message();
    EXPECT_EQ(file->name + ".json", entry.path().filename().string());
    EXPECT_GT(file->channels.size(), 40u) << file->name << ": say which channel is which, and how it was checked";
    EXPECT_EQ(file->channel_map.size(), file->array.channels());
    EXPECT_GE(file->device_channels, static_cast<int>(file->array.channels()));
    // A band above the array's spatial aliasing frequency (c / 2d for its
    // closest microphones) puts grating lobes in every scan.
    double closest = 1e9;
    for (size_t i = 0; i < file->array.channels(); ++i)
      for (size_t j = i + 1; j < file->array.channels(); ++j)
        closest = std::min(closest, (file->array.microphones[i] - file->array.microphones[j]).head<2>().norm());
    if (file->name != "scenario-16-circle") {  // the scenarios' own processing, as every shipped world has it
      EXPECT_LE(file->processing.band_max_hz, 343.0 / (2 * closest)) << file->name;
    }
  }
  EXPECT_EQ(files, 5);
}

TEST(ArrayFileTest, TheScenarioCircleIsTheSimulatorsLayout) {
  auto file = LoadArrayFile(SourceDir() + "/robot_agent/arrays/scenario-16-circle.json");
  ASSERT_TRUE(file.ok()) << file.message();
  auto scenario = sim::LoadScenario(SourceDir() + "/robot_agent/scenarios/corridor-3src.json");
  ASSERT_TRUE(scenario.ok()) << scenario.message();
  const auto& sim_array = scenario->robot.array;
  ASSERT_EQ(file->array.channels(), sim_array.channels());
  EXPECT_EQ(file->array.sample_rate_hz, sim_array.sample_rate_hz);
  for (size_t i = 0; i < sim_array.channels(); ++i)
    EXPECT_LT((file->array.microphones[i] - sim_array.microphones[i]).norm(), 1e-4) << "microphone " << i;
}

TEST(ArrayFileTest, ErrorsNameTheFileAndTheField) {
  const std::string path = ::testing::TempDir() + "/bad-array.json";
  const auto error = [&](const std::string& text) {
    std::ofstream(path) << text;
    auto file = LoadArrayFile(path);
    return file.ok() ? std::string("ok") : file.message();
  };
  const std::string mics = R"("microphones": [[0.05, 0, 0], [0, 0.05, 0], [-0.05, 0, 0], [0, -0.05, 0]])";
  const std::string head = R"({"format": "sonomap-array/1", "fs": 16000, "full_scale_pa": 20, )";
  EXPECT_EQ(error(head + mics + "}"), "ok");
  EXPECT_NE(error(head + mics + R"(, "device_channels": 6})").find("channel_map: required when device_channels (6)"),
            std::string::npos);
  EXPECT_NE(error(head + mics + R"(, "device_channels": 6, "channel_map": [1, 2, 3, 3]})").find("channel_map[3]"),
            std::string::npos);
  EXPECT_NE(error(head + mics + R"(, "device_channels": 6, "channel_map": [1, 2, 3, 6]})").find("channel_map[3]"),
            std::string::npos);
  EXPECT_NE(error(R"({"format": "sonomap-array/1", "fs": 16000, "full_scale_pa": -1, )" + mics + "}").find("full_scale_pa"),
            std::string::npos);
  EXPECT_NE(error(head + mics + R"(, "processing": {"band_hz": [1000, 9000]}})").find("processing"), std::string::npos);
  EXPECT_EQ(error(R"({"format": "sonomap-array/2"})").rfind(path, 0), 0u);
}

}  // namespace
}  // namespace sonomap::capture
