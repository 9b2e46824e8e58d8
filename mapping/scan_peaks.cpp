#include "mapping/scan_peaks.h"

#include <algorithm>
#include <cmath>

namespace sonomap::mapping {

const std::vector<size_t>& ScanPeakFinder::Find(const std::vector<float>& powers, double prominence_db) {
  peaks_.clear();
  const auto n = static_cast<long>(powers.size());
  if (n < 3) return peaks_;
  const double ratio = std::pow(10.0, prominence_db / 10.0);
  const long window = std::max<long>(1, n / 8);
  const auto at = [&](long i) { return powers[static_cast<size_t>(((i % n) + n) % n)]; };
  // Sliding minima of `window` values over the scan extended by a window on
  // either side: window_min_[j] = min of at(j - window) .. at(j - 1).
  const long extended = n + 2 * window;
  window_min_.assign(static_cast<size_t>(n + window + 1), 0.0f);
  window_deque_.clear();
  for (long i = 0; i < extended; ++i) {
    const float v = at(i - window);
    while (!window_deque_.empty() && at(window_deque_.back() - window) >= v) window_deque_.pop_back();
    window_deque_.push_back(i);
    if (window_deque_.front() <= i - window) window_deque_.pop_front();
    if (i >= window - 1 && i - window + 1 <= n + window)
      window_min_[static_cast<size_t>(i - window + 1)] = at(window_deque_.front() - window);
  }
  for (long k = 0; k < n; ++k) {
    const float p = at(k);
    if (!(p > at(k - 1) && p >= at(k + 1))) continue;
    // The window before k starts at k - window (index k of window_min_), the
    // one after at k + 1 (index k + window + 1).
    const float left = window_min_[static_cast<size_t>(k)], right = window_min_[static_cast<size_t>(k + window + 1)];
    if (p >= ratio * std::max(left, right)) peaks_.push_back(static_cast<size_t>(k));
  }
  return peaks_;
}

}  // namespace sonomap::mapping
