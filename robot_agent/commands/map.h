#pragma once
// `sonomap-agent map`: a scenario's prior occupancy grid in the ROS map_server
// format (YAML and PGM), and a PNG of it for people.

#include "common/cli.h"

namespace sonomap::agent {

int RunMap(const CliArgs& args);

}  // namespace sonomap::agent
