#pragma once
// Where the agent's frames go (as ODAS's snk_* and Cartographer's
// points_processor): a frames file (robot_agent/io/frame_file_sink.h), the uplink
// to a server (robot_agent/uplink/uplink.h), or anything else. The agent loop
// (robot_agent/frames/agent_loop.h) hands every frame to every sink in order,
// then calls Finish. The other seam of the agent, beside SensorSource.

#include <cstdint>

#include "common/status.h"
#include "sensor/frame.h"

namespace sonomap::seams {

class FrameSink {
 public:
  virtual ~FrameSink() = default;
  virtual Status Write(const sensor::Frame& frame) = 0;
  // After the last frame (seq `last_seq`, 0 when there was none): complete
  // the output (an EndSession, a closed file, every frame acknowledged).
  virtual Status Finish(uint64_t last_seq) = 0;
};

}  // namespace sonomap::seams
