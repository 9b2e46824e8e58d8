#pragma once
// The robot's sensors as ROS 1 messages carry them, decoded into Sonomap's
// units: the same for a recorded bag (bag_import.h) and for the live stream
// from the ROS node (ros_stream.h). Messages are decoded from their own
// definitions (ros_message.h); every error names the topic and the message
// (`where`: "topic /scan: message 12").
//
//   sensor_msgs/LaserScan         ReadScan; MountLaser gives the recording's
//                                 laser (rays counter-clockwise, centred on
//                                 its yaw) from the first scan and its TF mount
//   tf2_msgs/TFMessage            ReadTransforms; TransformTree composes mounts
//   nav_msgs/Odometry             ReadOdometry (x, y, yaw)
//   audio_common_msgs/AudioData   ReadAudio (or AudioDataStamped), in the
//                                 format of ReadAudioInfo; ToPascals
//   nav_msgs/OccupancyGrid        ReadMap

#include <Eigen/Geometry>
#include <cstdint>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "common/occupancy_grid.h"
#include "common/pose2.h"
#include "common/status.h"
#include "robot_agent/bag/bag_file.h"
#include "robot_agent/bag/ros_message.h"
#include "sensor/laser.h"

namespace sonomap::bag {

inline constexpr const char* kLaserScanType = "sensor_msgs/LaserScan";
inline constexpr const char* kOdometryType = "nav_msgs/Odometry";
inline constexpr const char* kOccupancyGridType = "nav_msgs/OccupancyGrid";
inline constexpr const char* kAudioDataType = "audio_common_msgs/AudioData";
inline constexpr const char* kAudioStampedType = "audio_common_msgs/AudioDataStamped";
inline constexpr const char* kAudioInfoType = "audio_common_msgs/AudioInfo";
bool IsTfType(const std::string& type);  // tf2_msgs/TFMessage or tf/tfMessage

// "topic /scan: message 12", and a stamp as ROS prints it (seconds since the
// epoch to the nanosecond, "1700000000.250000000 s").
std::string Where(const std::string& topic, size_t index);
std::string StampText(int64_t ns);
// tf1's frame ids began with '/'; tf2's do not.
std::string FrameId(std::string id);

// Each connection's schema, parsed once, and messages decoded with it,
// counted per topic for the errors.
class MessageDecoder {
 public:
  // Only connections added are decoded; the error names the topic.
  Status Add(const BagConnection& connection);
  bool Has(uint32_t connection) const { return schemas_.count(connection) > 0; }
  // `where` is set to the message's place on its topic.
  Result<RosValue> Decode(const BagMessage& message, std::string& where);
  void Restart() { counts_.clear(); }

 private:
  std::map<uint32_t, MessageSchema> schemas_;
  std::map<std::string, size_t> counts_;
};

struct RosTransform {
  std::string parent, child;
  int64_t stamp_ns = 0;
  Eigen::Isometry3d child_to_parent = Eigen::Isometry3d::Identity();
};
Result<std::vector<RosTransform>> ReadTransforms(const RosValue& message, const std::string& where);

// A transform seen from above: x, y and the yaw about z (odometry from /tf).
Pose2 PlanarPose(const Eigen::Isometry3d& transform);

// The mounts of the robot's sensors: transforms that do not move.
class TransformTree {
 public:
  // /tf_static's win; a transform only ever sent on /tf is kept where it first was.
  void Add(const RosTransform& t, bool from_static);
  // base_frame -> frame, composed along the chain of parents.
  Result<Eigen::Isometry3d> Mount(const std::string& base_frame, const std::string& frame) const;

 private:
  struct Entry {
    std::string parent;
    Eigen::Isometry3d child_to_parent;
    bool from_static = false;
  };
  std::map<std::string, Entry> by_child_;
};

struct RosPose {
  int64_t stamp_ns = 0;
  Pose2 pose;
};
Result<RosPose> ReadOdometry(const RosValue& message, const std::string& where);

struct RosScan {
  int64_t stamp_ns = 0;
  std::string frame;
  double angle_min = 0, increment = 0, range_min = 0, range_max = 0;
  int rays = 0;
  const uint8_t* ranges = nullptr;  // rays float32s, little-endian; valid as long as the message
};
Result<RosScan> ReadScan(const RosValue& message, const std::string& where);

// A laser as the recording holds it: rays evenly spaced counter-clockwise
// across its field of view, centred on its yaw.
struct LaserLayout {
  sensor::LaserMounting mounting;
  bool reversed = false;  // the scan's rays run clockwise in the robot frame
  RosScan first;          // the layout every later scan must keep (ranges not kept)
};
// From the first scan and base_frame -> the scan's frame. An upside-down
// laser turns the other way; an asymmetric one turns its yaw; a tilted one
// (more than 10 degrees) is refused.
Result<LaserLayout> MountLaser(const std::string& name, const RosScan& first, const Eigen::Isometry3d& base_to_laser,
                               const std::string& where);
// `scan` keeps the layout of the laser's `first` scan (rays, frame, angles).
Status CheckSameLayout(const RosScan& first, const RosScan& scan, const std::string& where);
// The scan's ranges in the layout's order; outside [range_min, range_max]
// (REP 117) is no return, +inf.
void ToRanges(const LaserLayout& layout, const RosScan& scan, std::vector<float>& out);
// "/front/scan" -> "front_scan".
std::string LaserName(const std::string& topic);

struct RosAudio {
  int64_t stamp_ns = 0;  // its first sample's (AudioDataStamped), else when it was received
  bool stamped = true;   // false: stamp_ns is the receipt time, jittered by the transport
  std::span<const uint8_t> data;
};
Result<RosAudio> ReadAudio(const RosValue& message, const std::string& type, int64_t receipt_ns, const std::string& where);

struct RosAudioInfo {
  int channels = 0;
  double sample_rate_hz = 0;
  std::string sample_format, coding_format;
  // The same samples' format (channels, rate, sample format).
  bool SameFormat(const RosAudioInfo& other) const {
    return channels == other.channels && sample_rate_hz == other.sample_rate_hz && sample_format == other.sample_format;
  }
};
Result<RosAudioInfo> ReadAudioInfo(const RosValue& message, const std::string& where);

struct AudioFormat {
  std::string name;  // S16LE, S32LE, F32LE
  size_t bytes = 0;  // per sample
};
std::optional<AudioFormat> AudioFormatNamed(const std::string& name);
// The audio's format from its AudioInfo (when there is one) and the
// --audio-format flag (when given), checked against the array file's
// channels and rate.
Result<AudioFormat> ChooseAudioFormat(const std::optional<RosAudioInfo>& info, const std::string& info_where,
                                      const std::string& flag, int device_channels, double rate_hz, const std::string& topic);
// Interleaved device frames to the microphones' pascals: channel
// channel_map[i] is microphone i (empty map: channel i).
void ToPascals(const AudioFormat& format, std::span<const uint8_t> data, int device_channels,
               const std::vector<int>& channel_map, size_t microphones, double full_scale_pa, std::vector<float>& out);

Result<OccupancyGrid> ReadMap(const RosValue& message, const std::string& where);

}  // namespace sonomap::bag
