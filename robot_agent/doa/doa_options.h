#pragma once
// Direction-of-arrival processing parameters, validated in one place
// (Cartographer style: built once, stored const by the classes that use them).
//
// Frames: microphone positions and azimuths are in the robot frame (x
// forward, y left); azimuth 0 = +x, counter-clockwise, radians unless _deg.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "common/status.h"

namespace sonomap::doa {

enum class Method { kSrp, kSrpPhat, kMusic };

const char* MethodName(Method m);  // "srp", "srp_phat", "music"
Result<Method> ParseMethod(const std::string& name);

struct DoaOptions {
  Method method = Method::kSrp;
  double fs = 48000;                    // Hz
  std::vector<Eigen::Vector3d> mics;    // robot frame, metres
  double window_s = 0.025;              // STFT window (periodic Hann)
  double hop_s = 0.010;                 // STFT hop
  int frames_per_scan = 10;             // L: STFT frames averaged per scan
  double band_min_hz = 1000;
  double band_max_hz = 5000;
  int azimuths = 360;                   // evenly spaced from 0
  int music_sources = 0;                // signal-subspace size; 0 = estimate (MDL)
  double speed_of_sound = 343.0;        // m/s

  int window_samples() const;
  int hop_samples() const;
  // First and last STFT bin (inclusive) inside the band.
  int bin_min() const;
  int bin_max() const;
  int bins() const { return bin_max() - bin_min() + 1; }
  // Checks every field and their combinations; the error names the field.
  Status Validate() const;
};

}  // namespace sonomap::doa
