// The particle filter alone, on a hand-made map with exact (ray-cast) laser
// sweeps: convergence from an off guess, tracking while moving, bad options.

#include "robot_agent/localization/particle_filter.h"

#include <gtest/gtest.h>

#include <cmath>

namespace sonomap::localization {
namespace {

// A 6 m x 4 m room at 5 cm with a 1 m x 0.5 m block off-centre (so the room
// is not symmetric): walls occupied, inside free.
OccupancyGrid Room() {
  OccupancyGrid g(120, 80, 0.05, Eigen::Vector2d(0, 0), Cell::kFree);
  for (int x = 0; x < 120; ++x)
    for (int y = 0; y < 80; ++y) {
      const bool wall = x < 2 || y < 2 || x >= 118 || y >= 78;
      const bool block = x >= 80 && x < 100 && y >= 50 && y < 60;
      if (wall || block) g.set({x, y}, Cell::kOccupied);
    }
  return g;
}

// A 270-degree sweep of 541 rays from `pose` (a laser at the robot's centre).
std::vector<float> Sweep(const OccupancyGrid& map, const Pose2& pose, double angle_min, double increment, int rays) {
  std::vector<float> ranges(static_cast<size_t>(rays));
  for (int i = 0; i < rays; ++i) {
    const auto hit = map.CastRay(pose.translation(), pose.theta + angle_min + i * increment, 20.0);
    ranges[static_cast<size_t>(i)] = hit ? static_cast<float>(hit->range) : std::numeric_limits<float>::infinity();
  }
  return ranges;
}

struct Error {
  double position, heading_deg;
};

Error ErrorOf(const ParticleFilter& pf, const Pose2& truth) {
  const Pose2 e = pf.Estimate().pose;
  return {(e.translation() - truth.translation()).norm(), std::abs(RadToDeg(AngleDifference(e.theta, truth.theta)))};
}

// The motion model spreads the particles only as the robot moves (as AMCL
// does), so convergence needs motion: here 1 cm per sweep.
TEST(ParticleFilterTest, ConvergesFromAnOffGuess) {
  const OccupancyGrid map = Room();
  auto pf = ParticleFilter::Create(map, {});
  ASSERT_TRUE(pf.ok()) << pf.message();
  Pose2 truth{2.0, 1.5, 0.3};
  pf->Initialise({2.25, 1.35, 0.3 + DegToRad(6)});
  const double angle_min = -DegToRad(135), increment = DegToRad(270) / 540;
  for (int i = 0; i < 60; ++i) {
    const Pose2 before = truth;
    truth = truth * Pose2{0.01, 0.0, 0.0};
    pf->Predict(before, truth);
    const auto ranges = Sweep(map, truth, angle_min, increment, 541);
    pf->Correct({{{0, 0, 0}, angle_min, increment, ranges.data(), 541, 20.0}});
  }
  const Error e = ErrorOf(*pf, truth);
  EXPECT_LT(e.position, 0.05);
  EXPECT_LT(e.heading_deg, 2.0);
  EXPECT_GT(pf->resamples(), 0);
  // The covariance says it is sure (a few centimetres).
  EXPECT_LT(std::sqrt(pf->Estimate().covariance(0, 0)), 0.05);
}

TEST(ParticleFilterTest, TracksAMovingRobotWhoseOdometryDrifts) {
  const OccupancyGrid map = Room();
  auto pf = ParticleFilter::Create(map, {});
  ASSERT_TRUE(pf.ok());
  Pose2 truth{1.0, 1.0, 0.0}, odometry = truth;
  pf->Initialise(truth);
  const double angle_min = -DegToRad(135), increment = DegToRad(270) / 540;
  double worst = 0;
  for (int step = 0; step < 150; ++step) {
    // 2 cm forward and a slight turn per step; the odometry reports 5 % too
    // far and no turn at all.
    const Pose2 motion{0.02, 0.0, DegToRad(0.3)};
    const Pose2 reported{0.021, 0.0, 0.0};
    truth = truth * motion;
    const Pose2 before = odometry;
    odometry = odometry * reported;
    pf->Predict(before, odometry);
    const auto ranges = Sweep(map, truth, angle_min, increment, 541);
    pf->Correct({{{0, 0, 0}, angle_min, increment, ranges.data(), 541, 20.0}});
    if (step > 10) worst = std::max(worst, ErrorOf(*pf, truth).position);
  }
  EXPECT_LT(worst, 0.08);  // the odometry alone is off by > 0.3 m by now
  EXPECT_GT((odometry.translation() - truth.translation()).norm(), 0.3);
}

TEST(ParticleFilterTest, BadOptionsNameTheField) {
  ParticleFilterOptions o;
  o.particles = 3;
  EXPECT_EQ(ParticleFilter::Create(Room(), o).message(), "particles: expected an integer in [10, 1000000], got 3");
  EXPECT_FALSE(ParticleFilter::Create(OccupancyGrid(), {}).ok());  // an empty map
}

}  // namespace
}  // namespace sonomap::localization
