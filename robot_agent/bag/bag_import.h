#pragma once
// A ROS 1 bag of a robot's run to a recording directory (robot_agent/README.md,
// "Recording format"), which `inspect` checks and `replay` maps.
//
// What is read, each found by type when its topic is not named:
//   sensor_msgs/LaserScan        every such topic a laser; its mounting from
//                                /tf_static (base frame -> the scan's
//                                frame_id), its ray layout from the scan
//   nav_msgs/Odometry            the odometry; without one, the /tf
//                                transform odom frame -> base frame
//   audio_common_msgs/AudioData  the audio (or AudioDataStamped), in the
//                                format of audio_common_msgs/AudioInfo when
//                                the bag has it, else of `audio_format`
//   nav_msgs/OccupancyGrid       the prior map, unless one is given
// All are decoded from the definitions the bag carries (ros_message.h): no
// ROS package is needed.
//
// Times: every sensor's time is its message's header.stamp (AudioData has
// none: the time rosbag received it). A stamped audio message's stamp is the
// time of its first sample. A line fitted through (sample count, stamp) is
// the sound card's clock against the system's: the recording's time line is
// the audio's, and every laser and odometry stamp is mapped onto it through
// that line, so that drift between the clocks does not misalign them.
//
// Nothing is written unless the whole bag converts: the recording appears
// only complete (RecordingWriter). Every error names the topic and the
// message (its index from 1 on its topic), or the flag.

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "common/occupancy_grid.h"
#include "common/pose2.h"
#include "common/status.h"
#include "robot_agent/capture/array_file.h"

namespace sonomap::bag {

struct BagImportOptions {
  std::string bag_path;
  std::string out_dir;
  bool replace_existing = false;  // an existing recording at out_dir
  std::string name;               // the recording's label; default: the bag's file name

  // Topics; empty = found by type (the only one of it, or every LaserScan).
  std::vector<std::string> scan_topics;
  std::string odom_topic, audio_topic, audio_info_topic;
  std::string base_frame = "base_link";
  std::string odom_frame = "odom";  // for odometry from /tf

  // The array (a bag does not say where its microphones are): positions,
  // rate, full scale, the bag's channels per frame (device_channels) and
  // which is which (channel_map), the DoA defaults.
  capture::ArrayFile array_file;
  // "S16LE", "S32LE" or "F32LE": used when the bag has no AudioInfo, and
  // checked against it when it has.
  std::string audio_format;

  Pose2 start_pose;                   // where the run started on the map
  std::optional<OccupancyGrid> map;   // else the bag's nav_msgs/OccupancyGrid
  std::function<void(double fraction)> progress;
};

struct BagImportSummary {
  double audio_s = 0;
  size_t audio_messages = 0;
  std::string audio_topic, audio_format;
  double clock_drift_ppm = 0;      // the sound card against the stamps' clock
  double clock_residual_ms = 0;    // RMS of the stamps about the fitted line
  std::string odometry_source;     // the topic, or "/tf odom -> base_link"
  size_t odometry_poses = 0;
  struct Laser {
    std::string topic, name;
    size_t sweeps = 0;
    int rays = 0;
    double rate_hz = 0;
  };
  std::vector<Laser> lasers;
  std::string map_source;          // "--map" or the topic
  size_t messages_skipped = 0;     // on topics not imported
};

Result<BagImportSummary> ImportBag(const BagImportOptions& options);

}  // namespace sonomap::bag
