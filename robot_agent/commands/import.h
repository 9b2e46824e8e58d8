#pragma once
// `sonomap-agent import`: a ROS 1 bag of a robot's run to a recording
// directory (robot_agent/bag/bag_import.h; README "Recorded bags").

#include "common/cli.h"

namespace sonomap::agent {

int RunImport(const CliArgs& args);

}  // namespace sonomap::agent
