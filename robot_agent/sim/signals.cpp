#include "robot_agent/sim/signals.h"

#include <sndfile.h>

#include <cmath>
#include <complex>
#include <filesystem>

#include "common/pose2.h"

namespace sonomap::sim {

double GaussianNoise::Next() {
  if (has_spare_) {
    has_spare_ = false;
    return spare_;
  }
  constexpr double kScale = 1.0 / 9007199254740992.0;  // 2^-53
  double u, v, s;
  do {
    u = 2.0 * static_cast<double>(rng_() >> 11) * kScale - 1.0;
    v = 2.0 * static_cast<double>(rng_() >> 11) * kScale - 1.0;
    s = u * u + v * v;
  } while (s >= 1.0 || s == 0.0);
  const double m = std::sqrt(-2.0 * std::log(s) / s);
  spare_ = v * m;
  has_spare_ = true;
  return u * m;
}

namespace {
// 1 / RMS of a colour's filter for unit white input: the square root of its
// impulse response's energy (the tail past 200k samples is below 1e-90).
double NormalisationGain(NoiseColour colour) {
  static const double pink = ColouredNoise::ImpulseEnergyGain(NoiseColour::kPink);
  static const double brown = ColouredNoise::ImpulseEnergyGain(NoiseColour::kBrown);
  return colour == NoiseColour::kPink ? pink : colour == NoiseColour::kBrown ? brown : 1.0;
}
}  // namespace

double ColouredNoise::ImpulseEnergyGain(NoiseColour colour) {
  ColouredNoise probe(colour);
  double energy = 0;
  for (int i = 0; i < 200000; ++i) {
    const double h = probe.Filter(i == 0 ? 1.0 : 0.0);
    energy += h * h;
  }
  return 1.0 / std::sqrt(energy);
}

ColouredNoise::ColouredNoise(NoiseColour colour) : colour_(colour), white_(0) {}

ColouredNoise::ColouredNoise(NoiseColour colour, uint64_t seed)
    : colour_(colour), white_(seed), gain_(NormalisationGain(colour)) {}

double ColouredNoise::Filter(double w) {
  switch (colour_) {
    case NoiseColour::kWhite: return w;
    case NoiseColour::kPink: {
      b_[0] = 0.99886 * b_[0] + w * 0.0555179;
      b_[1] = 0.99332 * b_[1] + w * 0.0750759;
      b_[2] = 0.96900 * b_[2] + w * 0.1538520;
      b_[3] = 0.86650 * b_[3] + w * 0.3104856;
      b_[4] = 0.55000 * b_[4] + w * 0.5329522;
      b_[5] = -0.7616 * b_[5] - w * 0.0168980;
      const double y = b_[0] + b_[1] + b_[2] + b_[3] + b_[4] + b_[5] + b_[6] + w * 0.5362;
      b_[6] = w * 0.115926;
      return y;
    }
    case NoiseColour::kBrown:
      b_[0] = 0.998 * b_[0] + w;
      return b_[0];
  }
  return w;
}

float ColouredNoise::Next() { return static_cast<float>(gain_ * Filter(white_.Next())); }

SourceSignal::SourceSignal(Signal::Kind kind, double fs, uint64_t seed)
    : kind_(kind),
      fs_(fs),
      pink_(NoiseColour::kPink, seed * 4 + 1),
      white_(NoiseColour::kWhite, seed * 4 + 2),
      brown_(NoiseColour::kBrown, seed * 4 + 3) {}

Result<SourceSignal> SourceSignal::Create(const Signal& spec, double fs, uint64_t seed,
                                          const std::string& scenario_path, int64_t first_sample) {
  SourceSignal s(spec.kind, fs, seed);
  s.next_sample_ = first_sample;
  std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ull);
  const auto jitter = [&] { return 0.95 + 0.1 * static_cast<double>(rng() >> 11) / 9007199254740992.0; };
  // Adds tones at base_hz * k (nominal), sharing `power` as given by `shares`.
  const auto add_tones = [&](double base_hz, std::initializer_list<double> shares, double power) {
    const double f0 = base_hz * jitter();
    double total = 0;
    for (double w : shares) total += w;
    int k = 1;
    for (double w : shares) {
      const double f = f0 * k++;
      if (f < fs / 2 && w > 0)
        s.tones_.push_back({std::polar(1.0, kTwoPi * f / fs), std::sqrt(2.0 * power * w / total), {1.0, 0.0}});
    }
  };
  using K = Signal::Kind;
  switch (spec.kind) {
    case K::kWhite: s.white_weight_ = 1; break;
    case K::kPink: s.pink_weight_ = 1; break;
    case K::kBrown: s.brown_weight_ = 1; break;
    case K::kAirConditioner:  // compressor/blower hum on a low-heavy bed
      s.pink_weight_ = std::sqrt(0.35);
      s.brown_weight_ = std::sqrt(0.25);
      add_tones(60.0, {0, 0.35, 0.3, 0.2, 0.15}, 0.40);  // 120-300 Hz harmonics of the mains-locked motor
      break;
    case K::kComputerFan:  // blade-pass tone (7 blades at ~2400 rpm) and harmonics on a broadband bed
      s.white_weight_ = std::sqrt(0.35);
      s.pink_weight_ = std::sqrt(0.35);
      add_tones(280.0, {0.45, 0.25, 0.18, 0.12}, 0.30);
      break;
    case K::kServerRack:  // dense broadband airflow noise with several fans' tones
      s.white_weight_ = std::sqrt(0.55);
      s.pink_weight_ = std::sqrt(0.25);
      add_tones(190.0, {0.5, 0.3, 0.2}, 0.08);
      add_tones(233.0, {0.5, 0.3, 0.2}, 0.06);
      add_tones(317.0, {0.5, 0.3, 0.2}, 0.06);
      break;
    case K::kSpeechLike:  // pink noise modulated at a syllable rate of ~4 Hz
      s.pink_weight_ = 1;
      s.am_increment_ = kTwoPi * 4.0 * jitter() / fs;
      s.am_depth_ = 0.9;
      s.am_norm_ = 1.0 / std::sqrt(1.0 + s.am_depth_ * s.am_depth_ / 2.0);
      break;
    case K::kImpulse: break;
    case K::kWav: {
      std::filesystem::path path = spec.wav_path;
      if (path.is_relative() && !scenario_path.empty())
        path = std::filesystem::path(scenario_path).parent_path() / path;
      SF_INFO info{};
      SNDFILE* file = sf_open(path.c_str(), SFM_READ, &info);
      if (!file) return Status::Error("signal.wav: cannot open " + path.string() + ": " + sf_strerror(nullptr));
      if (std::abs(info.samplerate - fs) > 1e-6) {
        sf_close(file);
        return Status::Error("signal.wav: " + path.string() + " is at " + std::to_string(info.samplerate) +
                             " Hz, the array samples at " + std::to_string(fs) + " Hz");
      }
      std::vector<float> frames(static_cast<size_t>(info.frames) * static_cast<size_t>(info.channels));
      sf_readf_float(file, frames.data(), info.frames);
      sf_close(file);
      double energy = 0;
      for (sf_count_t i = 0; i < info.frames; ++i) {
        const float v = frames[static_cast<size_t>(i * info.channels)];
        s.wav_.push_back(v);
        energy += double{v} * v;
      }
      if (s.wav_.empty() || energy == 0) return Status::Error("signal.wav: " + path.string() + " is silent");
      const float g = static_cast<float>(1.0 / std::sqrt(energy / static_cast<double>(s.wav_.size())));
      for (float& v : s.wav_) v *= g;
      break;
    }
  }
  return s;
}

void SourceSignal::Generate(float* out, size_t n) {
  // The phasors' magnitudes drift by rounding; renormalise once a block.
  for (Tone& t : tones_) t.phasor /= std::abs(t.phasor);
  const int64_t first = next_sample_;
  next_sample_ += static_cast<int64_t>(n);
  if (kind_ == Signal::Kind::kImpulse) {
    for (size_t i = 0; i < n; ++i) out[i] = first + static_cast<int64_t>(i) == 0 ? 1.0f : 0.0f;
    return;
  }
  if (kind_ == Signal::Kind::kWav) {
    for (size_t i = 0; i < n; ++i) {
      out[i] = wav_[wav_pos_];
      wav_pos_ = (wav_pos_ + 1) % wav_.size();  // loops
    }
    return;
  }
  for (size_t i = 0; i < n; ++i) {
    double v = 0;
    if (pink_weight_ != 0) v += pink_weight_ * pink_.Next();
    if (white_weight_ != 0) v += white_weight_ * white_.Next();
    if (brown_weight_ != 0) v += brown_weight_ * brown_.Next();
    for (Tone& t : tones_) {
      v += t.amplitude * t.phasor.imag();
      t.phasor *= t.rotation;
    }
    if (am_increment_ != 0) {
      v *= am_norm_ * (1.0 + am_depth_ * std::sin(am_phase_));
      am_phase_ += am_increment_;
      if (am_phase_ > kTwoPi) am_phase_ -= kTwoPi;
    }
    out[i] = static_cast<float>(v);
  }
}

}  // namespace sonomap::sim
