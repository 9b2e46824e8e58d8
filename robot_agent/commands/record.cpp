#include "robot_agent/commands/record.h"

#include <cstdio>
#include <filesystem>
#include <optional>

#include "common/output_file.h"
#include "common/pose2.h"
#include "robot_agent/commands/command_common.h"
#include "robot_agent/io/recording.h"
#include "robot_agent/progress.h"
#include "robot_agent/sim/simulated_source.h"

namespace sonomap::agent {

namespace fs = std::filesystem;

namespace {

struct RecordSummary {
  double simulated_s = 0, wall_s = 0, odometry_drift_m = 0;
  size_t channels = 0, sweeps = 0;
  double fs = 0;
};

// Writes any sensor source (a simulation, a recording, live capture) into a recording directory.
Result<RecordSummary> Record(seams::SensorSource& source, const std::string& out_dir, bool replace, bool quiet) {
  const auto& setup = source.setup();
  auto writer = io::RecordingWriter::Create(out_dir, setup, replace);
  if (!writer.ok()) return writer.status();
  RecordSummary summary;
  summary.channels = setup.array.channels();
  summary.fs = setup.array.sample_rate_hz;
  Progress progress("recording " + setup.name, setup.expected_duration_s, quiet);
  seams::SensorChunk chunk;
  std::optional<Pose2> last_truth, last_odometry;
  while (true) {
    auto more = source.Next(chunk);
    if (!more.ok()) return more.status();
    if (!*more) break;
    SONOMAP_RETURN_IF_ERROR((*writer)->Write(chunk));
    summary.sweeps += chunk.sweeps.size();
    if (!chunk.ground_truth.empty()) last_truth = chunk.ground_truth.back().pose;
    if (!chunk.odometry.empty()) last_odometry = chunk.odometry.back().pose;
    summary.simulated_s = ToSeconds(chunk.start - setup.start_time) + static_cast<double>(chunk.samples) / summary.fs;
    progress.Update(summary.simulated_s);
  }
  SONOMAP_RETURN_IF_ERROR((*writer)->Close());
  progress.Finish(summary.simulated_s);
  summary.wall_s = progress.Elapsed();
  if (last_truth && last_odometry) summary.odometry_drift_m = (last_truth->translation() - last_odometry->translation()).norm();
  return summary;
}

void PrintSummary(const std::string& out, const RecordSummary& s) {
  uintmax_t bytes = 0;
  std::error_code ec;  // the summary is best effort: a file that cannot be listed counts 0
  for (fs::directory_iterator it(out, ec), end; !ec && it != end; it.increment(ec))
    if (std::error_code file_ec; it->is_regular_file(file_ec))
      if (const uintmax_t size = it->file_size(file_ec); !file_ec) bytes += size;
  std::printf("wrote %s: %.1f s of audio, %zu channels at %.0f Hz, %zu laser sweeps, %.1f MB\n", out.c_str(),
              s.simulated_s, s.channels, s.fs, s.sweeps, static_cast<double>(bytes) / 1e6);
  std::printf("simulated %.1f s in %.1f s (%.1fx real time); odometry drift at the end %.3f m\n", s.simulated_s,
              s.wall_s, s.wall_s > 0 ? s.simulated_s / s.wall_s : 0.0, s.odometry_drift_m);
}


}  // namespace

int RunRecord(const CliArgs& args) {
  const auto scenario = args.Get("scenario");
  const auto out = args.Get("out");
  if (!scenario || !out) return Usage("record", "--scenario FILE and --out DIR are required (see --help)");
  Status status;
  const auto options = SimOptions(args, status);
  if (!status.ok()) return Fail("record", status.message());
  if (const Status s = CheckOutputPath("--out", *out, {*scenario}, args.Has("force")); !s.ok())
    return Fail("record", s.message());
  auto source = sim::OpenSimulation(*scenario, options);
  if (!source.ok()) return Fail("record", source.message());
  auto summary = Record(**source, *out, args.Has("force"), args.Has("quiet"));
  if (!summary.ok()) return Fail("record", summary.message());
  PrintSummary(*out, *summary);
  return 0;
}

}  // namespace sonomap::agent
