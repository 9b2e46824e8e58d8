#pragma once
// `sonomap-agent record`: a scenario simulated into a recording directory
// (robot_agent/README.md, "Recording format"), to replay or to listen to.

#include "common/cli.h"

namespace sonomap::agent {

int RunRecord(const CliArgs& args);

}  // namespace sonomap::agent
