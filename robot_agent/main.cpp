// sonomap-agent: the program on the robot. `sonomap-agent --help` lists the
// commands; `sonomap-agent COMMAND --help` gives each one's options.

#include <cstdio>
#include <cstring>
#include <string>

#include "common/cpu_check.h"
#include "common/map_io.h"
#include "common/version.h"
#include "robot_agent/commands.h"

namespace {

void PrintUsage() {
  std::printf(
      "usage: sonomap-agent COMMAND [options]\n\n"
      "Captures audio and laser data (a simulated world, a recording or a live ALSA microphone array),\n"
      "computes direction-of-arrival audio scans and the robot's pose, and streams\n"
      "them to a Sonomap server.\n\ncommands:\n");
  for (const auto& c : sonomap::agent::Commands()) std::printf("  %-10s %s\n", c.name.c_str(), c.summary.c_str());
  std::printf("\n  --help     this help; COMMAND --help for a command's options\n"
              "  --version  print the version\n");
}

}  // namespace

int main(int argc, char** argv) {
  if (const std::string cpu = sonomap::CpuMismatch(); !cpu.empty()) {
    std::fprintf(stderr, "sonomap-agent: %s\n", cpu.c_str());
    return 1;
  }
  sonomap::SilenceOpenCvLogging();
  if (argc < 2 || std::strcmp(argv[1], "--help") == 0 || std::strcmp(argv[1], "-h") == 0 ||
      std::strcmp(argv[1], "help") == 0) {
    PrintUsage();
    return argc < 2 ? 2 : 0;
  }
  if (std::strcmp(argv[1], "--version") == 0) {
    std::printf("sonomap-agent %s\n", sonomap::kVersion);
    return 0;
  }
  for (const auto& command : sonomap::agent::Commands()) {
    if (command.name != argv[1]) continue;
    std::vector<sonomap::CliOption> options = command.options;
    options.push_back({"help", "", "print this command's help", ""});
    auto args = sonomap::CliArgs::Parse(argc, argv, 2, options);
    if (!args.ok()) {
      std::fprintf(stderr, "sonomap-agent %s: %s\n", argv[1], args.message().c_str());
      return 2;
    }
    if (args->Has("help")) {
      std::printf("usage: sonomap-agent %s %s\n\n%s\n\noptions:\n%s", command.name.c_str(), command.usage.c_str(),
                  command.summary.c_str(), sonomap::FormatOptions(options).c_str());
      return 0;
    }
    if (args->positional().size() > command.max_positional) {
      std::fprintf(stderr, "sonomap-agent %s: unexpected argument \"%s\" (see --help)\n", argv[1],
                   args->positional()[command.max_positional].c_str());
      return 2;
    }
    return command.run(*args);
  }
  std::fprintf(stderr, "sonomap-agent: unknown command \"%s\" (see --help)\n", argv[1]);
  return 2;
}
