#pragma once
// Peak picking on an audio scan: circular local maxima above a threshold,
// refined by a parabola through the peak and its neighbours (in dB), each with
// its width at half power.

#include <vector>

#include "sensor/audio_scan.h"

namespace sonomap::doa {

using Peak = sensor::DoaPeak;

struct PeakOptions {
  // Keep peaks within this many dB of the scan's strongest peak.
  double min_relative_db = -6.0;
  // A peak must rise this many dB above the higher of the two minima that
  // separate it from higher ground (its prominence).
  double min_prominence_db = 1.0;
  // And, when set (> 0), exceed this absolute power (the scan's unit).
  double min_power = 0.0;
  int max_peaks = 8;
};

// Strongest first. `powers` are evenly spaced over the circle from azimuth 0.
std::vector<Peak> FindPeaks(const std::vector<float>& powers, const PeakOptions& options);

}  // namespace sonomap::doa
