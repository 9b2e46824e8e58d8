#pragma once
// `sonomap-agent doa`: the direction-of-arrival scans of a recording, as a
// CSV and an azimuth-time plot.

#include "common/cli.h"

namespace sonomap::agent {

int RunDoa(const CliArgs& args);

}  // namespace sonomap::agent
