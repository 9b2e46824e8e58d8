#pragma once
// The robot's motion: a differential-drive base following waypoints, and the
// wheel odometry it reports.

#include <Eigen/Core>
#include <random>
#include <vector>

#include "common/pose2.h"
#include "robot_agent/sim/scenario.h"
#include "robot_agent/sim/signals.h"

namespace sonomap::sim {

// Limits of the simulated base (a typical indoor research platform).
struct BaseLimits {
  double max_accel = 0.5;          // m/s^2
  double max_turn_rate = 1.2;      // rad/s
  double max_turn_accel = 3.0;     // rad/s^2
  double waypoint_tolerance = 0.05;  // m
};

// Drives towards each waypoint in turn, `loops` times: it turns on the spot
// when the heading error is large, slows before a waypoint in proportion to
// the turn that follows it (v = sqrt(v_corner^2 + 2 a d)), and stops at the
// last one. Linear and angular accelerations are bounded.
class PathFollower {
 public:
  PathFollower(const Robot& robot, BaseLimits limits = {});

  // Advances by dt seconds.
  void Step(double dt);
  const Pose2& pose() const { return pose_; }
  double linear_velocity() const { return v_; }
  double angular_velocity() const { return w_; }
  bool finished() const { return finished_; }
  // Path length and a conservative time estimate, for progress reports.
  double EstimatedDuration() const;

 private:
  double CornerSpeed(size_t waypoint) const;

  BaseLimits limits_;
  double cruise_speed_;
  std::vector<Eigen::Vector2d> waypoints_;  // the path repeated `loops` times
  Eigen::Vector2d start_;
  size_t next_ = 0;
  Pose2 pose_;
  double v_ = 0, w_ = 0;
  bool finished_ = false;
};

// Wheel odometry from the true motion, with errors whose variance grows with
// the distance travelled and the angle turned (independent of the step size):
// after 1 m straight, the translation error has std trans_per_m and the
// heading error std rot_per_m; after turning 1 rad, the heading error has std
// rot_per_rad.
class Odometry {
 public:
  Odometry(const Pose2& start, const OdometryNoise& noise, uint64_t seed);
  // Feeds the true motion from `before` to `after`.
  void Update(const Pose2& before, const Pose2& after);
  const Pose2& pose() const { return pose_; }

 private:
  OdometryNoise noise_;
  GaussianNoise gaussian_;
  Pose2 pose_;
};

}  // namespace sonomap::sim
