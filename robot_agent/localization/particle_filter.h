#pragma once
// Monte Carlo localisation on the prior occupancy grid (paper 1, Sect. III-B;
// Thrun, Burgard & Fox, Probabilistic Robotics, ch. 8):
//
// - Motion: the odometry increment (rot1, trans, rot2) in the robot frame,
//   perturbed per particle with variances that grow with the distance
//   travelled and the angle turned (like sim/motion.h's odometry), so the
//   spread does not depend on how often the filter is updated.
// - Measurement: the likelihood field. The distance from each beam's endpoint
//   to the nearest occupied cell (OpenCV's distance transform of the map,
//   computed once) gives p = z_hit N(d; 0, sigma_hit) + z_rand; endpoints in
//   unknown cells or off the map score z_rand; no-return beams (+inf) and
//   beams beyond max_range are skipped. Beams are subsampled evenly.
// - Low-variance resampling when the effective sample size falls below
//   resample_ratio * N.
// - Estimate: the weighted mean (circular for the heading) and covariance.
//
// Frames: poses are robot base poses in the map frame; laser mountings are in
// the robot frame.

#include <Eigen/Core>
#include <random>
#include <vector>

#include "common/occupancy_grid.h"
#include "common/pose2.h"
#include "common/status.h"

namespace sonomap::localization {

struct ParticleFilterOptions {
  int particles = 500;
  // Odometry error growth (std after 1 m, after turning 1 rad, heading after 1 m).
  double trans_std_per_sqrt_m = 0.05;
  double rot_std_per_sqrt_rad = 0.05;
  double rot_std_per_sqrt_m = 0.03;
  // Likelihood field.
  double sigma_hit = 0.05;  // metres: one map cell
  double z_hit = 0.95;
  double z_rand = 0.05;
  int beams_per_laser = 60;
  double max_beam_range = 20.0;  // metres
  double resample_ratio = 0.5;
  // Spread of the initial particles around the initial guess.
  double initial_std_xy = 0.3;                  // metres
  double initial_std_theta = DegToRad(8.0);     // radians
  uint64_t seed = 1;

  Status Validate() const;
};

struct LaserSweepView {
  Pose2 mounting;            // laser pose in the robot frame
  double angle_min = 0;      // radians, laser frame
  double angle_increment = 0;
  const float* ranges = nullptr;
  int count = 0;
  double range_max = 30.0;
};

struct PoseEstimate {
  Pose2 pose;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();  // (x, y, theta)
};

class ParticleFilter {
 public:
  static Result<ParticleFilter> Create(const OccupancyGrid& map, const ParticleFilterOptions& options);

  // Spreads the particles around `guess`.
  void Initialise(const Pose2& guess);
  // Applies the odometry motion from `odom_before` to `odom_after`.
  void Predict(const Pose2& odom_before, const Pose2& odom_after);
  // Weighs the particles by the sweeps (taken together) and resamples if needed.
  void Correct(const std::vector<LaserSweepView>& sweeps);
  PoseEstimate Estimate() const;

  const std::vector<Pose2>& particles() const { return particles_; }
  int resamples() const { return resamples_; }

 private:
  ParticleFilter(const OccupancyGrid& map, const ParticleFilterOptions& options);
  double Gaussian() { return normal_(rng_); }

  ParticleFilterOptions options_;
  // log p per cell of the map grid (row-major like OccupancyGrid).
  std::vector<float> log_likelihood_;
  int width_ = 0, height_ = 0;
  double resolution_ = 0.05;
  Eigen::Vector2d origin_;
  float log_z_rand_ = 0;

  std::vector<Pose2> particles_;
  std::vector<double> weights_;  // normalised
  std::vector<double> log_weights_;
  std::vector<Eigen::Vector2f> endpoints_;  // scratch: beam endpoints in the robot frame
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  int resamples_ = 0;
};

}  // namespace sonomap::localization
