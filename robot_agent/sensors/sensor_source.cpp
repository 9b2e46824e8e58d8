#include "robot_agent/sensors/sensor_source.h"

namespace sonomap::sensors {

void SensorChunk::Clear() {
  audio.clear();
  odometry.clear();
  ground_truth.clear();
  sweeps.clear();
  samples = 0;
}

}  // namespace sonomap::sensors
