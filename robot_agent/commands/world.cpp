#include "robot_agent/commands/world.h"

#include <cstdio>
#include <fstream>
#include <string>

#include "common/output_file.h"
#include "robot_agent/sim/world_generator.h"

namespace sonomap::agent {

const std::vector<CliOption> kWorldOptions = {
    {"seed", "N", "the draw (the same seed and class give the same world)", ""},
    {"out", "FILE.json", "the scenario to write (sonomap-scenario/1)", ""},
    {"class", "NAME", "floor plan: room, l_shape, corridor or rooms", "drawn with the seed"},
};

int RunWorld(const CliArgs& args) {
  const auto fail = [](int code, const std::string& message) {
    std::fprintf(stderr, "sonomap-agent world: %s\n", message.c_str());
    return code;
  };
  if (!args.Has("seed")) return fail(2, "--seed N is required (any integer from 0; print it to reproduce the world)");
  const auto out = args.Get("out");
  if (!out) return fail(2, "--out FILE.json is required");
  auto seed = args.GetInt("seed", 0, 0, 1'000'000'000'000'000LL);
  if (!seed.ok()) return fail(2, seed.message());
  if (const Status s = CheckOutputFile("--out", *out, {}, ".json"); !s.ok()) return fail(1, s.message());
  auto world = sim::GenerateWorld(static_cast<uint64_t>(*seed), args.GetOr("class", ""));
  if (!world.ok()) return fail(world.message().rfind("--class", 0) == 0 ? 2 : 1, world.message());
  PendingOutput pending(*out);
  std::ofstream file(pending.path(), std::ios::binary);
  file << *world << "\n";
  file.close();
  if (!file) return fail(1, *out + ": cannot write");
  if (const Status s = pending.Commit(); !s.ok()) return fail(1, s.message());
  std::printf("wrote %s (seed %lld)\n", out->c_str(), *seed);
  return 0;
}

}  // namespace sonomap::agent
