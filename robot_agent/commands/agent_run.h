#pragma once
// `sonomap-agent simulate`, `replay`, `live` and `demo`: the frame pipeline over a
// sensor source (a simulation, a recording, a live array), into a frames file and/or the
// uplink to a server; and the uplink's opening, which `send` shares.

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "common/cli.h"
#include "proto/sonomap/v1/agent.pb.h"
#include "robot_agent/uplink/uplink.h"

namespace sonomap::agent {

// The uplink's options (--server and what goes with it), and those of the
// frame pipeline and its sinks (simulate, replay), which include them.
extern const std::vector<CliOption> kUplinkOptions;
extern const std::vector<CliOption> kFrameOptions;
int RunReplay(const CliArgs& args);
int RunDemo(const CliArgs& args);
int RunSimulate(const CliArgs& args);
int RunLive(const CliArgs& args);
int RunRos(const CliArgs& args);

// The uplink to --server for `hello` (its site and robot from --site and
// --robot, else the Hello's own; the token from --token, --token-file or
// $SONOMAP_TOKEN), the spool checked against `inputs` and `frames_out`.
// Returns 0 with `uplink` started, or the exit code after saying why.
int OpenUplink(const char* command, const CliArgs& args, v1::Hello hello, const std::vector<std::string>& inputs,
               const std::string& frames_out, std::unique_ptr<uplink::Uplink>& uplink);
// Without --server: the uplink's flags are a usage error (exit code), else 0.
int RefuseUplinkFlags(const char* command, const CliArgs& args);
void PrintUplinkSummary(const uplink::UplinkStats& stats, std::chrono::steady_clock::time_point wall_start);

}  // namespace sonomap::agent
