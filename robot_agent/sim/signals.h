#pragma once
// Source signals and noise, streamed block by block, deterministic from a
// seed. Every generator's output has unit long-term RMS, so the caller scales
// it to a pressure in pascals.

#include <complex>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "common/status.h"
#include "robot_agent/sim/scenario.h"

namespace sonomap::sim {

// Gaussian white noise N(0, 1) (Marsaglia polar method on a 64-bit Mersenne
// Twister: the same numbers on every platform, unlike std::normal_distribution).
class GaussianNoise {
 public:
  explicit GaussianNoise(uint64_t seed) : rng_(seed) {}
  double Next();

 private:
  std::mt19937_64 rng_;
  double spare_ = 0;
  bool has_spare_ = false;
};

// White, pink (Paul Kellet's refined filter, -3 dB/octave within 0.05 dB
// from fs/1000 to fs/2.2) or brown (leaky integrator, -6 dB/octave above
// fs/1000) noise at unit RMS. The filters' poles are fixed in z, so the
// spectrum's corners scale with the sampling rate.
class ColouredNoise {
 public:
  ColouredNoise(NoiseColour colour, uint64_t seed);
  float Next();
  // 1 / RMS of the unnormalised filter for unit white input.
  static double ImpulseEnergyGain(NoiseColour colour);

 private:
  explicit ColouredNoise(NoiseColour colour);  // a probe for ImpulseEnergyGain
  double Filter(double white);
  NoiseColour colour_;
  GaussianNoise white_;
  double b_[7] = {};
  double gain_ = 1.0;  // 1 / RMS of the unnormalised filter output
};

// One source's signal at unit RMS. Tonal components are phase-continuous
// sines; their frequencies are drawn near the nominal ones (±5 %) from the
// seed, so two sources of the same kind do not share exact tones. The one
// exception, `impulse`, is a single 1 at sample 0 (the room's impulse
// response, for measuring it): Generate's first sample is `first_sample`.
class SourceSignal {
 public:
  static Result<SourceSignal> Create(const Signal& spec, double fs, uint64_t seed,
                                     const std::string& scenario_path, int64_t first_sample = 0);
  void Generate(float* out, size_t n);

 private:
  struct Tone {
    std::complex<double> rotation;  // exp(j * 2 pi f / fs)
    double amplitude;
    std::complex<double> phasor;    // exp(j * phase)
  };
  SourceSignal(Signal::Kind kind, double fs, uint64_t seed);

  Signal::Kind kind_;
  double fs_;
  ColouredNoise pink_, white_, brown_;
  double pink_weight_ = 0, white_weight_ = 0, brown_weight_ = 0;
  std::vector<Tone> tones_;
  // speech_like: amplitude modulation at a syllable rate.
  double am_phase_ = 0, am_increment_ = 0, am_depth_ = 0, am_norm_ = 1;
  std::vector<float> wav_;  // kWav: the file's first channel, normalised
  size_t wav_pos_ = 0;
  int64_t next_sample_ = 0;  // the index of Generate's next sample
};

}  // namespace sonomap::sim
