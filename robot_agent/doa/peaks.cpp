#include "robot_agent/doa/peaks.h"

#include <algorithm>
#include <cmath>

namespace sonomap::doa {

std::vector<Peak> FindPeaks(const std::vector<float>& powers, const PeakOptions& options) {
  const int n = static_cast<int>(powers.size());
  std::vector<Peak> peaks;
  if (n < 3) return peaks;
  // The scan in dB three times over, so that at(i) for i in [-n, 2n) (every
  // walk below stays within one turn of [0, n)) needs no modulo.
  std::vector<double> turns(3 * static_cast<size_t>(n));
  const auto db = turns.begin() + n;
  for (int i = 0; i < n; ++i) db[i] = 10.0 * std::log10(std::max(double{powers[static_cast<size_t>(i)]}, 1e-30));
  std::copy(db, db + n, turns.begin());
  std::copy(db, db + n, db + n);
  const auto at = [&](int i) { return db[i]; };
  const double step = 2.0 * M_PI / n;
  const auto [lowest, highest] = std::minmax_element(db, db + n);
  const double best = *highest, range = best - *lowest;
  if (!(range >= options.min_range_db)) return peaks;
  const double keep_within = std::min(std::abs(options.min_relative_db), options.relative_fraction * range);
  const double min_prominence = std::min(options.min_prominence_db, options.prominence_fraction * range);

  for (int i = 0; i < n; ++i) {
    const double v = at(i);
    // Plateaus count once: strictly above the left neighbour, at least the right.
    if (!(v > at(i - 1) && v >= at(i + 1))) continue;
    if (v < best - keep_within) continue;
    if (options.min_power > 0 && powers[static_cast<size_t>(i)] < options.min_power) continue;
    // Prominence: walk each way until higher ground (or once around).
    double left_min = v, right_min = v;
    bool left_higher = false, right_higher = false;
    for (int k = 1; k < n; ++k) {
      if (at(i - k) > v) { left_higher = true; break; }
      left_min = std::min(left_min, at(i - k));
    }
    for (int k = 1; k < n; ++k) {
      if (at(i + k) > v) { right_higher = true; break; }
      right_min = std::min(right_min, at(i + k));
    }
    const double base = left_higher && right_higher ? std::max(left_min, right_min)
                        : left_higher ? left_min : right_higher ? right_min : std::min(left_min, right_min);
    if (v - base < min_prominence) continue;
    // Parabolic refinement in dB.
    const double a = at(i - 1), b = v, c = at(i + 1);
    const double denom = a - 2 * b + c;
    const double offset = denom < 0 ? std::clamp(0.5 * (a - c) / denom, -0.5, 0.5) : 0.0;
    const double peak_db = b - 0.25 * (a - c) * offset;
    // Width at half power (-3.01 dB), linearly interpolated.
    const double half = peak_db - 10.0 * std::log10(2.0);
    const auto edge = [&](int dir) {
      for (int k = 1; k < n / 2; ++k) {
        const double inner = at(i + dir * (k - 1)), outer = at(i + dir * k);
        if (outer < half) return (k - 1 + (inner - half) / (inner - outer)) * step;
      }
      return M_PI;
    };
    Peak p;
    p.azimuth = std::fmod((i + offset) * step + 2 * M_PI, 2 * M_PI);
    p.power = std::pow(10.0, peak_db / 10.0);
    p.width = std::min(2 * M_PI, edge(-1) + edge(+1));
    peaks.push_back(p);
  }
  std::sort(peaks.begin(), peaks.end(), [](const Peak& x, const Peak& y) { return x.power > y.power; });
  if (static_cast<int>(peaks.size()) > options.max_peaks) peaks.resize(static_cast<size_t>(options.max_peaks));
  return peaks;
}

}  // namespace sonomap::doa
