// sonomap-server: ingests the agents' frame streams, keeps the maps in SQLite
// and serves them. This build knows its options and version; the serving
// parts come with the Ingest issue (see README.md, "Status").

#include <cstdio>
#include <cstring>
#include <string>

#include "common/cli.h"
#include "common/cpu_check.h"
#include "common/version.h"

namespace {

const std::vector<sonomap::CliOption> kOptions = {
    {"db", "PATH", "SQLite database file", "./sonomap.db"},
    {"listen", "HOST:PORT", "address to listen on (port 0 picks a free port)", "127.0.0.1:8080"},
    {"auth", "FILE", "token file (required unless listening on loopback)", ""},
    {"web", "DIR", "folder of the browser viewer to serve", ""},
    {"config", "FILE", "server configuration file", ""},
    {"help", "", "print this help and exit", ""},
    {"version", "", "print the version and exit", ""},
};

void PrintUsage() {
  std::printf(
      "usage: sonomap-server [options]\n\n"
      "Ingests the frame streams of a fleet of robots, keeps persistent sound maps in\n"
      "SQLite and serves them over REST and WebSockets.\n\noptions:\n%s",
      sonomap::FormatOptions(kOptions).c_str());
}

}  // namespace

int main(int argc, char** argv) {
  if (const std::string cpu = sonomap::CpuMismatch(); !cpu.empty()) {
    std::fprintf(stderr, "sonomap-server: %s\n", cpu.c_str());
    return 1;
  }
  auto args = sonomap::CliArgs::Parse(argc, argv, 1, kOptions);
  if (!args.ok()) {
    std::fprintf(stderr, "sonomap-server: %s\n", args.message().c_str());
    return 2;
  }
  if (args->Has("help")) {
    PrintUsage();
    return 0;
  }
  if (args->Has("version")) {
    std::printf("sonomap-server %s\n", sonomap::kVersion);
    return 0;
  }
  std::fprintf(stderr, "sonomap-server: serving is not built yet (Ingest issue); see --help\n");
  return 1;
}
