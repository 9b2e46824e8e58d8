#include "robot_agent/commands/command_common.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace sonomap::agent {

int Fail(const char* command, const std::string& message) {
  std::fprintf(stderr, "sonomap-agent %s: %s\n", command, message.c_str());
  return 1;
}

int Usage(const char* command, const std::string& message) {
  std::fprintf(stderr, "sonomap-agent %s: %s\n", command, message.c_str());
  return 2;
}

// "X,Y,YAW_DEG" -> a pose (metres, metres, degrees).
Result<Pose2> ParsePoseFlag(const std::string& flag, const std::string& text) {
  double v[3];
  size_t at = 0;
  for (int i = 0; i < 3; ++i) {
    const size_t comma = i < 2 ? text.find(',', at) : text.size();
    if (comma == std::string::npos) break;
    auto number = ParseNumber(text.substr(at, comma - at));
    if (!number.ok() || !std::isfinite(*number)) break;
    v[i] = *number;
    at = comma + 1;
    if (i == 2) return Pose2{v[0], v[1], DegToRad(v[2])};
  }
  return Status::Error("--" + flag + ": expected X,Y,YAW_DEG (metres, metres, degrees), got \"" + text + "\"");
}

std::vector<std::string> SplitCommas(const std::string& text) {
  std::vector<std::string> out;
  size_t at = 0;
  while (at <= text.size()) {
    const size_t comma = std::min(text.find(',', at), text.size());
    if (comma > at) out.push_back(text.substr(at, comma - at));
    at = comma + 1;
  }
  return out;
}

std::vector<CliOption> With(std::vector<CliOption> a, const std::vector<CliOption>& b) {
  for (const auto& option : b)
    if (std::none_of(a.begin(), a.end(), [&](const CliOption& o) { return o.name == option.name; }))
      a.push_back(option);
  return a;
}

const std::vector<CliOption> kSimOptions = {
    {"seed", "N", "random seed", "the scenario's"},
    {"duration", "S", "simulated seconds, at most 3600 without --force", "until the path ends"},
    {"force", "", "allow runs over 3600 s (up to 7 days); with record, replace an existing recording", ""},
    {"quiet", "", "no progress output", ""},
};

sim::SimulatorOptions SimOptions(const CliArgs& args, Status& status) {
  sim::SimulatorOptions options;
  auto seed = args.GetInt("seed", 0, 0, std::numeric_limits<int64_t>::max());
  auto duration = args.GetDouble("duration", 0);
  if (!seed.ok()) status = seed.status();
  else if (args.Has("seed")) options.seed = static_cast<uint64_t>(*seed);
  if (!duration.ok()) status = duration.status();
  else if (args.Has("duration")) {
    // A frame is 0.1 s, and its scan needs a window of audio more: anything
    // shorter writes no frame at all.
    if (!(*duration >= 0.2))
      status = Status::Error("--duration: expected at least 0.2 s (one frame and its audio window), got " + *args.Get("duration"));
    options.duration_s = *duration;
  }
  options.force = args.Has("force");
  return options;
}

Status ApplyProcessingFlags(const CliArgs& args, const sensor::ArrayGeometry& array, sensor::ProcessingOptions& options) {
  if (const auto list = args.Get("methods")) {
    auto methods = sensor::ParseMethods(*list);
    if (!methods.ok()) return Status::Error("--methods: " + methods.message());
    options.methods = *methods;
  }
  if (const auto m = args.Get("method")) {
    auto method = sensor::ParseMethod(*m);
    if (!method.ok()) return Status::Error("--method: " + method.message());
    options.methods = {*method};
  }
  auto azimuths = args.GetInt("azimuths", options.azimuths, 4, sensor::kMaxAzimuths);
  if (!azimuths.ok()) return azimuths.status();
  auto sources = args.GetInt("sources", options.music_sources, 0, static_cast<long long>(array.channels()) - 1);
  if (!sources.ok()) return sources.status();
  options.azimuths = static_cast<int>(*azimuths);
  options.music_sources = static_cast<int>(*sources);
  return options.Validate(array);
}

}  // namespace sonomap::agent
