#pragma once
// Where the agent's sensor data comes from, behind one small interface:
//   SimulatedSource   the simulator (robot_agent/sim)
//   RecordingSource   a recording directory (robot_agent/io, README "Recording format")
//   a live driver     implements SensorSource for real hardware (see README
//                     "Live drivers"); it delivers the same chunks as they
//                     arrive.
//
// A chunk is a stretch of time (about 10 ms): the audio samples of that
// stretch and every odometry pose, true pose and laser sweep stamped in it.
// Times are seconds on the sensor clock (0 = the session's start_time).

#include <memory>
#include <string>
#include <vector>

#include "common/occupancy_grid.h"
#include "common/pose2.h"
#include "common/status.h"
#include "common/time.h"
#include "robot_agent/io/recording.h"
#include "robot_agent/sim/scenario.h"
#include "robot_agent/sim/simulator.h"

namespace sonomap::sensors {

struct SensorSetup {
  std::string name;                          // scenario or recording label
  std::string description;                   // "simulate corridor-3src", ...
  double fs = 0;                             // Hz
  std::vector<Eigen::Vector3d> microphones;  // robot frame
  std::vector<sim::Laser> lasers;            // mountings and parameters
  OccupancyGrid map;                         // the prior map
  Pose2 start_pose;                          // initial guess for localisation
  Time start_time;                           // wall clock of t = 0
  double speed_of_sound = 343.0;
  sim::Processing processing;                // default DoA parameters
  double expected_duration_s = 0;            // for progress; 0 = unknown
  bool has_ground_truth = false;
};

struct SensorChunk {
  double t_s = 0;       // time of the first audio sample
  size_t samples = 0;   // audio frames in the chunk
  std::vector<float> audio;  // samples x microphones, interleaved, Pa
  std::vector<io::TimedPose> odometry;
  std::vector<io::TimedPose> ground_truth;
  struct Sweep {
    int laser = 0;
    io::TimedRanges scan;
  };
  std::vector<Sweep> sweeps;
  void Clear() {
    audio.clear();
    odometry.clear();
    ground_truth.clear();
    sweeps.clear();
    samples = 0;
  }
};

class SensorSource {
 public:
  virtual ~SensorSource() = default;
  virtual const SensorSetup& setup() const = 0;
  // Fills the next chunk; false at the end of the data.
  virtual bool Next(SensorChunk& chunk) = 0;
};

// The simulator as a sensor source.
Result<std::unique_ptr<SensorSource>> OpenSimulation(const std::string& scenario_path,
                                                     const sim::SimulatorOptions& options);
// A recording directory as a sensor source (validated on open).
Result<std::unique_ptr<SensorSource>> OpenRecording(const std::string& dir);

}  // namespace sonomap::sensors
