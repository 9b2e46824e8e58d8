#pragma once
// The live ROS robot as a SensorSource: the ROS node (ros/sonomap_ros)
// forwards the messages it subscribes to, as it receives them, into
// `sonomap-agent ros` over a pipe, and they are decoded here exactly as a
// bag's are (ros_sensors.h). The node stays a thin rospy bridge, so the
// agent keeps Boost 1.81 (robot_agent/README.md, "ROS").
//
// The stream (sonomap-ros-stream/1): the line "#SONOMAP-ROS-STREAM/1\n",
// then records as a bag 2.0 file lays them out (wiki.ros.org/Bags/Format/2.0):
// a connection record (op 0x07: conn, topic; data: topic, type, md5sum,
// message_definition) before a connection's first message, and a message
// data record (op 0x02: conn, time = when the node received it; data: the
// message as serialised on the wire) per message. The end of the pipe ends
// the run.
//
// The setup is known once every laser topic has given two scans (its rate)
// and its frame is mounted on the base frame through /tf_static, and the audio's format
// (AudioInfo, or --audio-format); audio that comes before is kept (up to 10
// s, or 1000 messages before its format is known) and starts the run. The audio is timed by its stamps through a sample
// clock (capture/sample_clock.h: the card's drift followed, not its count);
// a message stamped later than its samples' place by more than half a
// message and 2 ms (100 ms for receipt times) is lost audio: a gap, marked.
// Messages stamped before the previous one on their topic are dropped and
// counted; so is a laser sweep whose layout changed.

#include <atomic>
#include <cstdio>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "common/occupancy_grid.h"
#include "common/pose2.h"
#include "common/status.h"
#include "robot_agent/bag/bag_file.h"
#include "robot_agent/bag/ros_sensors.h"
#include "robot_agent/capture/array_file.h"
#include "robot_agent/capture/sample_clock.h"
#include "robot_agent/seams/sensor_source.h"

namespace sonomap::bag {

inline constexpr const char* kRosStreamMagic = "#SONOMAP-ROS-STREAM/1\n";

struct RosStreamOptions {
  FILE* input = nullptr;  // not owned; read to its end (through its file descriptor)
  std::string label = "stdin";
  std::string name = "ros";
  std::vector<std::string> scan_topics;  // at least one
  std::string odom_topic;                // empty: /tf odom_frame -> base_frame
  std::string audio_topic, audio_info_topic;
  std::string base_frame = "base_link", odom_frame = "odom";
  capture::ArrayFile array_file;  // the array: positions, rate, full scale, channels, DoA defaults
  std::string audio_format;  // when no AudioInfo comes
  Pose2 start_pose;
  OccupancyGrid map;
  std::function<void(const std::string&)> log;  // default: stderr
  // The audio from elsewhere (the array on the agent's own ALSA device,
  // capture/live_source.h), opened once the lasers are known: the stream
  // then gives the lasers and odometry only, read on a thread of their own,
  // and the run ends when the stream does. Its times must be the system
  // clock's, as ROS stamps are. The run ends once the stream has and the
  // audio is past its last sweep or pose.
  std::function<Result<std::unique_ptr<seams::SensorSource>>()> open_audio;
  // Set (by SIGINT or SIGTERM) to end the run as the end of the stream does.
  const std::atomic<bool>* stop = nullptr;
};

struct RosStreamStats {
  uint64_t messages = 0, audio_messages = 0, sweeps = 0, odometry = 0;
  uint64_t gaps = 0, dropped = 0;  // dropped: stamped back, or a changed layout
  double lost_s = 0;
  double drift_ppm = 0;
};

class RosStreamSource : public seams::SensorSource {
 public:
  // Reads until the setup is known; an error when the stream ends first or
  // is not a stream, naming what was still missing.
  static Result<std::unique_ptr<RosStreamSource>> Open(RosStreamOptions options);
  ~RosStreamSource() override;
  const seams::SensorSetup& setup() const override { return setup_; }
  Result<bool> Next(seams::SensorChunk& chunk) override;
  // Read after the run (with open_audio, the stream's thread has ended by then).
  RosStreamStats stats() const;
  const seams::SensorSource* audio_source() const { return audio_source_.get(); }

 private:
  explicit RosStreamSource(RosStreamOptions options);
  // Reads exactly n bytes: false at the end of the stream before any; an
  // error when it ends inside them. Gives up when stop_ is set.
  Result<bool> ReadExact(uint8_t* out, size_t n);
  void ReadStream();  // the stream's thread, with open_audio
  // The next record: a message (true), or the end of the stream (false).
  Result<bool> ReadMessage(BagMessage& message);
  // Decodes one message into the pending chunk's lists (lasers, odometry) or
  // the audio queue.
  Status Take(const BagMessage& message);
  Status TakeAudio(const RosAudio& audio, const std::string& where);
  bool SetupKnown() const;
  std::string Missing() const;
  void Log(const std::string& line) const;

  RosStreamOptions options_;
  seams::SensorSetup setup_;
  bool started_ = false;  // the setup is known and the run has begun
  // The stream's records.
  std::vector<uint8_t> record_;
  std::map<uint32_t, BagConnection> connections_;
  MessageDecoder decoder_;
  // The sensors.
  TransformTree mounts_;
  std::map<std::string, std::optional<RosScan>> first_scan_;  // per laser topic, until mounted
  std::map<std::string, int64_t> second_stamp_;                // its rate
  std::map<std::string, LaserLayout> layouts_;
  std::map<std::string, int> laser_index_;
  std::map<std::string, int64_t> last_stamp_;  // per topic
  std::optional<RosAudioInfo> audio_info_;
  std::string audio_info_where_;
  std::optional<AudioFormat> format_;
  // Audio decoded, not yet delivered: (first sample's stamp, pascals).
  struct AudioBlock {
    int64_t stamp_ns = 0;
    bool stamped = true;
    std::vector<float> pascals;
  };
  std::deque<AudioBlock> audio_;
  // Audio that came before its format (AudioInfo) did.
  struct UnreadAudio {
    int64_t stamp_ns = 0;
    bool stamped = true;
    std::vector<uint8_t> data;
    std::string where;
  };
  std::deque<UnreadAudio> unread_audio_;
  capture::SampleClock clock_;
  uint64_t delivered_ = 0;  // samples handed out
  bool gap_ = false;
  seams::SensorChunk pending_;  // odometry and sweeps since the last chunk
  std::vector<float> ranges_;
  RosStreamStats stats_;
  // With open_audio: the audio's own source, and the stream on a thread
  // (mutex_ guards pending_, stats_ and the end).
  std::unique_ptr<seams::SensorSource> audio_source_;
  std::thread reader_;
  mutable std::mutex mutex_;
  std::atomic<bool> stop_{false};
  bool stream_ended_ = false;
  Status stream_error_;
  int64_t last_sensor_ns_ = 0;  // the latest sweep or pose taken
};

}  // namespace sonomap::bag
