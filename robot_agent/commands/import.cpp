#include "robot_agent/commands/import.h"

#include <cstdio>

#include "common/map_io.h"
#include "common/output_file.h"
#include "robot_agent/bag/bag_import.h"
#include "robot_agent/capture/array_file.h"
#include "robot_agent/commands/command_common.h"

namespace sonomap::agent {

int RunImport(const CliArgs& args) {
  const auto bag = args.Get("bag");
  const auto out = args.Get("out");
  const auto array_path = args.Get("array");
  if (!bag || !out || !array_path) return Usage("import", "--bag FILE, --out DIR and --array FILE are required (see --help)");
  const auto start_pose = args.Get("start-pose");
  if (!start_pose)
    return Usage("import", "--start-pose X,Y,YAW_DEG is required: where the run started on the map (localisation starts there)");
  bag::BagImportOptions o;
  o.bag_path = *bag;
  o.out_dir = *out;
  o.replace_existing = args.Has("force");
  o.name = args.GetOr("name", "");
  if (const Status s = CheckOutputPath("--out", *out, {*bag, *array_path}, o.replace_existing); !s.ok())
    return Fail("import", s.message());
  auto pose = ParsePoseFlag("start-pose", *start_pose);
  if (!pose.ok()) return Fail("import", pose.message());
  o.start_pose = *pose;
  auto array = capture::LoadArrayFile(*array_path);
  if (!array.ok()) return Fail("import", "--array: " + array.message());
  o.array_file = std::move(array).value();
  if (const auto scans = args.Get("scan")) o.scan_topics = SplitCommas(*scans);
  o.odom_topic = args.GetOr("odom", "");
  o.audio_topic = args.GetOr("audio", "");
  o.audio_info_topic = args.GetOr("audio-info", "");
  o.audio_format = args.GetOr("audio-format", "");
  o.base_frame = args.GetOr("base-frame", "base_link");
  o.odom_frame = args.GetOr("odom-frame", "odom");
  if (const auto map = args.Get("map")) {
    auto grid = LoadMap(*map);
    if (!grid.ok()) return Fail("import", "--map: " + grid.message());
    o.map = std::move(grid).value();
  }
  // Progress in tenths of the work (two passes over the bag) on stderr.
  int shown = 0;
  if (!args.Has("quiet"))
    o.progress = [&shown, &bag](double fraction) {
      if (const int tenth = static_cast<int>(10 * fraction); tenth > shown) {
        shown = tenth;
        std::fprintf(stderr, "import %s: %d %%\n", bag->c_str(), 10 * tenth);
      }
    };
  auto summary = bag::ImportBag(o);
  if (!summary.ok()) return Fail("import", summary.message());
  const auto& s = *summary;
  std::printf("wrote %s: %.1f s of audio from %s (%zu messages, %s, %zu channels of %d), clock drift %+.1f ppm "
              "(stamps %.2f ms RMS about it)\n",
              out->c_str(), s.audio_s, s.audio_topic.c_str(), s.audio_messages, s.audio_format.c_str(),
              o.array_file.array.channels(), o.array_file.device_channels, s.clock_drift_ppm, s.clock_residual_ms);
  std::printf("  odometry: %zu poses from %s; map: %s\n", s.odometry_poses, s.odometry_source.c_str(), s.map_source.c_str());
  for (const auto& l : s.lasers)
    std::printf("  laser %s: %zu sweeps of %d rays at %.1f Hz from %s\n", l.name.c_str(), l.sweeps, l.rays, l.rate_hz,
                l.topic.c_str());
  if (s.messages_skipped > 0) std::printf("  %zu messages on other topics left out\n", s.messages_skipped);
  std::printf("check it: build/bin/sonomap-agent inspect --recording %s\n", out->c_str());
  return 0;
}

}  // namespace sonomap::agent
