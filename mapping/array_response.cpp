#include "mapping/array_response.h"

#include <algorithm>
#include <cmath>
#include <complex>

#include "common/pose2.h"

namespace sonomap::mapping {

ArrayResponse::ArrayResponse(const sensor::ArrayGeometry& array, double band_min_hz, double band_max_hz,
                             double speed_of_sound, double rise_m, double max_range_m)
    : rise_m_(rise_m), band_min_hz_(band_min_hz), band_max_hz_(band_max_hz) {
  // Beyond 20 m the loss is under 0.01 dB for any array a robot carries.
  const double reach = std::clamp(max_range_m, kFirstRange, 20.0);
  range_bins_ = static_cast<int>(std::ceil(std::log(reach / kFirstRange) / std::log(kRangeRatio))) + 2;
  table_.assign(static_cast<size_t>(kAzimuthBins * range_bins_), 0.0f);
  const size_t mics = array.microphones.size();
  if (mics == 0) return;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const auto& m : array.microphones) centre += m;
  centre /= static_cast<double>(mics);
  // The band's frequencies, evenly spaced: f_i = f_0 + i Δf, so each
  // microphone's phasor at f_i is its phasor at f_0 times (its phasor at Δf)^i.
  constexpr int kFrequencies = 16;
  const double f0 = band_min_hz + (band_max_hz - band_min_hz) * 0.5 / kFrequencies;
  const double df = (band_max_hz - band_min_hz) / kFrequencies;
  std::vector<std::complex<double>> sum_at(kFrequencies);
  for (int a = 0; a < kAzimuthBins; ++a) {
    const double theta = kTwoPi * a / kAzimuthBins;
    const Eigen::Vector2d u(std::cos(theta), std::sin(theta));
    for (int r = 0; r < range_bins_; ++r) {
      const double range = RangeOfBin(r);
      const Eigen::Vector3d source(range * u.x(), range * u.y(), centre.z() - rise_m);
      std::fill(sum_at.begin(), sum_at.end(), std::complex<double>(0));
      for (const auto& m : array.microphones) {
        const double d = (source - m).norm();
        const double path = d + m.head<2>().dot(u);  // propagation, then the steering's plane-wave delay
        std::complex<double> phasor = std::polar(1.0 / d, -kTwoPi * f0 * path / speed_of_sound);
        const std::complex<double> step = std::polar(1.0, -kTwoPi * df * path / speed_of_sound);
        for (int i = 0; i < kFrequencies; ++i, phasor *= step) sum_at[static_cast<size_t>(i)] += phasor;
      }
      double sum = 0;
      for (const auto& y : sum_at) sum += std::norm(y / static_cast<double>(mics));
      // Kept relative to the far-field law, which it tends to (so that past
      // the table the last row holds).
      table_[static_cast<size_t>(a * range_bins_ + r)] =
          static_cast<float>(sum / kFrequencies * (range * range + rise_m * rise_m));
    }
  }
}

double ArrayResponse::RangeOfBin(int bin) { return kFirstRange * std::pow(kRangeRatio, bin); }

double ArrayResponse::Response(double azimuth, double range_m) const {
  double wrapped = std::fmod(azimuth, kTwoPi);
  if (wrapped < 0) wrapped += kTwoPi;
  const int a = static_cast<int>(std::lround(wrapped / kTwoPi * kAzimuthBins)) % kAzimuthBins;
  // A source nearer than the array's first bin is not physical: it reads like that bin.
  const double range = std::max(range_m, kFirstRange);
  static const double kLogRatio = std::log(kRangeRatio);
  const double position = std::clamp(std::log(range / kFirstRange) / kLogRatio, 0.0, static_cast<double>(range_bins_ - 1));
  const int r = std::min(static_cast<int>(position), range_bins_ - 2);
  const double t = position - r;
  const float* row = table_.data() + static_cast<size_t>(a * range_bins_);
  return ((1 - t) * row[r] + t * row[r + 1]) / (range * range + rise_m_ * rise_m_);
}

}  // namespace sonomap::mapping
