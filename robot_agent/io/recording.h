#pragma once
// A recording directory: what a robot's sensors produced, in a format that a
// real robot's logs can be converted to (robot_agent/README.md, "Recording
// format"):
//
//   audio.wav           all microphones, float32 WAV, pascals
//   meta.json           format, fs, microphone positions, lasers (each with its
//                       file), start time and pose, seed, processing
//   odometry.csv        t,x,y,theta  (seconds since start_time, metres, radians)
//   ground_truth.csv    t,x,y,theta  (optional: simulated or motion-capture truth)
//   laser_<name>.csv    t,r0,...,r{N-1}  (metres; inf = no return)
//   map.yaml, map.pgm   the prior occupancy grid (ROS map_server)
//   map.png             the map for people, with the trajectory and the true
//                       sources when known (not read back)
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
#include "common/output_file.h"
#include "common/pose2.h"
#include "common/status.h"
#include "common/time.h"
#include "robot_agent/seams/sensor_source.h"
#include "sensor/timed_pose.h"

namespace sonomap::io {

inline constexpr const char* kRecordingFormat = "sonomap-recording/1";

class RecordingWriter {
 public:
  // The setup's name, array, lasers, map, start pose and time, processing
  // and seed go to meta.json and map.yaml. Everything is written to a
  // partial folder beside `dir` and renamed onto `dir` by Close, so a run
  // that fails or is killed never leaves a valid-looking recording. An
  // existing recording at `dir` is refused unless `replace_existing`; any
  // other non-empty folder always is.
  static Result<std::unique_ptr<RecordingWriter>> Create(const std::string& dir, const seams::SensorSetup& setup,
                                                         bool replace_existing = false);
  ~RecordingWriter();

  Status WriteAudio(const float* interleaved, size_t frames);
  Status WriteOdometry(const sensor::TimedPose& p);
  Status WriteGroundTruth(const sensor::TimedPose& p);
  Status WriteLaser(size_t laser, Time time, const std::vector<float>& ranges);
  // A whole chunk of a SensorSource.
  Status Write(const seams::SensorChunk& chunk);
  // Flushes and closes every file and moves the recording into place; it is
  // complete only after this. Without it the partial folder is removed.
  Status Close();

 private:
  explicit RecordingWriter(const std::string& dir) : output_(dir) {}
  Status CloseFiles();
  void AddToTrajectory(const Eigen::Vector2d& p);
  PendingOutput output_;  // target(): the recording's folder, for messages
  Time start_time_;
  size_t channels_ = 0;
  SNDFILE* wav_ = nullptr;
  FILE* odometry_ = nullptr;
  FILE* truth_ = nullptr;
  std::vector<FILE*> lasers_;
  std::vector<Eigen::Vector2d> trajectory_;  // true (else odometry) positions, for map.png
  bool trajectory_from_truth_ = false;
  OccupancyGrid map_;
  std::vector<seams::TruthSource> truth_sources_;
};

// Opens and checks a recording: meta.json's fields, the WAV's channel count
// and rate against the geometry, every CSV's header, row widths and
// monotonic timestamps, the map. Errors name the file, the line and the field.
class RecordingReader {
 public:
  static Result<std::unique_ptr<RecordingReader>> Open(const std::string& dir);
  ~RecordingReader();

  // Everything meta.json and map.yaml say (expected_duration_s: the audio's).
  const seams::SensorSetup& setup() const { return setup_; }
  const std::vector<sensor::TimedPose>& odometry() const { return odometry_; }
  const std::vector<sensor::TimedPose>& ground_truth() const { return ground_truth_; }  // may be empty
  // Sweeps per laser (counted when the recording was checked).
  size_t laser_scan_count(size_t laser) const { return laser_counts_[laser]; }
  // Streams the next sweep of `laser`: true, false at its end, or an error
  // when its file no longer reads as it did when checked.
  Result<bool> ReadLaser(size_t laser, Time& time, std::vector<float>& ranges);
  int64_t audio_frames() const { return audio_frames_; }
  size_t channels() const { return setup_.array.channels(); }
  double duration_s() const { return static_cast<double>(audio_frames_) / setup_.array.sample_rate_hz; }

  // Reads up to `frames` frames of audio into `out` (frames * channels);
  // returns how many were read (0 at the end), or an error when audio.wav
  // ends before the frames its header declared (cut short since checked).
  Result<size_t> ReadAudio(float* out, size_t frames);

 private:
  RecordingReader() = default;
  seams::SensorSetup setup_;
  std::vector<sensor::TimedPose> odometry_, ground_truth_;
  std::vector<size_t> laser_counts_;
  std::vector<FILE*> laser_files_;
  std::vector<size_t> laser_rows_read_;  // per laser, for the errors
  std::string line_;
  int64_t audio_read_ = 0;              // frames read so far
  SNDFILE* wav_ = nullptr;
  int64_t audio_frames_ = 0;
};

}  // namespace sonomap::io
