#include "robot_agent/doa/steering.h"

#include <cmath>
#include <complex>

namespace sonomap::doa {

SteeringTable::SteeringTable(const DoaOptions& options, Layout layout)
    : layout_(layout), azimuths_(options.processing.azimuths), bins_(options.bins()) {
  const int q = static_cast<int>(options.array.microphones.size());
  for (int a = 0; a < q; ++a)
    for (int b = a + 1; b < q; ++b) pairs_.emplace_back(a, b);
  const int m = pairs();
  const int rows = options.processing.azimuths % 2 == 0 ? options.processing.azimuths / 2 : options.processing.azimuths;
  cos_.resize(rows, m * bins_);
  sin_.resize(rows, m * bins_);
  const double bin_hz = options.array.sample_rate_hz / options.window_samples();
  for (int i = 0; i < rows; ++i) {
    const double theta = 2.0 * M_PI * i / options.processing.azimuths;
    const Eigen::Vector2d u(std::cos(theta), std::sin(theta));
    for (int p = 0; p < m; ++p) {
      const Eigen::Vector2d d = (options.array.microphones[pairs_[p].first] - options.array.microphones[pairs_[p].second]).head<2>();
      const double tau = d.dot(u) / options.processing.speed_of_sound;
      // exp(j 2 pi f_k tau) for consecutive bins by rotation (double: the
      // accumulated error over a band stays near 1e-14, far below float).
      std::complex<double> z = std::polar(2.0, 2.0 * M_PI * options.bin_min() * bin_hz * tau);
      const std::complex<double> step = std::polar(1.0, 2.0 * M_PI * bin_hz * tau);
      for (int k = 0; k < bins_; ++k, z *= step) {
        cos_(i, column(k, p)) = static_cast<float>(z.real());
        sin_(i, column(k, p)) = static_cast<float>(z.imag());
      }
    }
  }
}

}  // namespace sonomap::doa
