#pragma once
// One 100 ms step of a robot, as the agent makes it and the server's mapping
// engines read it: a pose, one audio scan per configured method, and the
// laser sweeps nearest in time.

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <vector>

#include "common/pose2.h"
#include "common/time.h"
#include "sensor/audio_scan.h"
#include "sensor/laser.h"

namespace sonomap::sensor {

struct Frame {
  uint64_t seq = 0;  // 1, 2, ... within the session
  Time time;         // centre of the audio scans' window
  Pose2 pose;        // world frame, at `time`
  // Over (x, y, theta), units m^2, m rad, rad^2; none = unknown.
  std::optional<Eigen::Matrix3d> covariance;
  std::vector<AudioScan> audio_scans;  // one per method, in the session's order
  std::vector<LaserScan> lasers;
  std::optional<Pose2> true_pose;  // simulated ground truth, for scoring only

  // The scan of `method`, or null when the frame carries none.
  const AudioScan* Scan(DoaMethod method) const {
    for (const auto& s : audio_scans)
      if (s.method == method) return &s;
    return nullptr;
  }
};

}  // namespace sonomap::sensor
