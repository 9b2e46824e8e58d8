#pragma once
// One audio scan: direction-of-arrival power per azimuth over one window,
// with its peaks.

#include <vector>

#include "common/pose2.h"
#include "common/time.h"
#include "sensor/processing_options.h"

namespace sonomap::sensor {

struct DoaPeak {
  double azimuth = 0;  // radians, robot frame, [0, 2 pi)
  double power = 0;    // in the scan's unit, at the refined maximum
  double width = 0;    // radians, full width at half power
};

struct AudioScan {
  DoaMethod method = DoaMethod::kSrp;
  // true: powers are the band's mean-square pressure in Pa^2 (SRP, see
  // robot_agent/doa/doa_pipeline.h); false: dimensionless (SRP-PHAT
  // coherence, MUSIC pseudo-power), comparable within a scan only.
  bool calibrated = false;
  double band_min_hz = 0, band_max_hz = 0;  // the STFT bins actually used
  double azimuth_start = 0;                 // azimuth i = azimuth_start + 2 pi i / powers.size()
  std::vector<float> powers;
  std::vector<DoaPeak> peaks;  // strongest first; may be empty
  // Sensor time of the first and the last sample the scan used.
  Time window_start, window_end;

  double Azimuth(size_t i) const {
    return azimuth_start + kTwoPi * static_cast<double>(i) / static_cast<double>(powers.size());
  }
};

}  // namespace sonomap::sensor
