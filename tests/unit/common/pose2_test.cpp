#include "common/pose2.h"

#include <gtest/gtest.h>

namespace sonomap {
namespace {

TEST(AngleTest, WrapAngleIntoHalfOpenRange) {
  EXPECT_DOUBLE_EQ(WrapAngle(kPi), kPi);
  EXPECT_DOUBLE_EQ(WrapAngle(-kPi), kPi);
  EXPECT_NEAR(WrapAngle(3 * kPi / 2), -kPi / 2, 1e-12);
  EXPECT_NEAR(WrapAngle(-5 * kPi / 2), -kPi / 2, 1e-12);
  EXPECT_NEAR(WrapAnglePositive(-0.25), kTwoPi - 0.25, 1e-12);
  EXPECT_EQ(WrapAnglePositive(kTwoPi), 0.0);
}

TEST(AngleTest, DifferenceTakesShorterWay) {
  EXPECT_NEAR(AngleDifference(DegToRad(10), DegToRad(350)), DegToRad(20), 1e-12);
  EXPECT_NEAR(AngleDifference(DegToRad(350), DegToRad(10)), DegToRad(-20), 1e-12);
}

TEST(Pose2Test, ComposeAndInvert) {
  const Pose2 a{1.0, 2.0, kPi / 2};
  const Eigen::Vector2d p = a * Eigen::Vector2d(1.0, 0.0);
  EXPECT_NEAR(p.x(), 1.0, 1e-12);
  EXPECT_NEAR(p.y(), 3.0, 1e-12);
  const Pose2 identity = a * a.Inverse();
  EXPECT_NEAR(identity.x, 0, 1e-12);
  EXPECT_NEAR(identity.y, 0, 1e-12);
  EXPECT_NEAR(identity.theta, 0, 1e-12);
  const Pose2 b{0.5, -0.2, 0.3};
  const Eigen::Vector2d q(0.7, 0.1);
  EXPECT_TRUE(((a * b) * q).isApprox(a * (b * q), 1e-12));
}

TEST(Pose2Test, InterpolateAcrossPi) {
  const Pose2 m = Interpolate({0, 0, DegToRad(170)}, {2, 4, DegToRad(-170)}, 0.5);
  EXPECT_NEAR(m.x, 1.0, 1e-12);
  EXPECT_NEAR(m.y, 2.0, 1e-12);
  EXPECT_NEAR(std::abs(m.theta), kPi, 1e-12);
}

}  // namespace
}  // namespace sonomap
