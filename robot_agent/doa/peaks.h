#pragma once
// Peak picking on an audio scan: circular local maxima above a threshold,
// refined by a parabola through the peak and its neighbours (in dB), each with
// its width at half power.

#include <vector>

namespace sonomap::doa {

struct Peak {
  double azimuth = 0;  // radians, [0, 2 pi)
  double power = 0;    // the scan's unit, at the refined maximum
  double width = 0;    // radians, full width at half power
};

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

// The ray-tracing paper's rule: a higher threshold where reverberation is
// strong, i.e. when many occupied cells are near the robot.
inline double ThresholdNearObstacles(int occupied_cells_nearby, int crowded_at, double threshold_low,
                                     double threshold_high) {
  return occupied_cells_nearby >= crowded_at ? threshold_high : threshold_low;
}

// Strongest first. `powers` are evenly spaced over the circle from azimuth 0.
std::vector<Peak> FindPeaks(const std::vector<float>& powers, const PeakOptions& options);

}  // namespace sonomap::doa
