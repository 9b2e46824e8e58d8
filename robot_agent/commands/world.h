#pragma once
// `sonomap-agent world`: a scenario drawn at random from the distribution of
// sites in robot_agent/sim/world_generator.h, checked by the validator.

#include <vector>

#include "common/cli.h"

namespace sonomap::agent {

extern const std::vector<CliOption> kWorldOptions;
int RunWorld(const CliArgs& args);

}  // namespace sonomap::agent
