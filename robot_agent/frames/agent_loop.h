#pragma once
// The agent's main loop: a SensorSource through the FrameBuilder into a list
// of FrameSinks, optionally paced to the sensor clock.

#include <functional>
#include <vector>

#include "common/status.h"
#include "robot_agent/frames/frame_builder.h"
#include "robot_agent/seams/frame_sink.h"
#include "robot_agent/seams/sensor_source.h"

namespace sonomap::frames {

struct AgentLoopOptions {
  bool realtime = false;  // sleep so that chunks go out at the sensor clock's pace
  // Called after each chunk with the seconds of sensor data processed.
  std::function<void(double)> progress;
};

struct AgentLoopSummary {
  uint64_t frames = 0, last_seq = 0;
  double sensor_s = 0;  // seconds of sensor data
};

// Runs until the source ends, then finishes every sink. The first error of a
// sink stops the loop and is returned.
Result<AgentLoopSummary> RunAgentLoop(seams::SensorSource& source, FrameBuilder& builder,
                                      const std::vector<seams::FrameSink*>& sinks, const AgentLoopOptions& options = {});

}  // namespace sonomap::frames
