// The acoustic simulation against analytic results.

#include <gtest/gtest.h>
#include <sndfile.h>

#include <filesystem>

#include "robot_agent/sim/acoustic_simulator.h"
#include "tests/unit/sim/sim_test_util.h"

namespace sonomap::sim {
namespace {

namespace json = boost::json;
namespace fs = std::filesystem;
using testing::Db;
using testing::FreeField;
using testing::Parse;
using testing::Rms;
using testing::Simulate;

// A WAV of summed unit sines (integer Hz, whole seconds, so it loops cleanly)
// or of a single click at sample 0.
std::string WriteWav(const std::string& name, double fs, const std::vector<double>& tones_hz, bool click = false) {
  const fs::path path = fs::temp_directory_path() / ("sonomap_test_" + std::to_string(::getpid()) + "_" + name);
  SF_INFO info{};
  info.samplerate = static_cast<int>(fs);
  info.channels = 1;
  info.format = SF_FORMAT_WAV | SF_FORMAT_FLOAT;
  SNDFILE* f = sf_open(path.c_str(), SFM_WRITE, &info);
  std::vector<float> x(static_cast<size_t>(fs), 0.0f);
  if (click) x[0] = 1.0f;
  for (size_t i = 0; i < x.size(); ++i)
    for (double hz : tones_hz) x[i] += static_cast<float>(std::sin(2 * M_PI * hz * static_cast<double>(i) / fs));
  sf_writef_float(f, x.data(), static_cast<sf_count_t>(x.size()));
  sf_close(f);
  return path.string();
}

// The size (sum) and time (first moment, samples) of one arrival of a click
// in x[from, to): both exact through a linear-phase, unit-DC-gain
// interpolator.
std::pair<double, double> Arrival(const std::vector<float>& x, size_t from, size_t to) {
  double sum = 0, first = 0;
  for (size_t i = from; i < to; ++i) {
    sum += x[i];
    first += static_cast<double>(i) * x[i];
  }
  return {sum, first / sum};
}

size_t FirstNonZero(const std::vector<float>& x) {
  size_t i = 0;
  while (i < x.size() && std::abs(x[i]) < 1e-12f) ++i;
  return i;
}

json::object& Source0(json::object& o) { return o["sources"].as_array()[0].as_object(); }
json::object& Robot(json::object& o) { return o["robot"].as_object(); }

// The exact distance from the source at (0, 0, 1) to a microphone.
double Distance(const Eigen::Vector3d& source, const Eigen::Vector3d& mic) { return (source - mic).norm(); }

TEST(AcousticsTest, InterMicrophoneDelaysMatchGeometry) {
  // A far source (20 m) and a 16-mic 0.31 m circular array: the phase of a
  // tone at each microphone gives its delay to a small fraction of a sample.
  json::object o = FreeField();
  o["world"].as_object()["bounds"] = json::parse("[[-30, -30], [30, 30]]");
  const double fs = 48000;
  for (const double azimuth_deg : {0.0, 37.0, 135.0, 250.0}) {
    const Eigen::Vector2d src = 20.0 * Eigen::Vector2d(std::cos(DegToRad(azimuth_deg)), std::sin(DegToRad(azimuth_deg)));
    Source0(o)["position"] = json::array{src.x(), src.y()};
    Source0(o)["signal"] = json::object{{"wav", WriteWav("tones.wav", fs, {1000, 3000})}};
    Robot(o)["start"] = json::array{0, 0, 0};
    Robot(o)["path"] = json::parse("[[0, 0]]");
    Robot(o)["array"] = json::parse(R"({"type": "circular", "mics": 16, "diameter": 0.31, "height": 1.0, "fs": 48000})");
    o["duration_s"] = 0.5;
    const Scenario s = Parse(o);
    const auto audio = Simulate(s);
    for (const double hz : {1000.0, 3000.0}) {
      const auto ref = testing::ToneAmplitude(audio[0], hz, fs);
      for (size_t m = 1; m < 16; ++m) {
        const auto a = testing::ToneAmplitude(audio[m], hz, fs);
        const double measured = -std::arg(a / ref) / (2 * M_PI * hz) * fs;  // samples, wrapped
        const Eigen::Vector3d source(src.x(), src.y(), 1.0);
        const double expected = (Distance(source, s.robot.array.microphones[m]) -
                                 Distance(source, s.robot.array.microphones[0])) / 343.0 * fs;
        const double period = fs / hz;
        const double error = std::remainder(measured - expected, period);
        EXPECT_LT(std::abs(error), 0.02) << "azimuth " << azimuth_deg << " mic " << m << " at " << hz << " Hz";
      }
    }
  }
}

TEST(AcousticsTest, LevelIsCalibratedAndFallsSixDbPerDoubling) {
  // Tones across the band, so the level holds whatever the spectrum above
  // the simulator's flat band (0.38 fs) would do.
  json::object o = FreeField();
  Source0(o)["signal"] = json::object{{"wav", WriteWav("multitone.wav", 48000, {500, 2000, 7000, 15000})}};
  Source0(o)["level_db"] = 80;
  Source0(o)["ref_distance"] = 1.0;
  std::vector<double> levels;
  for (const double d : {1.0, 2.0, 4.0}) {
    Robot(o)["start"] = json::array{d, 0, 0};
    Robot(o)["path"] = json::array{json::array{d, 0}};
    levels.push_back(Db(Rms(Simulate(Parse(o))[0])));
  }
  EXPECT_NEAR(levels[0], 80.0, 0.05);  // at the reference distance on axis: the stated SPL
  EXPECT_NEAR(levels[0] - levels[1], 6.02, 0.05);
  EXPECT_NEAR(levels[1] - levels[2], 6.02, 0.05);
  // White noise too: the broadband level falls 6 dB per doubling whatever
  // the fractional delay.
  Source0(o)["signal"] = "white";
  std::vector<double> white;
  for (const double d : {1.0, 2.0, 4.0}) {
    Robot(o)["start"] = json::array{d, 0, 0};
    Robot(o)["path"] = json::array{json::array{d, 0}};
    white.push_back(Db(Rms(Simulate(Parse(o))[0])));
  }
  EXPECT_NEAR(white[0] - white[1], 6.02, 0.05);
  EXPECT_NEAR(white[1] - white[2], 6.02, 0.05);
}

TEST(AcousticsTest, ResponseIsFlatWhateverTheFractionalDelay) {
  // Single tones up to 0.35 fs, at distances whose delays end in .0, .25,
  // .5 and .75 samples: the amplitude is the free-field 1/r value.
  const double fs = 48000, c = 343.0;
  for (const double hz : {1000.0, 5000.0, 11000.0, 17000.0}) {
    json::object o = FreeField();
    Source0(o)["signal"] = json::object{{"wav", WriteWav("tone.wav", fs, {hz})}};
    o["duration_s"] = 0.25;
    for (const double frac : {0.0, 0.25, 0.5, 0.75}) {
      const double d = (100.0 + frac) * c / fs;  // ~0.71 m
      Robot(o)["start"] = json::array{d, 0, 0};
      Robot(o)["path"] = json::array{json::array{d, 0}};
      const auto x = Simulate(Parse(o))[0];
      const double amplitude = std::abs(testing::ToneAmplitude(x, hz, fs));
      const double expected = DbSplToPascal(80) * std::sqrt(2.0) * 1.0 / d;  // unit-RMS sine: peak sqrt(2)
      EXPECT_NEAR(20 * std::log10(amplitude / expected), 0.0, 0.05) << hz << " Hz, fraction " << frac;
    }
  }
}

TEST(AcousticsTest, OneWallGivesTheImagePathAtTheRightDelayAndGain) {
  // Source at (0, 0, 1), microphone at (2, 0, 1), wall along y = 1 (face at
  // y = 0.95, absorption 0.36 -> pressure reflection 0.8). A click shows the
  // direct and the reflected arrivals; their time and size are read off as the
  // first moment and the sum of the interpolator's taps (both exact for
  // Lagrange interpolation).
  json::object o = FreeField();
  o["world"].as_object()["walls"] = json::parse(R"([{"points": [[-5, 1], [5, 1]], "thickness": 0.1, "absorption": 0.36}])");
  o["acoustics"].as_object()["reflection_order"] = 1;
  Source0(o)["signal"] = json::object{{"wav", WriteWav("click.wav", 48000, {}, true)}};
  Robot(o)["start"] = json::array{2, 0, 0};
  Robot(o)["path"] = json::parse("[[2, 0]]");
  const auto x = Simulate(Parse(o))[0];
  // The click's arrivals spread over the interpolator's +-17 samples.
  const double gap = (std::hypot(2.0, 2 * 0.95) - 2.0) / 343.0 * 48000;  // ~106 samples
  const size_t first = FirstNonZero(x);
  ASSERT_LT(first + 200, x.size());
  const auto [direct_gain, direct_t] = Arrival(x, first, first + 40);
  const size_t image_at = static_cast<size_t>(direct_t + gap);
  const auto [image_gain, image_t] = Arrival(x, image_at - 20, image_at + 20);
  // WAV signals are normalised to unit RMS: a one-sample click in one second
  // at fs becomes sqrt(fs) high.
  const double p_ref = DbSplToPascal(80) * std::sqrt(48000.0);  // the click's amplitude at 1 m
  const double r_direct = 2.0, r_image = std::hypot(2.0, 2 * 0.95);
  EXPECT_NEAR(direct_gain, p_ref * 1.0 / r_direct, 1e-4 * p_ref);
  EXPECT_NEAR(image_gain, p_ref * 0.8 / r_image, 1e-4 * p_ref);
  EXPECT_NEAR(image_t - direct_t, (r_image - r_direct) / 343.0 * 48000, 0.01);
}

TEST(AcousticsTest, WallsOccludeAndLowWallsLetSoundOver) {
  json::object o = FreeField();
  Robot(o)["start"] = json::array{2, 0, 0};
  Robot(o)["path"] = json::parse("[[2, 0]]");
  const double open = Rms(Simulate(Parse(o))[0]);
  o["world"].as_object()["walls"] = json::parse(R"([{"points": [[1, -5], [1, 5]], "thickness": 0.1}])");
  EXPECT_LT(Rms(Simulate(Parse(o))[0]), 1e-6 * open);  // no diffraction, no transmission
  o["world"].as_object()["walls"] = json::parse(R"([{"points": [[1, -5], [1, 5]], "thickness": 0.1, "height": 0.5}])");
  EXPECT_NEAR(Rms(Simulate(Parse(o))[0]) / open, 1.0, 1e-3);  // source and mic at 1 m: over a 0.5 m wall
  o["world"].as_object()["walls"] = json::parse(R"([{"points": [[1, -5], [1, 5]], "acoustic": "transparent"}])");
  EXPECT_NEAR(Rms(Simulate(Parse(o))[0]) / open, 1.0, 1e-3);
}

TEST(AcousticsTest, FloorReflectionArrivesWithItsGain) {
  // Source and microphone 1 m above a floor with absorption 0.19 (pressure
  // reflection 0.9), 2 m apart: the image is 2 m below, sqrt(8) m away.
  json::object o = FreeField();
  o["acoustics"].as_object()["reflection_order"] = 1;
  o["acoustics"].as_object()["floor_ceiling"] = json::array{0.19, 100.0, 1.0};
  Source0(o)["signal"] = json::object{{"wav", WriteWav("click.wav", 48000, {}, true)}};
  Robot(o)["start"] = json::array{2, 0, 0};
  Robot(o)["path"] = json::parse("[[2, 0]]");
  const auto x = Simulate(Parse(o))[0];
  const double gap = (std::sqrt(8.0) - 2.0) / 343.0 * 48000;  // ~116 samples
  const size_t first = FirstNonZero(x);
  ASSERT_LT(first + 200, x.size());
  const auto [direct, direct_t] = Arrival(x, first, first + 40);
  const size_t floor_at = static_cast<size_t>(direct_t + gap);
  const auto [floor, floor_t] = Arrival(x, floor_at - 20, floor_at + 20);
  EXPECT_NEAR(floor_t - direct_t, gap, 0.01);
  EXPECT_NEAR(floor / direct, 0.9 * 2.0 / std::sqrt(8.0), 1e-4);
}

TEST(AcousticsTest, DirectivityFollowsThePattern) {
  // A microphone 2 m from the source at several angles off a cardioid's axis.
  for (const char* pattern : {"cardioid", "supercardioid"}) {
    json::object o = FreeField();
    Source0(o)["directivity"] = pattern;
    Directivity d;
    d.kind = std::string(pattern) == "cardioid" ? Directivity::Kind::kCardioid : Directivity::Kind::kSupercardioid;
    double on_axis = 0;
    for (const double deg : {0.0, 60.0, 90.0, 135.0}) {
      const double a = DegToRad(deg);
      Robot(o)["start"] = json::array{2 * std::cos(a), 2 * std::sin(a), 0};
      Robot(o)["path"] = json::array{json::array{2 * std::cos(a), 2 * std::sin(a)}};
      const double rms = Rms(Simulate(Parse(o))[0]);
      if (deg == 0) on_axis = rms;
      EXPECT_NEAR(20 * std::log10(rms / on_axis), 20 * std::log10(d.Gain(a)), 0.05) << pattern << " " << deg;
    }
  }
}

TEST(AcousticsTest, BackgroundNoiseHasItsLevelAndIsUncorrelated) {
  json::object o = FreeField();
  o["sources"] = json::array{};
  o["acoustics"].as_object()["background_noise_db"] = 45.0;
  o["acoustics"].as_object()["background_noise"] = "pink";
  Robot(o)["array"] = json::parse(R"({"type": "circular", "mics": 4, "diameter": 0.1, "height": 1.0, "fs": 16000})");
  o["duration_s"] = 4.0;
  const auto audio = Simulate(Parse(o));
  for (const auto& ch : audio) EXPECT_NEAR(Db(Rms(ch)), 45.0, 0.5);
  double cross = 0;
  for (size_t i = 0; i < audio[0].size(); ++i) cross += double{audio[0][i]} * audio[1][i];
  const double rho = cross / static_cast<double>(audio[0].size()) / (Rms(audio[0]) * Rms(audio[1]));
  EXPECT_LT(std::abs(rho), 0.05);
}

TEST(AcousticsTest, SelfNoiseOnlyWhileMoving) {
  json::object o = FreeField();
  o["sources"] = json::array{};
  Robot(o)["self_noise_db"] = 50.0;
  Robot(o)["start"] = json::array{0, 0, 0};
  Robot(o)["path"] = json::parse("[[6, 0]]");
  Robot(o)["speed"] = 0.5;
  o["duration_s"] = 6.0;
  const auto x = Simulate(Parse(o))[0];
  // Standing still for the first sample, cruising from ~1 s to ~10 s.
  std::vector<float> cruising(x.begin() + 3 * 48000, x.begin() + 5 * 48000);
  EXPECT_NEAR(Db(Rms(cruising)), 50.0, 0.5);
  EXPECT_LT(std::abs(x[0]), 1e-6);
}

TEST(AcousticsTest, SameSeedSameSamplesOtherSeedOther) {
  auto scenario = LoadScenario("robot_agent/scenarios/room7x4-mixed.json");
  ASSERT_TRUE(scenario.ok()) << scenario.message();
  SimulatorOptions options;
  options.duration_s = 0.5;
  const auto a = Simulate(*scenario, options);
  const auto b = Simulate(*scenario, options);
  EXPECT_EQ(a, b);
  options.seed = 99;
  EXPECT_NE(a, Simulate(*scenario, options));
}

TEST(AcousticsTest, MovingArrayHasNoClicks) {
  // A 500 Hz tone heard in the reflective corridor by a moving robot: paths
  // appear and vanish as it moves, yet the signal's second difference stays
  // within what the tone itself has (a click would be far above it).
  auto scenario = LoadScenario("robot_agent/scenarios/corridor-reflective.json");
  ASSERT_TRUE(scenario.ok()) << scenario.message();
  scenario->sources[0].signal = {Signal::Kind::kWav, WriteWav("tone500.wav", scenario->robot.array.sample_rate_hz, {500})};
  scenario->acoustics.background_noise_db = -std::numeric_limits<double>::infinity();
  scenario->robot.self_noise_db = 0;
  SimulatorOptions options;
  options.duration_s = 4.0;
  const auto x = Simulate(*scenario, options)[0];
  const double w = 2 * M_PI * 500 / scenario->robot.array.sample_rate_hz;
  double peak = 0, worst = 0;
  for (size_t i = 1; i + 1 < x.size(); ++i) {
    peak = std::max(peak, double{std::abs(x[i])});
    worst = std::max(worst, std::abs(double{x[i + 1]} - 2.0 * x[i] + x[i - 1]));
  }
  ASSERT_GT(peak, 0);
  EXPECT_LT(worst, 1.2 * peak * w * w);  // a pure tone of amplitude A has |x''| <= A w^2
}

}  // namespace
}  // namespace sonomap::sim
