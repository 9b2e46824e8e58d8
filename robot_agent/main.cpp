#include <cstdio>
#include <cstring>
#include "common/version.h"
int main(int argc, char** argv) {
  if (argc > 1 && std::strcmp(argv[1], "--version") == 0) { std::printf("sonomap-agent %s\n", sonomap::kVersion); return 0; }
  std::printf("usage: sonomap-agent COMMAND [options]\n");
  return 0;
}
