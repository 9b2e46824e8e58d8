#pragma once
// `sonomap-agent sources`: the server's mapping engines run offline on frames
// files (one session each, in order, on one site), writing what REST would
// answer for them: every engine's sources and its map as a picture.

#include <vector>

#include "common/cli.h"

namespace sonomap::agent {

extern const std::vector<CliOption> kSourcesOptions;
int RunSources(const CliArgs& args);

}  // namespace sonomap::agent
