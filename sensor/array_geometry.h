#pragma once
// Where the microphones are and how fast they are sampled.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "common/status.h"

namespace sonomap {
class JsonReader;
}

namespace sonomap::sensor {

inline constexpr int kMaxMicrophones = 256;
// The largest array a robot carries: every microphone within this distance
// of the array's centroid, metres. (The biggest planar arrays sold are
// about 0.6 m across; a 2 m aperture leaves room for custom builds.)
inline constexpr double kMaxArrayRadius = 1.0;
// Two microphones closer than this are one point, metres (capsules are
// several millimetres wide).
inline constexpr double kMinMicrophoneSpacing = 0.001;

struct ArrayGeometry {
  // Robot frame (x forward, y left, z up from the floor), metres. The array's
  // azimuth frame is the robot frame. Channel i of the audio is microphone i.
  std::vector<Eigen::Vector3d> microphones;
  double sample_rate_hz = 0;

  size_t channels() const { return microphones.size(); }
  // At least 2 and at most kMaxMicrophones finite positions, distinct and
  // within kMaxArrayRadius of their centroid, a rate in [1000, 384000] Hz;
  // the error names the field after `prefix`.
  Status Validate(const std::string& prefix = "") const;
  // The positions alone, for any count (a simulated world may have one
  // microphone): finite, distinct, within kMaxArrayRadius of their centroid.
  Status ValidateLayout(const std::string& prefix = "") const;
};

// Reads a `microphones` list ([[x, y, z], ...], metres) at `path` into
// `array.microphones`: at most kMaxMicrophones, three numbers each. Errors go
// to `reader` and name the entry (recordings' meta.json, array files).
void ReadMicrophones(JsonReader& reader, const void* json_value, const std::string& path, ArrayGeometry& array);

}  // namespace sonomap::sensor
