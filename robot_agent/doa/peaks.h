#pragma once
// Peak picking on an audio scan: circular local maxima above a threshold,
// refined by a parabola through the peak and its neighbours (in dB), each with
// its width at half power.

#include <vector>

#include "sensor/audio_scan.h"

namespace sonomap::doa {

using Peak = sensor::DoaPeak;

// The rules are relative to each scan's own range R (its maximum minus its
// minimum, in dB) as well as absolute: a MUSIC pseudo-spectrum in a
// reverberant room can span well under 1 dB and still point the right way,
// while an SRP scan in a dry room spans 20 dB. A peak is kept when it is
// within min(|min_relative_db|, relative_fraction * R) of the strongest and
// its prominence is at least min(min_prominence_db, prominence_fraction * R).
// So a scan that is not flat always has its strongest peak, and a flat one
// (R below min_range_db) has none.
struct PeakOptions {
  // Keep peaks within this many dB of the scan's strongest peak...
  double min_relative_db = -6.0;
  double relative_fraction = 0.5;  // ...or within this fraction of R, if nearer.
  // A peak must rise this many dB above the higher of the two minima that
  // separate it from higher ground (its prominence)...
  double min_prominence_db = 1.0;
  double prominence_fraction = 0.1;  // ...or this fraction of R, if less.
  double min_range_db = 0.01;        // a flatter scan has no direction

  // And, when set (> 0), exceed this absolute power (the scan's unit).
  double min_power = 0.0;
  int max_peaks = 8;
};

// Strongest first. `powers` are evenly spaced over the circle from azimuth 0.
std::vector<Peak> FindPeaks(const std::vector<float>& powers, const PeakOptions& options);

}  // namespace sonomap::doa
