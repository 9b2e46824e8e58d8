// Fuzz target: the scenario parser (robot_agent/scenarios/FORMAT.md). Any
// text is a scenario or an error naming the field; never a crash, and never
// a world too large to build (the parser bounds sizes first).
#include <cstddef>
#include <cstdint>
#include <string>

#include "robot_agent/sim/scenario.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  (void)sonomap::sim::ParseScenario(text, "fuzz.json");
  return 0;
}
