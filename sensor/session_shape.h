#pragma once
// What a session declared in its Hello, in native types: the shape every
// frame of the session must have (wire/validation.h checks frames against
// it) and what the mapping engines know of a frame's session (its array,
// processing and lasers).

#include <cstdint>
#include <string>
#include <vector>

#include "sensor/array_geometry.h"
#include "sensor/laser.h"
#include "sensor/processing_options.h"

namespace sonomap::sensor {

struct SessionShape {
  ArrayGeometry array;
  ProcessingOptions processing;  // processing.methods: the audio scans of every frame, in order
  std::vector<LaserMounting> lasers;  // in the Hello's order
  uint32_t azimuths = 0;
  std::vector<uint32_t> laser_rays;  // per declared laser, in the Hello's order
  std::vector<std::string> laser_names;
};

}  // namespace sonomap::sensor
