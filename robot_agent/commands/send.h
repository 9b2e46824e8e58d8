#pragma once
// `sonomap-agent send FILE --server URL`: a frames file (an agent's --out, or
// a server's archive of a session past its retention) streamed to a server
// as a new session, through the uplink (spooled, resumed after a lost link).

#include "common/cli.h"

namespace sonomap::agent {

int RunSend(const CliArgs& args);

}  // namespace sonomap::agent
