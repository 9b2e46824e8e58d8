#include "robot_agent/commands/frames.h"

#include <algorithm>
#include <cstdio>
#include <optional>

#include "robot_agent/commands/command_common.h"
#include "wire/frame_file.h"
#include "robot_agent/outputs.h"
#include "wire/sensor_conversions.h"

namespace sonomap::agent {

int RunFrames(const CliArgs& args) {
  std::optional<std::string> path = args.Get("file");
  if (!path && !args.positional().empty()) path = args.positional()[0];
  if (!path) return Usage("frames", "a frames file is required: frames FILE or --file FILE (see --help)");
  auto session = wire::FrameFileSession::Open(*path);
  if (!session.ok()) return Fail("frames", session.message());
  const bool csv = args.Has("csv");
  const bool allow_truncated = args.Has("allow-truncated");
  if (csv) std::printf("%s\n", FramesCsvHeader());
  v1::Frame f;
  uint64_t frames = 0;
  int64_t first_ns = 0, last_ns = 0;
  std::string methods;
  size_t lasers = 0, azimuths = 0;
  double sum_peaks = 0;
  std::string damage;  // why the file is not a whole session
  while (true) {  // every frame is checked as the server would
    auto more = (*session)->Next(f);
    if (!more.ok()) damage = more.message();
    if (!more.ok() || !*more) break;
    if (frames++ == 0) first_ns = f.time_unix_ns();
    last_ns = f.time_unix_ns();
    lasers = static_cast<size_t>(f.lasers_size());
    methods.clear();
    for (const auto& scan : f.audio_scans()) {
      const auto method = sensor::FromProto(scan.method());
      methods += (methods.empty() ? "" : ",") + std::string(method.ok() ? sensor::MethodName(*method) : "unknown");
      azimuths = sensor::ScanPowerCount(scan);
      sum_peaks += scan.peaks_size();
    }
    if (csv) PrintFramesCsv(stdout, f, (*session)->hello().started_at_unix_ns());
  }
  const int64_t start_ns = (*session)->hello().started_at_unix_ns();
  const std::string description = (*session)->hello().source_description();
  if (!csv && frames == 0) {
    std::printf("%s: no frames (%s)%s\n", path->c_str(), description.c_str(), damage.empty() ? "" : " (read up to the damage)");
  } else if (!csv) {
    const size_t scans_per_frame = std::max<size_t>(1, static_cast<size_t>(std::count(methods.begin(), methods.end(), ',')) + 1);
    std::printf("%s: %llu frames (%s), t = %.2f .. %.2f s, scans %s of %zu azimuths, %zu laser scans per frame, "
                "%.1f peaks per scan%s\n",
                path->c_str(), static_cast<unsigned long long>(frames), description.c_str(),
                static_cast<double>(first_ns - start_ns) * 1e-9, static_cast<double>(last_ns - start_ns) * 1e-9,
                methods.c_str(), azimuths, lasers,
                frames ? sum_peaks / static_cast<double>(frames * scans_per_frame) : 0.0,
                damage.empty() ? "" : " (read up to the damage)");
  }
  if (!damage.empty()) {
    if (!allow_truncated) return Fail("frames", damage + "; --allow-truncated reads the frames before it");
    std::fprintf(stderr, "sonomap-agent frames: warning: %s\n", damage.c_str());
  }
  return 0;
}

}  // namespace sonomap::agent
