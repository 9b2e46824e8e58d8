#pragma once
// `sonomap-agent send FILE --server URL`: a frames file (an agent's --out, or
// a server's archive of a session past its retention) streamed to a server
// as a new session, through the uplink (spooled, resumed after a lost link).

#include <vector>

#include "common/cli.h"

namespace sonomap::agent {

// The uplink's options (agent_run.h), the site and robot the file's own by default.
std::vector<CliOption> SendOptions();
int RunSend(const CliArgs& args);

}  // namespace sonomap::agent
