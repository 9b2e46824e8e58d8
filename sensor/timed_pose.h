#pragma once
// A pose at a time (odometry, ground truth, localisation estimates).

#include "common/pose2.h"
#include "common/time.h"

namespace sonomap::sensor {

struct TimedPose {
  Time time;
  Pose2 pose;
};

}  // namespace sonomap::sensor
