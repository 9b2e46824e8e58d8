#include "robot_agent/seams/sensor_source.h"

namespace sonomap::seams {

void SensorChunk::Clear() {
  audio.clear();
  odometry.clear();
  ground_truth.clear();
  sweeps.clear();
  samples = 0;
}

}  // namespace sonomap::seams
