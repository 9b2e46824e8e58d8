#pragma once
// Planar rigid transforms and angle helpers. Angles are radians,
// counter-clockwise; a Pose2 maps points of its child frame into its parent
// frame (world_from_robot * p_robot = p_world).

#include <Eigen/Core>
#include <cmath>
#include <numbers>

namespace sonomap {

inline constexpr double kPi = std::numbers::pi;
inline constexpr double kTwoPi = 2.0 * std::numbers::pi;

constexpr double DegToRad(double deg) { return deg * (kPi / 180.0); }
constexpr double RadToDeg(double rad) { return rad * (180.0 / kPi); }

// Wraps to (-pi, pi].
inline double WrapAngle(double a) {
  a = std::remainder(a, kTwoPi);  // [-pi, pi]
  return a <= -kPi ? a + kTwoPi : a;
}
// Wraps to [0, 2*pi).
inline double WrapAnglePositive(double a) {
  a = std::fmod(a, kTwoPi);
  if (a < 0) a += kTwoPi;
  return a >= kTwoPi ? 0.0 : a;
}
// The signed smallest rotation from `from` to `to`, in (-pi, pi].
inline double AngleDifference(double to, double from) { return WrapAngle(to - from); }

struct Pose2 {
  double x = 0.0;
  double y = 0.0;
  double theta = 0.0;  // radians

  Eigen::Vector2d translation() const { return {x, y}; }

  // this * p: a point of the child frame in the parent frame.
  Eigen::Vector2d operator*(const Eigen::Vector2d& p) const {
    const double c = std::cos(theta), s = std::sin(theta);
    return {x + c * p.x() - s * p.y(), y + s * p.x() + c * p.y()};
  }
  // Composition: (a * b) maps b's child frame into a's parent frame.
  Pose2 operator*(const Pose2& b) const {
    const Eigen::Vector2d t = (*this) * b.translation();
    return {t.x(), t.y(), WrapAngle(theta + b.theta)};
  }
  Pose2 Inverse() const {
    const double c = std::cos(theta), s = std::sin(theta);
    return {-c * x - s * y, s * x - c * y, WrapAngle(-theta)};
  }
};

// Interpolates positions linearly and the heading along the shorter arc;
// u = 0 gives a, u = 1 gives b.
inline Pose2 Interpolate(const Pose2& a, const Pose2& b, double u) {
  return {a.x + u * (b.x - a.x), a.y + u * (b.y - a.y),
          WrapAngle(a.theta + u * AngleDifference(b.theta, a.theta))};
}

}  // namespace sonomap
