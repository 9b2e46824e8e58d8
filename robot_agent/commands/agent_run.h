#pragma once
// `sonomap-agent simulate`, `replay`, `live` and `demo`: the frame pipeline over a
// sensor source (a simulation, a recording, a live array), into a frames file and/or the
// uplink to a server.

#include "common/cli.h"

namespace sonomap::agent {

// The options of the frame pipeline and its sinks (simulate, replay).
extern const std::vector<CliOption> kFrameOptions;
int RunReplay(const CliArgs& args);
int RunDemo(const CliArgs& args);
int RunSimulate(const CliArgs& args);
int RunLive(const CliArgs& args);
int RunRos(const CliArgs& args);

}  // namespace sonomap::agent
