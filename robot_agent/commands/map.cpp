#include "robot_agent/commands/map.h"

#include <cstdio>
#include <filesystem>

#include "common/map_io.h"
#include "common/output_file.h"
#include "robot_agent/commands/command_common.h"
#include "robot_agent/sim/scenario.h"
#include "robot_agent/sim/world.h"

namespace sonomap::agent {

namespace fs = std::filesystem;

int RunMap(const CliArgs& args) {
  const auto scenario_path = args.Get("scenario");
  const auto out = args.Get("out");
  if (!scenario_path || !out) return Usage("map", "--scenario FILE and --out FILE.yaml are required (see --help)");
  // The YAML, and beside it the PGM (map_server's) and the PNG (for people).
  const auto beside = [&](const char* extension) {
    return (fs::path(*out).parent_path() / (fs::path(*out).stem().string() + extension)).string();
  };
  const std::string png = beside(".png");
  for (const std::string& path : {*out, beside(".pgm"), png})
    if (const Status s = CheckOutputFile("--out", path, {*scenario_path}); !s.ok()) return Fail("map", s.message());
  if (const Status s = CheckDistinctOutputs({{"--out", *out}, {"--out (its PGM)", beside(".pgm")}, {"--out (its PNG)", png}}); !s.ok())
    return Fail("map", s.message());
  auto scenario = sim::LoadScenario(*scenario_path);
  if (!scenario.ok()) return Fail("map", scenario.message());
  const sim::World world(*scenario);
  const Status saved = SaveMap(world.prior_map(), *out);
  if (!saved.ok()) return Fail("map", saved.message());
  std::vector<Eigen::Vector2d> planned = {scenario->robot.start.translation()};
  planned.insert(planned.end(), scenario->robot.path.begin(), scenario->robot.path.end());
  std::vector<MapMarker> sources;
  for (const auto& s : scenario->sources) sources.push_back({s.id, s.position});
  if (const Status s = SaveMapPng(world.prior_map(), png, planned, sources); !s.ok()) return Fail("map", s.message());
  const auto& grid = world.prior_map();
  size_t counts[3] = {};
  for (Cell c : grid.cells()) ++counts[c == Cell::kFree ? 0 : c == Cell::kOccupied ? 1 : 2];
  std::printf("wrote %s: %d x %d cells at %.3f m, %zu free, %zu occupied, %zu unknown\n", out->c_str(), grid.width(),
              grid.height(), grid.resolution(), counts[0], counts[1], counts[2]);
  std::printf("wrote %s: the map with the planned path and the sources\n", png.c_str());
  return 0;
}

}  // namespace sonomap::agent
