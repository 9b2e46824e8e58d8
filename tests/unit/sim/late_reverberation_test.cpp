// The late tail against room acoustics' formulas: the reverberation time
// measured on the simulator's impulse response (Schroeder's backward
// integration) against Eyring's, the steady reverberant level against the
// room constant's, and the tail's spatial coherence against a diffuse
// field's sin(kd)/(kd).

#include "robot_agent/sim/late_reverberation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numeric>

#include "robot_agent/sim/acoustic_simulator.h"
#include "sim_test_util.h"

namespace sonomap::sim {
namespace {

using testing::FreeField;
using testing::Parse;
using testing::Simulate;

constexpr double kLength = 8.0, kWidth = 6.0, kHeight = 3.0, kThickness = 0.1;

// The interior of the test room: the walls' centre lines less half their thickness.
double InteriorVolume() { return (kLength - kThickness) * (kWidth - kThickness) * kHeight; }
double InteriorSurface() {
  const double l = kLength - kThickness, w = kWidth - kThickness;
  return 2 * (l * w + l * kHeight + w * kHeight);
}
double EyringT60(double absorption) { return 0.161 * InteriorVolume() / (-InteriorSurface() * std::log(1 - absorption)); }
double AbsorptionForEyring(double t60) { return 1 - std::exp(-0.161 * InteriorVolume() / (InteriorSurface() * t60)); }

// A closed 8 m x 6 m x 3 m room, one absorption everywhere, a still robot
// with `mics` microphones 0.1 m apart along x.
testing::json::object Room(double absorption, const std::string& signal, double duration_s, int mics = 1) {
  auto o = FreeField();
  o["duration_s"] = duration_s;
  o["world"].as_object()["bounds"] = testing::json::array{testing::json::array{-1, -1}, testing::json::array{kLength + 1, kWidth + 1}};
  o["world"].as_object()["walls"] = testing::json::array{testing::json::object{
      {"points", testing::json::array{testing::json::array{0, 0}, testing::json::array{kLength, 0}, testing::json::array{kLength, kWidth},
                                      testing::json::array{0, kWidth}}},
      {"closed", true}, {"thickness", kThickness}, {"absorption", absorption}}};
  auto& acoustics = o["acoustics"].as_object();
  acoustics["reflection_order"] = 2;
  acoustics["floor_ceiling"] = testing::json::array{absorption, kHeight, absorption};
  auto& source = o["sources"].as_array()[0].as_object();
  source["position"] = testing::json::array{2.1, 1.7};
  source["height"] = 1.3;
  source["signal"] = signal;
  auto& robot = o["robot"].as_object();
  robot["start"] = testing::json::array{5.6, 4.1, 0};
  robot["path"] = testing::json::array{testing::json::array{5.6, 4.1}};
  testing::json::array positions;
  for (int m = 0; m < mics; ++m) positions.push_back(testing::json::array{0.1 * m, 0, 1.0});
  robot["array"].as_object()["positions"] = positions;
  return o;
}

// T60 from the energy decay curve's -5 to -25 dB span (T20, ISO 3382-1),
// by least squares.
double SchroederT60(const std::vector<float>& response, double fs) {
  std::vector<double> edc(response.size() + 1, 0.0);
  for (size_t i = response.size(); i-- > 0;) edc[i] = edc[i + 1] + double{response[i]} * response[i];
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int n = 0;
  for (size_t i = 0; i < response.size(); ++i) {
    const double db = 10 * std::log10(edc[i] / edc[0]);
    if (db > -5 || db < -25) continue;
    const double t = static_cast<double>(i) / fs;
    sx += t, sy += db, sxx += t * t, sxy += t * db, ++n;
  }
  const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);  // dB per second
  return -60 / slope;
}

TEST(LateReverberationTest, EstimatedRoomIsTheInterior) {
  const Scenario scenario = Parse(Room(0.2, "white", 0.1));
  const World world(scenario);
  const auto room = EstimateRoom(scenario, world);
  ASSERT_TRUE(room);
  EXPECT_NEAR(room->volume_m3, InteriorVolume(), 0.03 * InteriorVolume());
  EXPECT_NEAR(room->surface_m2, InteriorSurface(), 0.03 * InteriorSurface());
  EXPECT_NEAR(room->mean_absorption(), 0.2, 1e-3);
  EXPECT_NEAR(room->Rt60Eyring(), EyringT60(0.2), 0.05 * EyringT60(0.2));
  // An open-topped world has no statistical field.
  auto open = Room(0.2, "white", 0.1);
  open["acoustics"].as_object()["floor_ceiling"] = nullptr;
  const Scenario open_scenario = Parse(open);
  EXPECT_FALSE(EstimateRoom(open_scenario, World(open_scenario)));
  // Nor does one whose walls leave it open to the world's bounds.
  auto unclosed = Room(0.2, "white", 0.1);
  unclosed["world"].as_object()["walls"].as_array()[0].as_object()["closed"] = false;
  const Scenario unclosed_scenario = Parse(unclosed);
  EXPECT_FALSE(EstimateRoom(unclosed_scenario, World(unclosed_scenario)));
}

TEST(LateReverberationTest, SchroederDecayMatchesEyringFromTwoTenthsToOneAndAHalfSeconds) {
  for (const double target : {0.2, 0.45, 0.8, 1.5}) {
    const double absorption = AbsorptionForEyring(target);
    const double sabine = 0.161 * InteriorVolume() / (InteriorSurface() * absorption);
    const Scenario scenario = Parse(Room(absorption, "impulse", 1.3 * target + 0.2));
    const auto audio = Simulate(scenario);
    const double measured = SchroederT60(audio[0], 48000);
    EXPECT_NEAR(measured, target, 0.15 * target) << "absorption " << absorption << ", Sabine " << sabine << " s";
    // The images alone (order 2) decay far too fast: the tail is what makes the room.
    auto dry = Room(absorption, "impulse", 1.3 * target + 0.2);
    dry["acoustics"].as_object()["late_reverberation"] = false;
    const double images_only = SchroederT60(Simulate(Parse(dry))[0], 48000);
    std::printf("Eyring %.2f s (Sabine %.2f s): measured %.3f s with the tail, %.3f s images alone\n", target, sabine,
                measured, images_only);
    if (target >= 0.45) {
      EXPECT_LT(images_only, 0.85 * target);
    }
  }
}

TEST(LateReverberationTest, SteadyLevelIsDirectPlusTheRoomConstantsReverberantField) {
  const double absorption = AbsorptionForEyring(0.8);
  const Scenario scenario = Parse(Room(absorption, "white", 3.0));
  const auto audio = Simulate(scenario);
  const double measured = testing::Db(testing::Rms(audio[0], 48000));  // after the first second
  // Direct at r, reverberant 4 (1 - a) / (-S ln(1 - a)) times 4 pi r_ref² p_ref² (omni).
  const double r = (Eigen::Vector3d(2.1, 1.7, 1.3) - Eigen::Vector3d(5.6, 4.1, 1.0)).norm();
  const double p1 = 20e-6 * std::pow(10.0, 80 / 20.0);
  const double reverberant = 4 * kPi * p1 * p1 * 4 * (1 - absorption) / (-InteriorSurface() * std::log(1 - absorption));
  const double expected = 10 * std::log10((p1 * p1 / (r * r) + reverberant) / (20e-6 * 20e-6));
  std::printf("measured %.2f dB SPL, expected %.2f (direct %.2f, reverberant %.2f)\n", measured, expected,
              testing::Db(p1 / r), testing::Db(std::sqrt(reverberant)));
  EXPECT_NEAR(measured, expected, 1.5);
}

TEST(LateReverberationTest, ATailTooLargeToHoldIsRefusedNamingTheKey) {
  // 256 microphones at 384 kHz in a room of T60 1.5 s: about 4 GB.
  auto o = Room(AbsorptionForEyring(1.5), "white", 0.1);
  o["robot"].as_object()["array"] = testing::json::parse(R"({"type": "circular", "mics": 256, "diameter": 0.3, "height": 1.0, "fs": 384000})");
  const Scenario scenario = Parse(o);
  const World world(scenario);
  auto sim = AcousticSimulator::Create(scenario, world, 1, 480);
  ASSERT_FALSE(sim.ok());
  EXPECT_NE(sim.message().find("acoustics.late_reverberation"), std::string::npos) << sim.message();
  o["acoustics"].as_object()["late_reverberation"] = false;
  const Scenario dry = Parse(o);
  EXPECT_TRUE(AcousticSimulator::Create(dry, World(dry), 1, 480).ok());
}

TEST(LateReverberationTest, TailIsCoherentLikeADiffuseField) {
  // Coherence of two microphones d apart in a diffuse field: sin(kd) / (kd).
  const double d = 0.1, fs = 48000, c = 343;
  RoomAcoustics room{InteriorVolume(), InteriorSurface(), InteriorSurface() * AbsorptionForEyring(0.8)};
  const LateReverberation tail(room, {Eigen::Vector3d::Zero(), Eigen::Vector3d(d, 0, 0)}, fs, c, 2, 3);
  const auto a = tail.ImpulseResponse(0), b = tail.ImpulseResponse(1);
  for (const double hz : {300.0, 1000.0, 1700.0, 3430.0}) {
    // The cross- and auto-spectra over a 200 Hz band around hz.
    std::complex<double> cross = 0;
    double aa = 0, bb = 0;
    const size_t n = a.size();
    for (double f = hz - 100; f <= hz + 100; f += fs / static_cast<double>(n)) {
      std::complex<double> fa = 0, fb = 0;
      const std::complex<double> step = std::polar(1.0, -2 * kPi * f / fs);
      std::complex<double> w = 1;
      for (size_t i = 0; i < n; i += 1) {
        fa += double{a[i]} * w, fb += double{b[i]} * w;
        w *= step;
      }
      cross += fa * std::conj(fb), aa += std::norm(fa), bb += std::norm(fb);
    }
    const double coherence = cross.real() / std::sqrt(aa * bb), kd = 2 * kPi * hz / c * d;
    std::printf("%.0f Hz: coherence %.3f, diffuse field %.3f\n", hz, coherence, std::sin(kd) / kd);
    EXPECT_NEAR(coherence, std::sin(kd) / kd, 0.2) << hz << " Hz";
  }
}

}  // namespace
}  // namespace sonomap::sim
