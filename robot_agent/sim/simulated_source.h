#pragma once
// The simulator as a SensorSource (robot_agent/seams/sensor_source.h).

#include <memory>
#include <string>

#include "common/status.h"
#include "robot_agent/seams/sensor_source.h"
#include "robot_agent/sim/simulator.h"

namespace sonomap::sim {

// Loads and simulates `scenario_path`; the session starts now (wall clock).
Result<std::unique_ptr<seams::SensorSource>> OpenSimulation(const std::string& scenario_path,
                                                              const SimulatorOptions& options);

}  // namespace sonomap::sim
