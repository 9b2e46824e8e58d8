#pragma once
// A Sonomap scenario (format `sonomap-scenario/1`, see
// robot_agent/scenarios/FORMAT.md): the world, the robot and the ground
// truth, as typed, validated structs. Units are SI; angles here are radians
// (the file's degrees are converted on load), except where a name says _deg.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "common/pose2.h"
#include "common/status.h"
#include "sensor/array_geometry.h"
#include "sensor/laser.h"
#include "sensor/processing_options.h"

namespace sonomap::sim {

// Stated bounds, checked before anything is allocated from them.
inline constexpr double kMinResolution = 0.001;       // metres per cell
inline constexpr double kMaxResolution = 10.0;
inline constexpr long long kMaxGridCells = 1LL << 26;  // 64 Mi cells: 64 MiB per grid
inline constexpr double kMinLevelDb = -20.0;           // dB SPL: below hearing
inline constexpr double kMaxLevelDb = 150.0;           // dB SPL: a jet engine at 30 m
inline constexpr const char* kLevelRange = "a level in [-20, 150] dB SPL";

enum class AcousticKind { kOpaque, kTransparent, kReflective };

struct Wall {
  std::vector<Eigen::Vector2d> points;
  bool closed = false;
  double thickness = 0.1;          // metres, what the laser and the grid see
  std::optional<double> height;    // metres; none = floor to ceiling
  double absorption = 0.3;         // energy absorption coefficient in [0, 1]
  bool laser_visible = true;
  AcousticKind acoustic = AcousticKind::kOpaque;
};

// Gain (pressure, on-axis = 1) as a function of the horizontal angle from the
// source's main axis.
struct Directivity {
  enum class Kind { kOmni, kCardioid, kSupercardioid, kPattern };
  Kind kind = Kind::kOmni;
  std::vector<double> pattern;  // kPattern: gains at evenly spaced angles from 0
  double Gain(double angle_from_axis) const;
  // The directivity index, dB: -10 log10 of the squared gain's mean over
  // all directions (the gain depends on the horizontal angle only, so the
  // sphere's mean is the circle's): omni 0, cardioid 4.26, supercardioid 4.78.
  double IndexDb() const;
};

enum class NoiseColour { kWhite, kPink, kBrown };

struct Signal {
  enum class Kind { kWhite, kPink, kBrown, kAirConditioner, kComputerFan, kServerRack, kSpeechLike, kImpulse, kWav };
  Kind kind = Kind::kWhite;
  std::string wav_path;  // kWav: absolute, or relative to the scenario file
};

struct ActiveInterval {
  double start_s = 0;
  std::optional<double> end_s;  // none = forever
};

struct Source {
  std::string id;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();  // acoustic centre, world
  double height = 0.0;                                 // metres above the floor
  double orientation = 0.0;                            // main axis, world, radians
  Directivity directivity;
  Signal signal;
  double level_db = 0.0;      // dB SPL on axis at ref_distance
  double ref_distance = 1.0;  // metres
  std::optional<Eigen::Vector2d> body;  // [w, d], d along the axis; none = laser-invisible
  std::vector<ActiveInterval> active;
  // Ground truth for scoring only (FORMAT.md, "Generated worlds"): whether
  // the path comes where the source can be heard; none when not given.
  std::optional<bool> audible;
  bool ActiveAt(double t_s) const;
};

struct FloorCeiling {
  double floor_absorption = 0.1;
  double ceiling_height = 2.7;
  double ceiling_absorption = 0.5;
};

struct Acoustics {
  double speed_of_sound = 343.0;
  int reflection_order = 2;
  std::optional<FloorCeiling> floor_ceiling;
  double background_noise_db = 30.0;  // dB SPL; -inf = none (null in the file)
  NoiseColour background_noise = NoiseColour::kPink;
  // The statistical tail beyond reflection_order (late_reverberation.h);
  // it needs floor_ceiling (a closed room).
  bool late_reverberation = true;
};

struct OdometryNoise {
  double trans_per_m = 0.0;  // std of the translation error after 1 m, metres
  double rot_per_rad = 0.0;  // std of the heading error after turning 1 rad, radians
  double rot_per_m = 0.0;    // std of the heading error after 1 m, radians
};

struct Robot {
  Pose2 start;
  double speed = 0.5;  // m/s
  std::vector<Eigen::Vector2d> path;
  int loops = 1;
  double self_noise_db = 0.0;  // SPL at the array while moving at `speed`; 0 = none
  double radius = 0.2;         // metres: the footprint the path must keep clear of walls
  sensor::ArrayGeometry array;
  std::vector<sensor::LaserMounting> lasers;
  OdometryNoise odometry_noise;
};

struct Scenario {
  std::string name;
  std::string description;
  uint64_t seed = 0;
  std::optional<double> duration_s;
  double resolution = 0.05;
  Eigen::Vector2d bounds_min = Eigen::Vector2d::Zero();
  Eigen::Vector2d bounds_max = Eigen::Vector2d::Zero();
  std::vector<Wall> walls;
  Acoustics acoustics;
  std::vector<Source> sources;
  Robot robot;
  // The agent's defaults for this world (speed_of_sound is the acoustics').
  sensor::ProcessingOptions processing;
  std::string file_path;  // where it was loaded from (for relative wav paths)
};

// Parses and validates; every error names the key path and the value, e.g.
// `sources[2].level_db: expected a number, got "loud"`. Also refuses a world
// the robot cannot drive: the start, each waypoint and each leg of the path
// (with loops, the leg back to the first waypoint) must keep `robot.radius`
// clear of every wall and source body; a source may not sit inside a wall.
Result<Scenario> ParseScenario(const std::string& json_text, const std::string& file_path = "");
Result<Scenario> LoadScenario(const std::string& path);

}  // namespace sonomap::sim
