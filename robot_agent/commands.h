#pragma once
// The sonomap-agent subcommands. Each one parses its own options and returns
// the process exit code (0 ok, 1 failure, 2 bad usage).

#include <string>
#include <vector>

#include "common/cli.h"

namespace sonomap::agent {

struct Command {
  std::string name;
  std::string summary;
  std::string usage;  // after "sonomap-agent NAME"
  std::vector<CliOption> options;
  int (*run)(const CliArgs& args);
  size_t max_positional = 0;  // positional arguments the command takes
};

const std::vector<Command>& Commands();

}  // namespace sonomap::agent
