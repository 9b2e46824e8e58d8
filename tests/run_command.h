#pragma once
// Runs a command line through the shell, as a user would, and returns its
// exit code and everything it printed (stdout and stderr together).

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <memory>
#include <string>

namespace sonomap::testing {

struct CommandOutput {
  int code = -1;
  std::string text;
};

inline CommandOutput RunCommand(const std::string& command_line) {
  const std::string command = command_line + " 2>&1";
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(popen(command.c_str(), "r"), pclose);
  CommandOutput out;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), pipe.get())) > 0) out.text.append(buf.data(), n);
  const int status = pclose(pipe.release());
  out.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return out;
}

}  // namespace sonomap::testing
