#pragma once
// A recording directory as a SensorSource (robot_agent/seams): chunks of
// 10 ms of audio with the poses and sweeps stamped in them. Validated on open
// (RecordingReader::Open).

#include <memory>
#include <string>

#include "common/status.h"
#include "robot_agent/seams/sensor_source.h"

namespace sonomap::io {

Result<std::unique_ptr<seams::SensorSource>> OpenRecording(const std::string& dir);

}  // namespace sonomap::io
