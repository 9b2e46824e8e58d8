#pragma once
// `sonomap-agent inspect`: a recording directory read in full (every file,
// every sample), with a summary or the first problem found.

#include "common/cli.h"

namespace sonomap::agent {

int RunInspect(const CliArgs& args);

}  // namespace sonomap::agent
