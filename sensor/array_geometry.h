#pragma once
// Where the microphones are and how fast they are sampled.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "common/status.h"

namespace sonomap::sensor {

inline constexpr int kMaxMicrophones = 256;

struct ArrayGeometry {
  // Robot frame (x forward, y left, z up from the floor), metres. The array's
  // azimuth frame is the robot frame. Channel i of the audio is microphone i.
  std::vector<Eigen::Vector3d> microphones;
  double sample_rate_hz = 0;

  size_t channels() const { return microphones.size(); }
  // At least 2 and at most kMaxMicrophones finite positions, a rate in
  // [1000, 384000] Hz; the error names the field after `prefix`.
  Status Validate(const std::string& prefix = "") const;
};

}  // namespace sonomap::sensor
