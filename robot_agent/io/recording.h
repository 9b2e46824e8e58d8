#pragma once
// A recording directory: what a robot's sensors produced, in a format that a
// real robot's logs can be converted to (robot_agent/README.md, "Recording
// format"):
//
//   audio.wav           all microphones, float32 WAV, pascals
//   meta.json           format, fs, microphone positions, lasers, start time
//   odometry.csv        t,x,y,theta  (seconds since start, metres, radians)
//   ground_truth.csv    t,x,y,theta  (optional: simulated or motion-capture truth)
//   laser_<name>.csv    t,r0,...,r{N-1}  (metres; inf = no return)
//   map.yaml, map.pgm   the prior occupancy grid (ROS map_server)
//
// The writer streams (nothing is held in memory); the reader validates the
// whole directory up front and then streams the audio.

#include <sndfile.h>

#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/occupancy_grid.h"
#include "common/pose2.h"
#include "common/status.h"
#include "common/time.h"
#include "robot_agent/sim/scenario.h"

namespace sonomap::io {

inline constexpr const char* kRecordingFormat = "sonomap-recording/1";

struct RecordingMeta {
  std::string scenario;  // name of the scenario it came from, or a free label
  double fs = 0;
  std::vector<Eigen::Vector3d> microphones;  // robot frame
  std::vector<sim::Laser> lasers;
  Time start_time;  // wall-clock time of t = 0
  std::optional<uint64_t> seed;
  double speed_of_sound = 343.0;
  sim::Processing processing;  // default processing parameters
  Pose2 start_pose;            // initial pose guess for localisation
};

struct TimedPose {
  double t_s = 0;
  Pose2 pose;
};

struct TimedRanges {
  double t_s = 0;
  std::vector<float> ranges;
};

class RecordingWriter {
 public:
  static Result<std::unique_ptr<RecordingWriter>> Create(const std::string& dir, const RecordingMeta& meta,
                                                         const OccupancyGrid& map);
  ~RecordingWriter();

  Status WriteAudio(const float* interleaved, size_t frames);
  Status WriteOdometry(const TimedPose& p);
  Status WriteGroundTruth(const TimedPose& p);
  Status WriteLaser(size_t laser, const TimedRanges& scan);
  // Flushes and closes every file; the recording is complete only after this.
  Status Close();

 private:
  RecordingWriter() = default;
  std::string dir_;
  size_t channels_ = 0;
  SNDFILE* wav_ = nullptr;
  FILE* odometry_ = nullptr;
  FILE* truth_ = nullptr;
  std::vector<FILE*> lasers_;
};

// Opens and checks a recording: meta.json's fields, the WAV's channel count
// and rate against the geometry, every CSV's header, row widths and
// monotonic timestamps, the map. Errors name the file, the line and the field.
class RecordingReader {
 public:
  static Result<std::unique_ptr<RecordingReader>> Open(const std::string& dir);
  ~RecordingReader();

  const RecordingMeta& meta() const { return meta_; }
  const OccupancyGrid& map() const { return map_; }
  const std::vector<TimedPose>& odometry() const { return odometry_; }
  const std::vector<TimedPose>& ground_truth() const { return ground_truth_; }  // may be empty
  // Sweeps per laser (counted when the recording was checked).
  size_t laser_scan_count(size_t laser) const { return laser_counts_[laser]; }
  // Streams the next sweep of `laser`; false at its end.
  bool ReadLaser(size_t laser, TimedRanges& out);
  int64_t audio_frames() const { return audio_frames_; }
  size_t channels() const { return meta_.microphones.size(); }
  double duration_s() const { return static_cast<double>(audio_frames_) / meta_.fs; }

  // Reads up to `frames` frames of audio into `out` (frames * channels);
  // returns how many were read (0 at the end).
  size_t ReadAudio(float* out, size_t frames);

 private:
  RecordingReader() = default;
  RecordingMeta meta_;
  OccupancyGrid map_;
  std::vector<TimedPose> odometry_, ground_truth_;
  std::vector<size_t> laser_counts_;
  std::vector<FILE*> laser_files_;
  std::string line_;
  SNDFILE* wav_ = nullptr;
  int64_t audio_frames_ = 0;
};

}  // namespace sonomap::io
