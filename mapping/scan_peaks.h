#pragma once
// The engines' own peak finder on an audio scan: every local maximum that
// stands `prominence_db` above the lower of the two minima within an eighth
// of the circle (45°) on either side. Each audible source, not only those
// near the loudest: the agent's peak list keeps peaks relative to the
// strongest, and a source twice as far away is 6 dB down.
//
// O(n) whatever the scan (sliding minima with a monotonic deque), so a noisy
// scan with thousands of local maxima costs no more than a clean one. The
// finder keeps its scratch buffers: one per engine, not shared across
// threads.

#include <cstddef>
#include <deque>
#include <vector>

namespace sonomap::mapping {

class ScanPeakFinder {
 public:
  // Indices into `powers` (a circular scan, linear power, n >= 3) of its
  // prominent local maxima, in index order. The reference stays valid until
  // the next call.
  const std::vector<size_t>& Find(const std::vector<float>& powers, double prominence_db);

 private:
  std::vector<size_t> peaks_;
  std::vector<float> window_min_;
  std::deque<long> window_deque_;
};

}  // namespace sonomap::mapping
