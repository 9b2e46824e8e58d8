#pragma once
// Laser range finders: how one is mounted, and one sweep.

#include <string>
#include <vector>

#include "common/pose2.h"
#include "common/status.h"
#include "common/time.h"

namespace sonomap::sensor {

inline constexpr int kMaxLaserRays = 100000;
inline constexpr double kMaxLaserRange = 1000.0;  // metres

struct LaserMounting {
  std::string name;               // [a-z0-9_-]+, unique per robot
  Pose2 pose;                     // in the robot frame
  double height = 0.3;            // metres above the floor
  double fov = kTwoPi * 0.75;     // radians, centred on the pose's yaw
  int rays = 1080;                // evenly spaced across the field of view
  double max_range = 30.0;        // metres
  double range_noise_std = 0.01;  // metres (the datasheet's; the simulator applies it)
  double rate_hz = 40.0;          // sweeps per second

  // The step its ranges travel in, metres: whole millimetres, the largest
  // not over 0.49 range_noise_std (at least 1 mm). Rounding has an RMS error
  // of step / sqrt(12), so it adds at most 1 % to the range noise, and it
  // drops the digits that are only noise before the uplink compresses a
  // frame (about 2 bits a ray for a 10 mm laser).
  double RangeResolution() const;
  // Ranges rounded to RangeResolution(); +inf (no return) stays.
  void RoundRanges(std::vector<float>& ranges) const;

  // Angle of ray i in the laser frame.
  double RayAngle(int i) const { return -fov / 2 + (rays > 1 ? fov * i / (rays - 1) : 0.0); }
  double AngleIncrement() const { return rays > 1 ? fov / (rays - 1) : 0.0; }
  Status Validate(const std::string& prefix = "") const;
};

// One sweep, self-describing as it travels in a Frame: ranges[i] is along
// angle_min + i * angle_increment in the laser frame, whose pose in the robot
// frame is `mounting`; +inf means no return within range_max (REP 117).
struct LaserScan {
  std::string name;
  Pose2 mounting;
  double angle_min = 0;
  double angle_increment = 0;
  double range_max = 0;
  Time time;
  std::vector<float> ranges;
};

}  // namespace sonomap::sensor
