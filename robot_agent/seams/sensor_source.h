#pragma once
// Where the agent's sensor data comes from, behind one small interface:
//   the simulator     robot_agent/sim/simulated_source.h
//   a recording       robot_agent/io/recording_source.h
//   a live array      robot_agent/capture/live_source.h (ALSA), delivering
//                     the same chunks as they arrive (README "On a real robot")
//   a ROS robot       robot_agent/bag/ros_stream.h: the ROS node's messages
// This folder depends on none of them: a recording or live capture never
// links the simulator.
//
// A chunk is a stretch of time (about 10 ms): the audio samples of that
// stretch and every odometry pose, true pose and laser sweep stamped in it.
// Times are absolute (common/time.h): the setup's start_time is the time of
// the first audio sample.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "common/occupancy_grid.h"
#include "common/pose2.h"
#include "common/time.h"
#include "sensor/array_geometry.h"
#include "sensor/laser.h"
#include "sensor/processing_options.h"
#include "sensor/timed_pose.h"

namespace sonomap::seams {

// Where a source really is (simulations, surveyed sites): for plots and
// scoring only, never for the processing.
struct TruthSource {
  std::string id;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();  // world frame, metres
};

struct SensorSetup {
  std::string name;                             // scenario or recording label
  std::string description;                      // "simulate corridor-3src (seed 1)", ...
  sensor::ArrayGeometry array;
  std::vector<sensor::LaserMounting> lasers;
  OccupancyGrid map;                            // the prior map
  Pose2 start_pose;                             // initial guess for localisation
  Time start_time;                              // time of the first audio sample
  sensor::ProcessingOptions processing;         // default DoA parameters
  std::optional<uint64_t> seed;                 // simulations: the random seed
  double expected_duration_s = 0;               // for progress; 0 = unknown
  std::vector<TruthSource> truth_sources;       // empty when not known
};

struct SensorChunk {
  // Time of the first audio sample. A file's or a simulation's is its sample
  // count at the nominal rate; a live device's is its own clock's, so it
  // may drift from the count, and jump after samples were lost.
  Time start;
  // Samples were lost just before this chunk (a capture overrun, a device
  // that went and came back): its audio does not continue the previous
  // chunk's, and `start` says where it resumes.
  bool gap_before = false;
  size_t samples = 0;        // audio frames in the chunk
  std::vector<float> audio;  // samples x microphones, interleaved, Pa
  std::vector<sensor::TimedPose> odometry;
  std::vector<sensor::TimedPose> ground_truth;
  struct Sweep {
    int laser = 0;  // index into SensorSetup::lasers
    Time time;
    std::vector<float> ranges;  // metres, +inf = no return
  };
  std::vector<Sweep> sweeps;
  void Clear();
};

class SensorSource {
 public:
  virtual ~SensorSource() = default;
  virtual const SensorSetup& setup() const = 0;
  // Fills the next chunk: true, or false at the end of the data, or the
  // error that ended it early (a file changed or cut short since it was
  // opened, a device gone), which names what and where.
  virtual Result<bool> Next(SensorChunk& chunk) = 0;
};

}  // namespace sonomap::seams
