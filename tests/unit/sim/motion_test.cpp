#include "robot_agent/sim/motion.h"

#include <gtest/gtest.h>

#include "tests/unit/sim/sim_test_util.h"

namespace sonomap::sim {
namespace {

double DistanceToSegment(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
  return (a + t * ab - p).norm();
}

Robot SquareLoop(int loops) {
  Robot r;
  r.start = {1, 1, 0};
  r.speed = 0.8;
  r.path = {{7, 1}, {7, 7}, {1, 7}, {1, 1}};
  r.loops = loops;
  return r;
}

TEST(PathFollowerTest, FollowsTheSquareWithBoundedAccelerationAndStops) {
  const Robot robot = SquareLoop(2);
  const BaseLimits limits;
  PathFollower follower(robot, limits);
  const double dt = 0.001;
  double t = 0, worst_offset = 0, worst_accel = 0, worst_turn_rate = 0, top_speed = 0, travelled = 0;
  double v_prev = 0;
  Eigen::Vector2d prev = follower.pose().translation();
  std::vector<Eigen::Vector2d> corners = {{1, 1}, {7, 1}, {7, 7}, {1, 7}, {1, 1}};
  while (!follower.finished() && t < 200) {
    follower.Step(dt);
    t += dt;
    const Eigen::Vector2d p = follower.pose().translation();
    travelled += (p - prev).norm();
    prev = p;
    double offset = 1e9;
    for (size_t i = 0; i + 1 < corners.size(); ++i) offset = std::min(offset, DistanceToSegment(p, corners[i], corners[i + 1]));
    worst_offset = std::max(worst_offset, offset);
    worst_accel = std::max(worst_accel, std::abs(follower.linear_velocity() - v_prev) / dt);
    worst_turn_rate = std::max(worst_turn_rate, std::abs(follower.angular_velocity()));
    top_speed = std::max(top_speed, follower.linear_velocity());
    v_prev = follower.linear_velocity();
  }
  ASSERT_TRUE(follower.finished()) << "did not finish in " << t << " s";
  EXPECT_LT((follower.pose().translation() - Eigen::Vector2d(1, 1)).norm(), limits.waypoint_tolerance);
  EXPECT_LT(worst_offset, 0.10);  // stays on the corridor's centre line
  EXPECT_LE(worst_accel, limits.max_accel * 1.0001);
  EXPECT_LE(worst_turn_rate, limits.max_turn_rate * 1.0001);
  EXPECT_NEAR(top_speed, 0.8, 1e-6);
  EXPECT_NEAR(travelled, 2 * 24.0, 0.5);  // two loops of 24 m
  EXPECT_LT(t, follower.EstimatedDuration() * 1.2);
  EXPECT_GT(t, 48.0 / 0.8);
}

TEST(OdometryTest, NoiselessOdometryIsTheTruth) {
  PathFollower follower(SquareLoop(1));
  Odometry odometry(follower.pose(), OdometryNoise{}, 1);
  for (int i = 0; i < 20000; ++i) {
    const Pose2 before = follower.pose();
    follower.Step(0.001);
    odometry.Update(before, follower.pose());
  }
  EXPECT_NEAR(odometry.pose().x, follower.pose().x, 1e-6);
  EXPECT_NEAR(odometry.pose().y, follower.pose().y, 1e-6);
  EXPECT_NEAR(odometry.pose().theta, follower.pose().theta, 1e-6);
}

TEST(OdometryTest, ErrorGrowsWithDistanceIndependentlyOfStepSize) {
  // Drive 10 m straight many times; the spread of the final x and heading
  // errors must match trans_per_m * sqrt(10) and rot_per_m * sqrt(10),
  // whether the odometry is fed at 1 kHz or 100 Hz.
  const OdometryNoise noise{0.02, 0.02, 0.01};
  for (const int steps : {10000, 1000}) {
    double sx = 0, sth = 0;
    const int runs = 400;
    for (int run = 0; run < runs; ++run) {
      Odometry odometry({0, 0, 0}, noise, 1000 + run);
      for (int i = 0; i < steps; ++i)
        odometry.Update({10.0 * i / steps, 0, 0}, {10.0 * (i + 1) / steps, 0, 0});
      sx += (odometry.pose().x - 10) * (odometry.pose().x - 10);
      sth += odometry.pose().theta * odometry.pose().theta;
    }
    EXPECT_NEAR(std::sqrt(sx / runs), 0.02 * std::sqrt(10.0), 0.15 * 0.02 * std::sqrt(10.0)) << steps;
    EXPECT_NEAR(std::sqrt(sth / runs), 0.01 * std::sqrt(10.0), 0.15 * 0.01 * std::sqrt(10.0)) << steps;
  }
}

TEST(SimulatorTest, BlocksCarryPosesAndLaserSweepsAtTheirRates) {
  auto scenario = LoadScenario("robot_agent/scenarios/corridor-3src.json");
  ASSERT_TRUE(scenario.ok()) << scenario.message();
  SimulatorOptions options;
  options.duration_s = 1.0;
  auto sim = Simulator::Create(*scenario, options);
  ASSERT_TRUE(sim.ok()) << sim.message();
  SimBlock block;
  int blocks = 0, sweeps[2] = {0, 0};
  double last_t = -1;
  while ((*sim)->Next(block)) {
    ++blocks;
    EXPECT_EQ(block.samples, 480u);
    EXPECT_EQ(block.audio.size(), 480u * 16);
    EXPECT_GT(block.truth.t_s, last_t);
    last_t = block.truth.t_s;
    for (const auto& s : block.sweeps) {
      ++sweeps[s.laser];
      EXPECT_EQ(s.ranges.size(), 1080u);
      EXPECT_GE(s.t_s, block.t_s);
      EXPECT_LT(s.t_s, block.t_s + 0.01);
      // In a 2 m wide corridor the robot sees walls around it.
      int finite = 0;
      for (float r : s.ranges) finite += std::isfinite(r);
      EXPECT_GT(finite, 1000);
    }
  }
  EXPECT_EQ(blocks, 100);  // 100 Hz poses
  EXPECT_EQ(sweeps[0], 40);
  EXPECT_EQ(sweeps[1], 40);
}

TEST(SimulatorTest, UnreadableWavSourceIsAnError) {
  auto scenario = LoadScenario("robot_agent/scenarios/room-1src.json");
  ASSERT_TRUE(scenario.ok());
  scenario->sources[0].signal = {Signal::Kind::kWav, "/nonexistent.wav"};
  const auto sim = Simulator::Create(*scenario);
  ASSERT_FALSE(sim.ok());
  EXPECT_NE(sim.message().find("sources[0]: signal.wav: cannot open /nonexistent.wav"), std::string::npos) << sim.message();
}

}  // namespace
}  // namespace sonomap::sim
