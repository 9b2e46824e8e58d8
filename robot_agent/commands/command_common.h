#pragma once
// What several of the agent's commands share: the exit codes' messages, the
// simulator's options, and the DoA flags over a session's processing options.

#include <string>
#include <vector>

#include "common/cli.h"
#include "common/pose2.h"
#include "common/status.h"
#include "robot_agent/sim/simulator.h"
#include "sensor/array_geometry.h"
#include "sensor/processing_options.h"

namespace sonomap::agent {

// Exit codes: 1 for a failure (bad input, I/O), 2 for bad usage (README).
// Each prints "sonomap-agent COMMAND: MESSAGE" on stderr.
int Fail(const char* command, const std::string& message);
int Usage(const char* command, const std::string& message);

// "X,Y,YAW_DEG" (metres, metres, degrees) -> a pose; the error names --flag.
Result<Pose2> ParsePoseFlag(const std::string& flag, const std::string& text);

// "a,b,,c" -> {"a", "b", "c"}: a flag's list (--scan TOPIC,...).
std::vector<std::string> SplitCommas(const std::string& text);

// a, then the options of b that a does not already have (by name).
std::vector<CliOption> With(std::vector<CliOption> a, const std::vector<CliOption>& b);

// --seed, --duration, --force, --quiet: the simulator's options.
extern const std::vector<CliOption> kSimOptions;
sim::SimulatorOptions SimOptions(const CliArgs& args, Status& status);

// The command line's --methods (or --method), --azimuths and --sources
// over `options`, validated against the array.
Status ApplyProcessingFlags(const CliArgs& args, const sensor::ArrayGeometry& array, sensor::ProcessingOptions& options);

}  // namespace sonomap::agent
