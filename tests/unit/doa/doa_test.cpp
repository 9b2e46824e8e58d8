// The DoA pipeline against plane waves of known direction and level, the
// simulator, and the plain reference implementation (tests/doa_reference.h).

#include <fftw3.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "robot_agent/doa/doa_pipeline.h"
#include "robot_agent/doa/hermitian_tridiagonal.h"
#include "robot_agent/sim/simulator.h"
#include "common/pose2.h"
#include "tests/doa_reference.h"

namespace sonomap::doa {
namespace {

DoaOptions Array16() {
  DoaOptions o;
  o.array.sample_rate_hz = 48000;
  for (int i = 0; i < 16; ++i) o.array.microphones.emplace_back(0.155 * std::cos(2 * M_PI * i / 16), 0.155 * std::sin(2 * M_PI * i / 16), 0.9);
  o.processing.window_s = 0.025;
  o.processing.hop_s = 0.010;
  o.processing.band_min_hz = 1000;
  o.processing.band_max_hz = 5000;
  o.processing.azimuths = 360;
  return o;
}

// The ray-tracing paper's array: six on a 0.09 m circle and one in the centre, 16 kHz.
DoaOptions Array7() {
  DoaOptions o;
  o.array.sample_rate_hz = 16000;
  for (int i = 0; i < 6; ++i) o.array.microphones.emplace_back(0.045 * std::cos(2 * M_PI * i / 6), 0.045 * std::sin(2 * M_PI * i / 6), 0.6);
  o.array.microphones.emplace_back(0, 0, 0.6);
  o.processing.window_s = 0.032;
  o.processing.hop_s = 0.010;
  o.processing.band_min_hz = 500;
  o.processing.band_max_hz = 3000;
  o.processing.azimuths = 360;
  return o;
}

// Plane waves of white noise (each with its azimuth and RMS, Pa) plus
// uncorrelated white noise of RMS noise_rms at every microphone, `seconds`
// long. Delays are exact: applied as phases in the frequency domain.
std::vector<float> PlaneWaves(const DoaOptions& o, const std::vector<std::pair<double, double>>& waves,
                              double noise_rms, double seconds, uint32_t seed = 1) {
  const int n = static_cast<int>(seconds * o.array.sample_rate_hz), q = static_cast<int>(o.array.microphones.size());
  std::mt19937 rng(seed);
  std::normal_distribution<double> gauss(0, 1);
  std::vector<double> out(static_cast<size_t>(n) * q, 0.0);
  std::vector<double> time(static_cast<size_t>(n));
  std::vector<fftw_complex> freq(static_cast<size_t>(n / 2 + 1));
  fftw_plan forward = fftw_plan_dft_r2c_1d(n, time.data(), freq.data(), FFTW_ESTIMATE);
  fftw_plan inverse = fftw_plan_dft_c2r_1d(n, freq.data(), time.data(), FFTW_ESTIMATE);
  for (const auto& [azimuth, rms] : waves) {
    std::vector<double> source(static_cast<size_t>(n));
    for (double& v : source) v = rms * gauss(rng);
    for (int c = 0; c < q; ++c) {
      const double advance = (o.array.microphones[c].x() * std::cos(azimuth) + o.array.microphones[c].y() * std::sin(azimuth)) / o.processing.speed_of_sound;
      time = source;
      fftw_execute(forward);
      for (int k = 0; k <= n / 2; ++k) {
        const std::complex<double> z = std::complex<double>(freq[k][0], freq[k][1]) *
                                       std::polar(1.0, 2 * M_PI * k * o.array.sample_rate_hz / n * advance) / static_cast<double>(n);
        freq[k][0] = z.real();
        freq[k][1] = z.imag();
      }
      fftw_execute(inverse);
      for (int i = 0; i < n; ++i) out[static_cast<size_t>(i) * q + c] += time[static_cast<size_t>(i)];
    }
  }
  fftw_destroy_plan(forward);
  fftw_destroy_plan(inverse);
  std::vector<float> audio(out.size());
  for (size_t i = 0; i < out.size(); ++i) audio[i] = static_cast<float>(out[i] + noise_rms * gauss(rng));
  return audio;
}

std::vector<PipelineScan> Process(const DoaOptions& o, const std::vector<float>& audio, int batch = 1) {
  auto pipeline = DoaPipeline::Create(o, batch);
  EXPECT_TRUE(pipeline.ok()) << pipeline.message();
  std::vector<PipelineScan> scans;
  (*pipeline)->Push(audio.data(), audio.size() / o.array.microphones.size(), scans);
  (*pipeline)->Flush(scans);
  return scans;
}

double AngleErrorDeg(double a, double b) { return std::abs(RadToDeg(std::remainder(a - b, 2 * M_PI))); }

TEST(DoaTest, SinglePlaneWaveWithinOneDegreeAllAroundEveryMethod) {
  for (const auto& [name, base] : {std::pair{"16 mics", Array16()}, std::pair{"7 mics", Array7()}}) {
    for (Method method : {Method::kSrp, Method::kSrpPhat, Method::kMusic}) {
      DoaOptions o = base;
      o.method = method;
      for (double deg = 3.5; deg < 360; deg += 23.3) {
        // SNR 10 dB: the wave's RMS 1, the noise's sqrt(0.1) at each microphone.
        const auto scans = Process(o, PlaneWaves(o, {{DegToRad(deg), 1.0}}, std::sqrt(0.1), 0.2));
        ASSERT_FALSE(scans.empty());
        for (const auto& scan : scans) {
          ASSERT_FALSE(scan.peaks.empty());
          EXPECT_LT(AngleErrorDeg(scan.peaks[0].azimuth, DegToRad(deg)), 1.0)
              << name << " " << MethodName(method) << " at " << deg << " deg";
        }
      }
    }
  }
}

TEST(DoaTest, TwoSourcesFortyDegreesApartAreResolved) {
  for (Method method : {Method::kSrp, Method::kMusic}) {
    DoaOptions o = Array16();
    o.method = method;
    const double a = DegToRad(100), b = DegToRad(140);
    const auto scans = Process(o, PlaneWaves(o, {{a, 1.0}, {b, 1.0}}, std::sqrt(0.1), 0.5));
    for (const auto& scan : scans) {
      ASSERT_GE(scan.peaks.size(), 2u) << MethodName(method);
      const double p0 = scan.peaks[0].azimuth, p1 = scan.peaks[1].azimuth;
      const double err = std::min(std::max(AngleErrorDeg(p0, a), AngleErrorDeg(p1, b)),
                                  std::max(AngleErrorDeg(p0, b), AngleErrorDeg(p1, a)));
      EXPECT_LT(err, 2.0) << MethodName(method) << ": peaks at " << RadToDeg(p0) << ", " << RadToDeg(p1);
    }
  }
}

TEST(DoaTest, SrpIsCalibratedToTheBandMeanSquare) {
  // Tones in the band from 60 degrees: their mean square is sum A^2 / 2.
  DoaOptions o = Array16();
  const int n = 24000;
  const std::vector<std::pair<double, double>> tones = {{1510.0, 0.1}, {2730.0, 0.05}, {3990.0, 0.2}};
  std::vector<float> audio(static_cast<size_t>(n) * 16);
  const double az = DegToRad(60);
  double mean_square = 0;
  for (const auto& [hz, amplitude] : tones) {
    mean_square += amplitude * amplitude / 2;
    for (int c = 0; c < 16; ++c) {
      const double advance = (o.array.microphones[c].x() * std::cos(az) + o.array.microphones[c].y() * std::sin(az)) / o.processing.speed_of_sound;
      for (int i = 0; i < n; ++i)
        audio[static_cast<size_t>(i) * 16 + c] += static_cast<float>(amplitude * std::sin(2 * M_PI * hz * (i / o.array.sample_rate_hz + advance)));
    }
  }
  for (const auto& scan : Process(o, audio)) {
    ASSERT_TRUE(scan.calibrated);
    ASSERT_FALSE(scan.peaks.empty());
    EXPECT_LT(AngleErrorDeg(scan.peaks[0].azimuth, az), 1.0);
    EXPECT_NEAR(10 * std::log10(scan.peaks[0].power / mean_square), 0.0, 0.2);
  }
}

TEST(DoaTest, MatchesThePlainReference) {
  struct Case {
    DoaOptions options;
    Method method;
    int azimuths;
  };
  std::vector<Case> cases;
  for (Method m : {Method::kSrp, Method::kSrpPhat, Method::kMusic})
    for (int azimuths : {180, 181}) {
      cases.push_back({Array7(), m, azimuths});
      cases.push_back({Array16(), m, azimuths});
    }
  for (auto& c : cases) {
    DoaOptions o = c.options;
    o.method = c.method;
    o.processing.music_sources = 2;
    // Even: SRP through the harmonic series; odd: through the table.
    o.processing.azimuths = c.azimuths;
    const auto audio = PlaneWaves(o, {{DegToRad(30), 1.0}, {DegToRad(200), 0.5}}, 0.3, 0.25);
    const auto fast = Process(o, audio, 2);
    const auto ref = reference::Scans(o, audio);
    ASSERT_EQ(fast.size(), ref.size());
    ASSERT_GE(fast.size(), 1u);
    for (size_t s = 0; s < fast.size(); ++s) {
      double top = 0, worst = 0;
      for (size_t i = 0; i < ref[s].size(); ++i) top = std::max(top, std::abs(ref[s][i]));
      for (size_t i = 0; i < ref[s].size(); ++i) worst = std::max(worst, std::abs(fast[s].powers[i] - ref[s][i]));
      EXPECT_LT(worst / top, 1e-4) << MethodName(c.method) << " with " << o.array.microphones.size() << " mics, "
                                   << c.azimuths << " azimuths";
    }
  }
}

// The harmonic series (harmonic_steering.h) against the table it stands for
// (steering.h), on random pair cross-spectra, over arrays, bands and grids
// unlike one another, SRP's and MUSIC's per bin: the error stays at float
// rounding of the pair terms.
TEST(DoaTest, SteeringSeriesEqualsTheTableOnAnyArray) {
  struct Case {
    const char* name;
    DoaOptions options;
  };
  std::vector<Case> cases;
  cases.push_back({"16 on a 0.155 m circle, 1-5 kHz, 360 azimuths", Array16()});
  cases.push_back({"7 on 0.045 m, 16 kHz, 0.5-3 kHz", Array7()});
  DoaOptions grid = Array16();  // a 4 x 4 planar grid of 0.042 m, 44.1 kHz, 0.3-8 kHz, 720 azimuths
  grid.array.sample_rate_hz = 44100;
  grid.array.microphones.clear();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) grid.array.microphones.emplace_back(0.042 * (c - 1.5), 0.042 * (r - 1.5), 0.5);
  grid.processing.band_min_hz = 300;
  grid.processing.band_max_hz = 8000;
  grid.processing.azimuths = 720;
  cases.push_back({"4 x 4 grid, 44.1 kHz, 0.3-8 kHz, 720 azimuths", grid});
  DoaOptions line = Array16();  // 8 in a 0.3 m line, 48 kHz, 0.3-8 kHz, 72 azimuths: few rows, many harmonics
  line.array.microphones.clear();
  for (int i = 0; i < 8; ++i) line.array.microphones.emplace_back(0.3 * i / 7 - 0.15, 0.01 * i, 0.4);
  line.processing.band_min_hz = 300;
  line.processing.band_max_hz = 8000;
  line.processing.azimuths = 72;
  cases.push_back({"8 in a 0.3 m line, 0.3-8 kHz, 72 azimuths", line});

  std::mt19937 rng(7);
  std::normal_distribution<float> gauss(0, 1);
  int used = 0;
  for (const auto& c : cases) {
    const auto series = HarmonicSteering::Create(c.options, 3);
    if (series == nullptr) continue;  // dearer than the table here: the pipeline keeps the table
    ++used;
    EXPECT_LT(series->multiply_adds(), 0.8 * series->direct_multiply_adds()) << c.name;
    const SteeringTable table(c.options, SteeringTable::Layout::kPairMajor);
    const int columns = table.pairs() * table.bins(), n = c.options.processing.azimuths;
    Eigen::MatrixXf re(columns, 3), im(columns, 3);
    for (int j = 0; j < columns; ++j)
      for (int s = 0; s < 3; ++s) re(j, s) = gauss(rng), im(j, s) = gauss(rng);
    series->Evaluate(re, im, 3);
    const RowMatrixXf a = table.cos_table() * re, b = table.sin_table() * im;
    for (int s = 0; s < 3; ++s) {
      // The scale of the pair terms: what a float product of them rounds at.
      const double terms = 2.0 * (re.col(s).cwiseAbs().sum() + im.col(s).cwiseAbs().sum());
      double worst = 0;
      int checked = 0;
      table.Combine(a, b, s, 0.0, [&](int i, double direct) {
        worst = std::max(worst, std::abs(direct - series->pair_power(s)[i]));
        ++checked;
      });
      EXPECT_EQ(checked, n) << c.name;
      EXPECT_LT(worst / terms, 1e-6) << c.name;
    }
  }
  // The series pays at least on the usual arrays (the first three).
  EXPECT_GE(used, 3);

  // MUSIC's: one series per bin, against the bin-major table's blocks.
  const DoaOptions o = Array16();
  const auto per_bin = HarmonicSteering::CreatePerBin(o, 2);
  ASSERT_EQ(static_cast<int>(per_bin.size()), o.bins());
  const SteeringTable bin_major(o, SteeringTable::Layout::kBinMajor);
  for (int k : {0, o.bins() / 2, o.bins() - 1}) {
    Eigen::MatrixXf re(bin_major.pairs(), 2), im(bin_major.pairs(), 2);
    for (int j = 0; j < bin_major.pairs(); ++j)
      for (int s = 0; s < 2; ++s) re(j, s) = gauss(rng), im(j, s) = gauss(rng);
    per_bin[static_cast<size_t>(k)]->Evaluate(re, im, 2);
    const RowMatrixXf a = bin_major.cos_block(k) * re, b = bin_major.sin_block(k) * im;
    for (int s = 0; s < 2; ++s) {
      const double terms = 2.0 * (re.col(s).cwiseAbs().sum() + im.col(s).cwiseAbs().sum());
      double worst = 0;
      bin_major.Combine(a, b, s, 0.0, [&](int i, double direct) {
        worst = std::max(worst, std::abs(direct - per_bin[static_cast<size_t>(k)]->pair_power(s)[i]));
      });
      EXPECT_LT(worst / terms, 1e-6) << "bin " << k;
    }
  }
  DoaOptions odd = Array16();
  odd.processing.azimuths = 359;
  EXPECT_EQ(HarmonicSteering::Create(odd, 1), nullptr) << "odd grids have no far-field parity";
}

TEST(DoaTest, SimulatedSourceWithinOneDegreeAllAroundEveryMethod) {
  // The simulator's free field, a white source 3 m away at several azimuths,
  // diffuse background 10 dB below the source's level at the array.
  for (const auto& [name, array] : {std::pair{"16 mics", Array16()}, std::pair{"7 mics", Array7()}}) {
    for (double deg = 10; deg < 360; deg += 50) {
      const double a = DegToRad(deg);
      const std::string geometry = array.array.microphones.size() == 16
          ? R"("type": "circular", "mics": 16, "diameter": 0.31, "height": 0.9, "fs": 48000)"
          : R"("type": "circular", "mics": 6, "diameter": 0.09, "center_mic": true, "height": 0.9, "fs": 16000)";
      auto scenario = sim::ParseScenario(R"({
        "format": "sonomap-scenario/1", "name": "doa", "seed": 3, "duration_s": 0.3,
        "world": {"resolution": 0.05, "bounds": [[-10, -10], [10, 10]], "walls": []},
        "acoustics": {"reflection_order": 0, "background_noise_db": 60.5, "background_noise": "white"},
        "sources": [{"position": [)" + std::to_string(3 * std::cos(a)) + ", " + std::to_string(3 * std::sin(a)) + R"(],
                     "height": 0.9, "signal": "white", "level_db": 80, "ref_distance": 1}],
        "robot": {"start": [0, 0, 0], "speed": 0.5, "path": [[0, 0]], "array": {)" + geometry + R"(}}
      })");
      ASSERT_TRUE(scenario.ok()) << scenario.message();
      auto sim = sim::Simulator::Create(*scenario);
      ASSERT_TRUE(sim.ok());
      std::vector<float> audio;
      sim::SimBlock block;
      while ((*sim)->Next(block)) audio.insert(audio.end(), block.audio.begin(), block.audio.end());
      for (Method method : {Method::kSrp, Method::kSrpPhat, Method::kMusic}) {
        DoaOptions o = array;
        o.method = method;
        for (const auto& scan : Process(o, audio)) {
          ASSERT_FALSE(scan.peaks.empty());
          EXPECT_LT(AngleErrorDeg(scan.peaks[0].azimuth, a), 1.0) << name << " " << MethodName(method) << " at " << deg;
        }
      }
    }
  }
}

TEST(DoaTest, SrpFollowsTheLevelAndSrpPhatDoesNot) {
  // Simulated free field: a source 2 m and then 4 m from the robot.
  auto scenario = sim::ParseScenario(R"({
    "format": "sonomap-scenario/1", "name": "doa", "seed": 3, "duration_s": 0.5,
    "world": {"resolution": 0.05, "bounds": [[-10, -10], [10, 10]], "walls": []},
    "acoustics": {"reflection_order": 0, "background_noise_db": 20},
    "sources": [{"position": [0, 0], "height": 0.9, "signal": "pink", "level_db": 80, "ref_distance": 1}],
    "robot": {"start": [2, 0, 0], "speed": 0.5, "path": [[2, 0]],
              "array": {"type": "circular", "mics": 16, "diameter": 0.31, "height": 0.9, "fs": 48000}}
  })");
  ASSERT_TRUE(scenario.ok()) << scenario.message();
  DoaOptions o = Array16();
  double srp[2], phat[2];
  for (int i = 0; i < 2; ++i) {
    const double d = i == 0 ? 2.0 : 4.0;
    scenario->robot.start = {d, 0, 0};
    scenario->robot.path = {{d, 0}};
    auto sim = sim::Simulator::Create(*scenario);
    ASSERT_TRUE(sim.ok());
    std::vector<float> audio;
    sim::SimBlock block;
    while ((*sim)->Next(block)) audio.insert(audio.end(), block.audio.begin(), block.audio.end());
    for (Method m : {Method::kSrp, Method::kSrpPhat}) {
      o.method = m;
      double sum = 0;
      const auto scans = Process(o, audio);
      for (const auto& scan : scans) {
        ASSERT_FALSE(scan.peaks.empty());
        EXPECT_LT(AngleErrorDeg(scan.peaks[0].azimuth, M_PI), 1.0);  // the source is behind the robot
        sum += 10 * std::log10(scan.peaks[0].power);
      }
      (m == Method::kSrp ? srp : phat)[i] = sum / static_cast<double>(scans.size());
    }
  }
  EXPECT_NEAR(srp[0] - srp[1], 6.02, 0.5);
  EXPECT_LT(std::abs(phat[0] - phat[1]), 1.0);
}

TEST(DoaTest, BadOptionsAreErrorsNamingTheField) {
  DoaOptions o = Array16();
  o.processing.band_max_hz = 30000;
  EXPECT_EQ(DoaPipeline::Create(o).message(), "band_hz[1]: expected at most fs/2 = 24000 Hz, got 30000");
  o = Array16();
  o.processing.azimuths = 2;
  EXPECT_EQ(DoaPipeline::Create(o).message(), "azimuths: expected an integer in [4, 36000], got 2");
  o = Array16();
  o.array.microphones.resize(1);
  EXPECT_EQ(DoaPipeline::Create(o).message(), "microphones: expected 2 to 256, got 1");
  EXPECT_EQ(ParseMethod("beamform").message(), "expected srp, srp_phat or music, got \"beamform\"");
  // MUSIC's subspace within what a scan's frames span (it asserted on the
  // eigenvectors it does not have before).
  o = Array16();
  o.method = Method::kMusic;
  o.processing.frames_per_scan = 3;
  o.processing.music_sources = 5;
  EXPECT_EQ(DoaPipeline::Create(o).message(),
            "sources: expected at most frames_per_scan = 3 (a scan of L frames spans at most L directions), got 5");
  o.processing.music_sources = 3;
  auto pipeline = DoaPipeline::Create(o);
  ASSERT_TRUE(pipeline.ok()) << pipeline.message();
  std::vector<float> noise(48000 * 16);
  std::mt19937 rng(2);
  std::normal_distribution<float> g(0, 0.01f);
  for (float& v : noise) v = g(rng);
  std::vector<PipelineScan> scans;
  (*pipeline)->Push(noise.data(), 48000, scans);
  EXPECT_FALSE(scans.empty());
  for (const auto& scan : scans) EXPECT_EQ(scan.music_sources, 3);
}

TEST(PeaksTest, FindsRefinedPeaksWithWidths) {
  // Two Gaussian bumps on a floor: at 90.4 and 250 degrees, widths 10 and 20 (FWHM).
  std::vector<float> p(360);
  for (int i = 0; i < 360; ++i) {
    const auto bump = [&](double centre, double fwhm, double height) {
      const double d = std::remainder(i - centre, 360.0);
      return height * std::exp(-4 * std::log(2.0) * d * d / (fwhm * fwhm));
    };
    p[static_cast<size_t>(i)] = static_cast<float>(0.01 + bump(90.4, 10, 1.0) + bump(250, 20, 0.5));
  }
  const auto peaks = FindPeaks(p, {});
  ASSERT_EQ(peaks.size(), 2u);
  EXPECT_NEAR(RadToDeg(peaks[0].azimuth), 90.4, 0.2);
  EXPECT_NEAR(RadToDeg(peaks[0].width), 10, 1.0);
  EXPECT_NEAR(RadToDeg(peaks[1].azimuth), 250, 0.2);
  EXPECT_NEAR(RadToDeg(peaks[1].width), 20, 1.5);
  PeakOptions strict;
  strict.min_relative_db = -2;  // the second is 3 dB down
  EXPECT_EQ(FindPeaks(p, strict).size(), 1u);
}

TEST(PeaksTest, RulesFollowTheScansOwnRange) {
  // A pseudo-spectrum that spans 0.7 dB in all (reverberant MUSIC): one
  // bump at 120 degrees, 0.01 dB ripple elsewhere.
  std::vector<float> p(360);
  for (int i = 0; i < 360; ++i) {
    const double d = std::remainder(i - 120.0, 360.0);
    const double db = 0.69 * std::exp(-d * d / (2 * 15.0 * 15.0)) + 0.005 * std::sin(i * 0.7);
    p[static_cast<size_t>(i)] = static_cast<float>(std::pow(10.0, db / 10));
  }
  const auto peaks = FindPeaks(p, {});
  ASSERT_EQ(peaks.size(), 1u);  // the ripple is under 10 % of the range
  EXPECT_NEAR(RadToDeg(peaks[0].azimuth), 120, 1.0);
  // Perfectly flat: no direction at all.
  EXPECT_TRUE(FindPeaks(std::vector<float>(360, 1.0f), {}).empty());
  // A wide range keeps the absolute rules: a 3 dB bump on a 20 dB scan is no peak.
  for (int i = 0; i < 360; ++i) {
    const double a = std::remainder(i - 120.0, 360.0), b = std::remainder(i - 300.0, 360.0);
    const double db = 20 * std::exp(-a * a / (2 * 10.0 * 10.0)) + 3 * std::exp(-b * b / (2 * 10.0 * 10.0));
    p[static_cast<size_t>(i)] = static_cast<float>(std::pow(10.0, db / 10));
  }
  EXPECT_EQ(FindPeaks(p, {}).size(), 1u);
}

TEST(DoaTest, MusicFindsTheSourceInAReverberantRoom) {
  // A reverberant 6 m x 5 m room (absorption 0.1 everywhere: Eyring's T60
  // 1.1 s, the images to order 2 and the late tail), one source 32 degrees
  // to the left of a still robot, 1.5 m away: about 9 dB under the
  // reverberant field, 3 dB over it with the array's gain. The diffuse
  // field flattens MUSIC's pseudo-spectrum to about 1 dB; the peak rules are
  // relative to each scan's range, so the source is found.
  const double a = DegToRad(32);
  auto scenario = sim::ParseScenario(R"({
    "format": "sonomap-scenario/1", "name": "reverb", "seed": 5, "duration_s": 1.5,
    "world": {"resolution": 0.05, "bounds": [[0, 0], [6, 5]],
              "walls": [{"points": [[0, 0], [6, 0], [6, 5], [0, 5]], "closed": true, "absorption": 0.1}]},
    "acoustics": {"reflection_order": 2, "floor_ceiling": [0.1, 2.8, 0.1], "background_noise_db": 20},
    "sources": [{"position": [)" + std::to_string(2 + 1.5 * std::cos(a)) + ", " + std::to_string(1.5 + 1.5 * std::sin(a)) + R"(],
                 "height": 0.9, "signal": "pink", "level_db": 75, "ref_distance": 1}],
    "robot": {"start": [2, 1.5, 0], "speed": 0.5, "path": [[2, 1.5]],
              "array": {"type": "circular", "mics": 16, "diameter": 0.31, "height": 0.9, "fs": 48000}}
  })");
  ASSERT_TRUE(scenario.ok()) << scenario.message();
  auto sim = sim::Simulator::Create(*scenario);
  ASSERT_TRUE(sim.ok()) << sim.message();
  std::vector<float> audio;
  sim::SimBlock block;
  while ((*sim)->Next(block)) audio.insert(audio.end(), block.audio.begin(), block.audio.end());
  DoaOptions o = Array16();
  o.method = Method::kMusic;
  o.processing.music_sources = 1;
  std::vector<double> errors, ranges;
  for (const auto& scan : Process(o, audio)) {
    const auto [lo, hi] = std::minmax_element(scan.powers.begin(), scan.powers.end());
    ranges.push_back(10 * std::log10(*hi / *lo));
    ASSERT_FALSE(scan.peaks.empty()) << "a scan of range " << ranges.back() << " dB has no peak";
    errors.push_back(AngleErrorDeg(scan.peaks[0].azimuth, a));
  }
  ASSERT_GE(errors.size(), 10u);
  std::sort(errors.begin(), errors.end());
  std::sort(ranges.begin(), ranges.end());
  EXPECT_LT(ranges[ranges.size() / 2], 3.0) << "the room is not reverberant enough to test this";
  EXPECT_LT(errors[errors.size() / 2], 5.0);
}

// The reduction MUSIC's eigenproblems go through: Q is unitary and
// Q T Q^H gives the matrix back, to double rounding, on random Hermitian
// matrices of every size up to 20, Gram matrices of fewer snapshots than
// their size (singular), and matrices already diagonal or tridiagonal
// (where a reflector is the identity).
TEST(HermitianTridiagonalTest, QTQhIsTheMatrixAndQIsUnitary) {
  std::mt19937 rng(3);
  std::normal_distribution<double> g;
  std::vector<Eigen::MatrixXcd> cases;
  for (int n = 1; n <= 20; ++n) {
    Eigen::MatrixXcd x(n, n), low_rank(n, std::max(1, n / 3));
    for (int i = 0; i < x.size(); ++i) x(i) = {g(rng), g(rng)};
    for (int i = 0; i < low_rank.size(); ++i) low_rank(i) = {g(rng), g(rng)};
    cases.push_back(x + x.adjoint());
    cases.push_back(low_rank * low_rank.adjoint());
    Eigen::MatrixXcd tridiagonal = Eigen::MatrixXcd::Zero(n, n);
    for (int i = 0; i < n; ++i) {
      tridiagonal(i, i) = g(rng);
      if (i + 1 < n) tridiagonal(i + 1, i) = tridiagonal(i, i + 1) = i % 2 ? std::complex<double>(g(rng), 0) : std::complex<double>(0, 0);
    }
    cases.push_back(tridiagonal);
  }
  for (const auto& a : cases) {
    const int n = static_cast<int>(a.rows());
    HermitianTridiagonal reduction(n);
    reduction.Compute(a);
    Eigen::MatrixXcd q = Eigen::MatrixXcd::Identity(n, n);
    reduction.ApplyQ(q);
    Eigen::MatrixXd t = Eigen::MatrixXd::Zero(n, n);
    t.diagonal() = reduction.diagonal();
    if (n > 1) t.diagonal(-1) = t.diagonal(1) = reduction.subdiagonal();
    const double scale = std::max(1.0, a.norm());
    EXPECT_LT((q.adjoint() * q - Eigen::MatrixXcd::Identity(n, n)).norm(), 1e-13 * n) << "n = " << n;
    EXPECT_LT((q * t.cast<std::complex<double>>() * q.adjoint() - a).norm() / scale, 1e-13 * n) << "n = " << n;
    // The eigenvalues are the matrix's.
    const Eigen::VectorXd of_t = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(t).eigenvalues();
    const Eigen::VectorXd of_a = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXcd>(a).eigenvalues();
    EXPECT_LT((of_t - of_a).norm() / scale, 1e-12) << "n = " << n;
  }
}

}  // namespace
}  // namespace sonomap::doa
