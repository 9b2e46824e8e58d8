#include "robot_agent/sim/motion.h"

#include <algorithm>
#include <cmath>

namespace sonomap::sim {

PathFollower::PathFollower(const Robot& robot, BaseLimits limits)
    : limits_(limits), cruise_speed_(robot.speed), start_(robot.start.translation()), pose_(robot.start) {
  for (int loop = 0; loop < robot.loops; ++loop)
    for (const auto& p : robot.path) waypoints_.push_back(p);
}

double PathFollower::CornerSpeed(size_t i) const {
  if (i + 1 >= waypoints_.size()) return 0.0;
  const Eigen::Vector2d in = waypoints_[i] - (i == 0 ? start_ : waypoints_[i - 1]);
  const Eigen::Vector2d out = waypoints_[i + 1] - waypoints_[i];
  if (in.norm() < 1e-9 || out.norm() < 1e-9) return 0.0;
  const double turn = std::abs(AngleDifference(std::atan2(out.y(), out.x()), std::atan2(in.y(), in.x())));
  // Slow enough that the turn takes place within the waypoint tolerance.
  const double v_turn = limits_.max_turn_rate * limits_.waypoint_tolerance * 2.0;
  return turn < 0.05 ? cruise_speed_ : std::min(cruise_speed_, std::max(v_turn, cruise_speed_ * std::cos(turn)));
}

void PathFollower::Step(double dt) {
  // Switch waypoints once within tolerance (the last one: once stopped there).
  while (!finished_ && next_ < waypoints_.size() &&
         (waypoints_[next_] - pose_.translation()).norm() < limits_.waypoint_tolerance) {
    if (next_ + 1 == waypoints_.size()) {
      if (std::abs(v_) < 1e-3 && std::abs(w_) < 1e-3) finished_ = true;
      break;
    }
    ++next_;
  }
  double v_target = 0, w_target = 0;
  if (!finished_ && next_ < waypoints_.size()) {
    const Eigen::Vector2d to = waypoints_[next_] - pose_.translation();
    const double distance = to.norm();
    const bool last = next_ + 1 == waypoints_.size();
    if (!(last && distance < limits_.waypoint_tolerance)) {
      const double error = AngleDifference(std::atan2(to.y(), to.x()), pose_.theta);
      w_target = std::clamp(3.0 * error, -limits_.max_turn_rate, limits_.max_turn_rate);
      const double corner = CornerSpeed(next_);
      const double v_reach = std::sqrt(corner * corner + 2.0 * limits_.max_accel * std::max(0.0, distance - limits_.waypoint_tolerance / 2));
      v_target = std::abs(error) > DegToRad(30) ? 0.0 : std::min(cruise_speed_, v_reach) * std::cos(error);
    }
  }
  v_ += std::clamp(v_target - v_, -limits_.max_accel * dt, limits_.max_accel * dt);
  w_ += std::clamp(w_target - w_, -limits_.max_turn_accel * dt, limits_.max_turn_accel * dt);
  // Exact integration of a constant (v, w) arc over dt.
  const double dtheta = w_ * dt;
  if (std::abs(dtheta) < 1e-9) {
    pose_.x += v_ * dt * std::cos(pose_.theta);
    pose_.y += v_ * dt * std::sin(pose_.theta);
  } else {
    const double r = v_ / w_;
    pose_.x += r * (std::sin(pose_.theta + dtheta) - std::sin(pose_.theta));
    pose_.y -= r * (std::cos(pose_.theta + dtheta) - std::cos(pose_.theta));
  }
  pose_.theta = WrapAngle(pose_.theta + dtheta);
}

double PathFollower::EstimatedDuration() const {
  double length = 0, turns = 0;
  Eigen::Vector2d prev = start_;
  double heading = pose_.theta;
  for (const auto& p : waypoints_) {
    const Eigen::Vector2d d = p - prev;
    if (d.norm() > 1e-9) {
      const double h = std::atan2(d.y(), d.x());
      turns += std::abs(AngleDifference(h, heading));
      heading = h;
    }
    length += d.norm();
    prev = p;
  }
  return length / cruise_speed_ + turns / limits_.max_turn_rate + 2.0 * cruise_speed_ / limits_.max_accel;
}

Odometry::Odometry(const Pose2& start, const OdometryNoise& noise, uint64_t seed)
    : noise_(noise), gaussian_(seed), pose_(start) {}

void Odometry::Update(const Pose2& before, const Pose2& after) {
  // The motion in the robot's frame at `before`: forward distance and turn.
  const Pose2 delta = before.Inverse() * after;
  const double trans = delta.x >= 0 ? std::hypot(delta.x, delta.y) : -std::hypot(delta.x, delta.y);
  const double rot = delta.theta;
  const double trans_std = noise_.trans_per_m * std::sqrt(std::abs(trans));
  const double rot_std = std::sqrt(noise_.rot_per_rad * noise_.rot_per_rad * std::abs(rot) +
                                   noise_.rot_per_m * noise_.rot_per_m * std::abs(trans));
  const double trans_noisy = trans + trans_std * gaussian_.Next();
  const double rot_noisy = rot + rot_std * gaussian_.Next();
  const double mid = pose_.theta + rot_noisy / 2;
  pose_.x += trans_noisy * std::cos(mid);
  pose_.y += trans_noisy * std::sin(mid);
  pose_.theta = WrapAngle(pose_.theta + rot_noisy);
}

}  // namespace sonomap::sim
