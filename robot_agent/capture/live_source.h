#pragma once
// Live capture as a SensorSource (robot_agent/seams): a capture device read
// in 10 ms chunks, scaled to pascals, timed by the device's clock fitted to
// the system's (sample_clock.h). No lasers or odometry: the array stands at
// a fixed pose in the site's map (a fixed monitoring point; on a moving robot
// the ROS node brings the poses and sweeps).
//
// What real capture does, and what this source does then:
//   an overrun (the agent was not scheduled for half a second): the samples
//     lost are counted and logged with their length; the next chunk has
//     gap_before, and the frame builder drops the scan across the gap;
//   the device goes (unplugged, driver reset): logged; the source reopens
//     it every reopen_interval_s until it is back (or the run ends), then
//     goes on as after an overrun. Chunks already delivered are not touched;
//   samples coming far faster than real time (a file through ALSA's file
//     plugin): timed by their count at the nominal rate, logged once.
// Interleaved frames are read whole, so channels never shift against each
// other.

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "common/occupancy_grid.h"
#include "common/pose2.h"
#include "common/status.h"
#include "robot_agent/capture/capture_device.h"
#include "robot_agent/capture/sample_clock.h"
#include "robot_agent/seams/sensor_source.h"
#include "sensor/array_geometry.h"
#include "sensor/processing_options.h"

namespace sonomap::capture {

struct LiveOptions {
  std::string device_label;    // "alsa:hw:1", for the description and the log
  sensor::ArrayGeometry array;  // its rate is the device's
  // The device delivers device_channels; microphone i is channel_map[i].
  // Default (0, empty): one channel per microphone, in order.
  int device_channels = 0;
  std::vector<int> channel_map;
  double full_scale_pa = 0;     // the sound pressure of a full-scale sample, Pa (> 0)
  Pose2 pose;                   // the array's pose in the map (world frame)
  OccupancyGrid map;            // the site's map, may be empty
  sensor::ProcessingOptions processing;
  double duration_s = 0;        // seconds of capture; 0: until *stop
  const std::atomic<bool>* stop = nullptr;  // set (e.g. by SIGINT) to end the run
  double reopen_interval_s = 1;
  std::function<void(const std::string&)> log;  // one line per event; default stderr
};

struct LiveStats {
  uint64_t overruns = 0, disconnects = 0, gaps = 0;
  double lost_s = 0;   // audio lost in every gap
  double drift_ppm = 0;
  bool real_time = true;
};

class LiveSource : public seams::SensorSource {
 public:
  // Opens the device (through `open`) and reads its first chunk, which
  // fixes the setup's start time.
  static Result<std::unique_ptr<LiveSource>> Open(LiveOptions options, CaptureOpener open);

  const seams::SensorSetup& setup() const override { return setup_; }
  Result<bool> Next(seams::SensorChunk& chunk) override;
  const LiveStats& stats() const { return stats_; }

 private:
  LiveSource(LiveOptions options, CaptureOpener open);
  // Reads one chunk into pending_; false when the run ended first.
  Result<bool> ReadChunk();
  bool Stopped() const;
  void Log(const std::string& line) const;

  LiveOptions options_;
  CaptureOpener open_;
  std::unique_ptr<CaptureDevice> device_;
  seams::SensorSetup setup_;
  SampleClock clock_;
  size_t chunk_samples_ = 0;
  uint64_t delivered_ = 0;     // samples handed out (the frame builder's count)
  uint64_t stream_base_ = 0;   // delivered_ when the device's stream (re)started
  bool gap_ = false;           // the next chunk follows lost samples
  bool logged_not_real_time_ = false;
  std::optional<Time> previous_end_;  // time just past the last chunk handed out
  std::optional<Time> started_;       // the first sample's time
  std::chrono::steady_clock::time_point opened_;
  size_t device_channels_ = 0;
  std::vector<int> channel_map_;
  std::vector<float> device_audio_;  // one read, every channel the device delivers
  seams::SensorChunk pending_;
  bool has_pending_ = false;
  LiveStats stats_;
};

}  // namespace sonomap::capture
