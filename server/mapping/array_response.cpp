#include "server/mapping/array_response.h"

#include <algorithm>
#include <cmath>
#include <complex>

#include "common/pose2.h"

namespace sonomap::mapping {

ArrayResponse::ArrayResponse(const sensor::ArrayGeometry& array, double band_min_hz, double band_max_hz,
                             double speed_of_sound, double rise_m, double max_range_m)
    : rise_m_(rise_m), band_min_hz_(band_min_hz), band_max_hz_(band_max_hz) {
  // Beyond 20 m the loss is under 0.01 dB for any array a robot carries.
  range_bins_ = static_cast<int>(std::ceil(std::min(max_range_m, 20.0) / kRangeStep)) + 2;
  table_.assign(static_cast<size_t>(kAzimuthBins * range_bins_), 0.0f);
  const size_t mics = array.microphones.size();
  if (mics == 0) return;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const auto& m : array.microphones) centre += m;
  centre /= static_cast<double>(mics);
  constexpr int kFrequencies = 16;
  std::vector<double> frequencies;
  for (int i = 0; i < kFrequencies; ++i)
    frequencies.push_back(band_min_hz + (band_max_hz - band_min_hz) * (i + 0.5) / kFrequencies);
  for (int a = 0; a < kAzimuthBins; ++a) {
    const double theta = kTwoPi * a / kAzimuthBins;
    const Eigen::Vector2d u(std::cos(theta), std::sin(theta));
    for (int r = 0; r < range_bins_; ++r) {
      // A source nearer than the array itself is not physical: the first
      // bin reads like the second.
      const double range = std::max(r, 1) * kRangeStep;
      const Eigen::Vector3d source(range * u.x(), range * u.y(), centre.z() - rise_m);
      double sum = 0;
      for (double f : frequencies) {
        std::complex<double> y = 0;
        const double k = kTwoPi * f / speed_of_sound;
        for (const auto& m : array.microphones) {
          const double d = (source - m).norm();
          const double steering = m.head<2>().dot(u);
          y += std::polar(1.0 / d, -k * (d + steering));
        }
        y /= static_cast<double>(mics);
        sum += std::norm(y);
      }
      // Kept relative to the far-field law, which it tends to (so that past
      // the table the last row holds).
      table_[static_cast<size_t>(a * range_bins_ + r)] =
          static_cast<float>(sum / kFrequencies * (range * range + rise_m * rise_m));
    }
  }
}

double ArrayResponse::Response(double azimuth, double range_m) const {
  double wrapped = std::fmod(azimuth, kTwoPi);
  if (wrapped < 0) wrapped += kTwoPi;
  const int a = static_cast<int>(std::lround(wrapped / kTwoPi * kAzimuthBins)) % kAzimuthBins;
  const double position = std::clamp(range_m / kRangeStep, 1.0, static_cast<double>(range_bins_ - 1));
  const int r = std::min(static_cast<int>(position), range_bins_ - 2);
  const double t = position - r;
  const float* row = table_.data() + static_cast<size_t>(a * range_bins_);
  const double range = std::max(range_m, kRangeStep);
  return ((1 - t) * row[r] + t * row[r + 1]) / (range * range + rise_m_ * rise_m_);
}

}  // namespace sonomap::mapping
