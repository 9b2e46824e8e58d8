#pragma once
// `sonomap-agent frames`: a frames file summarised, or one CSV line per frame
// and audio scan; every frame is checked as the server would check it.

#include "common/cli.h"

namespace sonomap::agent {

int RunFrames(const CliArgs& args);

}  // namespace sonomap::agent
