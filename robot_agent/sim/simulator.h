#pragma once
// The whole simulated robot: it follows its path and, block by block (about
// 10 ms each), yields the microphone signals, the true and the odometry poses
// (one per block, at its first sample: 100 Hz) and the laser sweeps whose
// time falls in the block. Memory does not grow with the run's length.
//
// Laser sweeps are instantaneous: every ray of a sweep is cast from the pose
// at the sweep's time, so simulated scans need no motion correction.

#include <memory>
#include <optional>
#include <vector>

#include "common/pose2.h"
#include "common/status.h"
#include "robot_agent/sim/acoustic_simulator.h"
#include "robot_agent/sim/motion.h"
#include "robot_agent/sim/scenario.h"
#include "robot_agent/sim/world.h"

namespace sonomap::sim {

struct PoseSample {
  double t_s = 0;  // seconds since the start of the run
  Pose2 pose;
};

struct LaserSweep {
  int laser = 0;   // index into Robot::lasers
  double t_s = 0;
  std::vector<float> ranges;  // metres, +inf = no return
};

struct SimBlock {
  int64_t first_sample = 0;
  double t_s = 0;                // time of first_sample
  size_t samples = 0;
  std::vector<float> audio;      // samples * channels, interleaved, Pa
  PoseSample truth, odometry;
  std::vector<LaserSweep> sweeps;
};

// A run longer than this is refused unless SimulatorOptions::force: at 1x
// real time or so it is an hour of waiting, and usually a typo. Never more
// than kMaxForcedDurationS, which keeps sample counts far inside int64.
inline constexpr double kMaxDurationS = 3600.0;
inline constexpr double kMaxForcedDurationS = 7 * 86400.0;

struct SimulatorOptions {
  std::optional<uint64_t> seed;       // default: the scenario's
  std::optional<double> duration_s;   // default: the scenario's, else until the path ends
  bool force = false;                 // allow runs up to kMaxForcedDurationS
  double block_s = 0.010;
  // false: the audio of every block is silence (the motion, odometry and
  // lasers are unchanged), for work that needs no sound, e.g. scoring
  // localisation quickly.
  bool render_audio = true;
};

class Simulator {
 public:
  static Result<std::unique_ptr<Simulator>> Create(Scenario scenario, const SimulatorOptions& options = {});

  // Fills `block` with the next block; false once the run is over.
  bool Next(SimBlock& block);

  const Scenario& scenario() const { return scenario_; }
  const World& world() const { return *world_; }
  size_t channels() const { return scenario_.robot.array.microphones.size(); }
  double fs() const { return scenario_.robot.array.sample_rate_hz; }
  uint64_t seed() const { return seed_; }
  // The run's length if fixed, else an estimate from the path (for progress).
  double ExpectedDuration() const;

 private:
  Simulator(Scenario scenario, const SimulatorOptions& options);

  Scenario scenario_;
  uint64_t seed_;
  std::optional<double> duration_s_;
  std::unique_ptr<World> world_;
  std::unique_ptr<AcousticSimulator> acoustics_;
  PathFollower follower_;
  Odometry odometry_;
  GaussianNoise laser_noise_;
  size_t block_samples_;
  std::vector<int64_t> next_sweep_;  // per laser: index of its next sweep
  bool render_audio_;
  int64_t silent_samples_ = 0;  // samples of silence when not rendering
  bool done_ = false;
  double stopped_for_s_ = 0;
};

}  // namespace sonomap::sim
