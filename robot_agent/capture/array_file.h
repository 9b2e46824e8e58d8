#pragma once
// A microphone array described for live capture (format sonomap-array/1,
// robot_agent/arrays/README.md): where each channel's microphone is and how
// loud a full-scale sample is.
//
//   {"format": "sonomap-array/1", "name": "...", "description": "...",
//    "fs": 48000, "full_scale_pa": 20.0,
//    "microphones": [[x, y, z], ...],     // metres, robot frame
//    "device_channels": 6,                // optional: what the device
//    "channel_map": [1, 2, 3, 4],         // delivers, and which channel
//                                         // (from 0) is microphone i;
//                                         // default: channel i is mic i
//    "channels": "which channel is which, and how it was checked",
//    "processing": {...}}                 // optional: the DoA defaults for
//                                         // this array (FORMAT.md's block)
//
// The positions are the recording format's `microphones`: the robot frame
// (x forward, y left, z up), so an array mounted off the robot's centre is
// described where it is mounted.

#include <string>
#include <vector>

#include "common/status.h"
#include "sensor/array_geometry.h"
#include "sensor/processing_options.h"

namespace sonomap::capture {

inline constexpr const char* kArrayFormat = "sonomap-array/1";

struct ArrayFile {
  std::string name, description, channels;
  sensor::ArrayGeometry array;  // positions and rate
  double full_scale_pa = 0;     // Pa of a full-scale sample (> 0)
  sensor::ProcessingOptions processing;  // the file's, over the defaults
  int device_channels = 0;               // channels the device delivers (>= microphones)
  std::vector<int> channel_map;          // microphone i is device channel channel_map[i]
};

// Every error names the file and the field.
Result<ArrayFile> LoadArrayFile(const std::string& path);

}  // namespace sonomap::capture
