#include "robot_agent/localization/particle_filter.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <sstream>

namespace sonomap::localization {

Status ParticleFilterOptions::Validate() const {
  const auto bad = [](const char* field, const char* what, double v) {
    std::ostringstream s;
    s << field << ": expected " << what << ", got " << v;
    return Status::Error(s.str());
  };
  if (particles < 10 || particles > 1000000) return bad("particles", "an integer in [10, 1000000]", particles);
  if (!(sigma_hit > 0)) return bad("sigma_hit", "a positive distance", sigma_hit);
  if (!(z_hit > 0) || !(z_rand > 0)) return bad("z_hit/z_rand", "positive weights", std::min(z_hit, z_rand));
  if (beams_per_laser < 1) return bad("beams_per_laser", "an integer >= 1", beams_per_laser);
  if (!(resample_ratio > 0 && resample_ratio <= 1)) return bad("resample_ratio", "a ratio in (0, 1]", resample_ratio);
  for (double v : {trans_std_per_sqrt_m, rot_std_per_sqrt_rad, rot_std_per_sqrt_m, initial_std_xy, initial_std_theta})
    if (!(v >= 0)) return bad("noise", "figures >= 0", v);
  return OkStatus();
}

ParticleFilter::ParticleFilter(const OccupancyGrid& map, const ParticleFilterOptions& options)
    : options_(options),
      width_(map.width()),
      height_(map.height()),
      resolution_(map.resolution()),
      origin_(map.origin()),
      rng_(options.seed) {
  // Distance (cells) from every cell to the nearest occupied one.
  cv::Mat free(height_, width_, CV_8UC1);
  for (int y = 0; y < height_; ++y)
    for (int x = 0; x < width_; ++x) free.at<uint8_t>(y, x) = map.at({x, y}) == Cell::kOccupied ? 0 : 255;
  cv::Mat distance;
  cv::distanceTransform(free, distance, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  log_z_rand_ = static_cast<float>(std::log(options.z_rand));
  log_likelihood_.resize(static_cast<size_t>(width_) * static_cast<size_t>(height_));
  const double inv_two_sigma2 = 1.0 / (2.0 * options.sigma_hit * options.sigma_hit);
  for (int y = 0; y < height_; ++y)
    for (int x = 0; x < width_; ++x) {
      const size_t i = static_cast<size_t>(y) * static_cast<size_t>(width_) + static_cast<size_t>(x);
      if (map.at({x, y}) == Cell::kUnknown) {
        log_likelihood_[i] = log_z_rand_;
        continue;
      }
      const double d = distance.at<float>(y, x) * resolution_;
      log_likelihood_[i] = static_cast<float>(std::log(options.z_hit * std::exp(-d * d * inv_two_sigma2) + options.z_rand));
    }
}

Result<ParticleFilter> ParticleFilter::Create(const OccupancyGrid& map, const ParticleFilterOptions& options) {
  SONOMAP_RETURN_IF_ERROR(options.Validate());
  if (map.width() < 1 || map.height() < 1) return Status::Error("map: empty occupancy grid");
  return ParticleFilter(map, options);
}

void ParticleFilter::Initialise(const Pose2& guess) {
  const int n = options_.particles;
  particles_.resize(static_cast<size_t>(n));
  for (Pose2& p : particles_)
    p = {guess.x + options_.initial_std_xy * Gaussian(), guess.y + options_.initial_std_xy * Gaussian(),
         WrapAngle(guess.theta + options_.initial_std_theta * Gaussian())};
  weights_.assign(static_cast<size_t>(n), 1.0 / n);
  log_weights_.assign(static_cast<size_t>(n), 0.0);
}

void ParticleFilter::Predict(const Pose2& before, const Pose2& after) {
  const Pose2 delta = before.Inverse() * after;  // in the robot frame at `before`
  const double trans = std::hypot(delta.x, delta.y);
  // rot1: the direction of travel (forward or backward), rot2: the rest.
  double rot1 = trans > 1e-6 ? std::atan2(delta.y, delta.x) : 0.0;
  double sign = 1.0;
  if (std::abs(rot1) > kPi / 2) {  // driving backwards
    rot1 = WrapAngle(rot1 - kPi);
    sign = -1.0;
  }
  const double rot2 = WrapAngle(delta.theta - rot1);
  const double turn = std::abs(rot1) + std::abs(rot2);
  const double trans_std = options_.trans_std_per_sqrt_m * std::sqrt(trans);
  const double rot_std = std::sqrt(options_.rot_std_per_sqrt_rad * options_.rot_std_per_sqrt_rad * turn +
                                   options_.rot_std_per_sqrt_m * options_.rot_std_per_sqrt_m * trans);
  for (Pose2& p : particles_) {
    const double r1 = rot1 + rot_std * Gaussian() / std::sqrt(2.0);
    const double t = sign * trans + trans_std * Gaussian();
    const double r2 = rot2 + rot_std * Gaussian() / std::sqrt(2.0);
    p.x += t * std::cos(p.theta + r1);
    p.y += t * std::sin(p.theta + r1);
    p.theta = WrapAngle(p.theta + r1 + r2);
  }
}

void ParticleFilter::Correct(const std::vector<LaserSweepView>& sweeps) {
  // Beam endpoints in the robot frame, once for all particles.
  endpoints_.clear();
  for (const auto& s : sweeps) {
    const int step = std::max(1, s.count / options_.beams_per_laser);
    for (int i = step / 2; i < s.count; i += step) {
      const float r = s.ranges[i];
      if (!std::isfinite(r) || r <= 0 || r >= s.range_max || r > options_.max_beam_range) continue;
      const double a = s.angle_min + i * s.angle_increment;
      const Eigen::Vector2d p = s.mounting * Eigen::Vector2d(r * std::cos(a), r * std::sin(a));
      endpoints_.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()));
    }
  }
  if (endpoints_.empty()) return;
  const float inv_res = static_cast<float>(1.0 / resolution_);
  const float ox = static_cast<float>(origin_.x()), oy = static_cast<float>(origin_.y());
  double best = -std::numeric_limits<double>::infinity();
  for (size_t k = 0; k < particles_.size(); ++k) {
    const Pose2& p = particles_[k];
    const float c = static_cast<float>(std::cos(p.theta)), s = static_cast<float>(std::sin(p.theta));
    const float px = static_cast<float>(p.x), py = static_cast<float>(p.y);
    float sum = 0;
    for (const auto& e : endpoints_) {
      const int cx = static_cast<int>(std::floor((px + c * e.x() - s * e.y() - ox) * inv_res));
      const int cy = static_cast<int>(std::floor((py + s * e.x() + c * e.y() - oy) * inv_res));
      sum += (cx >= 0 && cy >= 0 && cx < width_ && cy < height_)
                 ? log_likelihood_[static_cast<size_t>(cy) * static_cast<size_t>(width_) + static_cast<size_t>(cx)]
                 : log_z_rand_;
    }
    log_weights_[k] += sum;
    best = std::max(best, log_weights_[k]);
  }
  // Normalise (in log space first: the products underflow otherwise).
  double total = 0;
  for (size_t k = 0; k < particles_.size(); ++k) total += weights_[k] = std::exp(log_weights_[k] - best);
  double sum_sq = 0;
  for (size_t k = 0; k < particles_.size(); ++k) {
    weights_[k] /= total;
    log_weights_[k] = std::log(std::max(weights_[k], 1e-300));
    sum_sq += weights_[k] * weights_[k];
  }
  const double n_eff = 1.0 / sum_sq;
  if (n_eff >= options_.resample_ratio * static_cast<double>(particles_.size())) return;
  // Low-variance (systematic) resampling.
  const size_t n = particles_.size();
  std::vector<Pose2> next(n);
  const double step = 1.0 / static_cast<double>(n);
  double u = std::uniform_real_distribution<double>(0.0, step)(rng_);
  double cumulative = weights_[0];
  size_t i = 0;
  for (size_t m = 0; m < n; ++m, u += step) {
    while (u > cumulative && i + 1 < n) cumulative += weights_[++i];
    next[m] = particles_[i];
  }
  particles_ = std::move(next);
  weights_.assign(n, step);
  log_weights_.assign(n, std::log(step));
  ++resamples_;
}

PoseEstimate ParticleFilter::Estimate() const {
  PoseEstimate e;
  double x = 0, y = 0, cs = 0, sn = 0;
  for (size_t k = 0; k < particles_.size(); ++k) {
    const double w = weights_[k];
    x += w * particles_[k].x;
    y += w * particles_[k].y;
    cs += w * std::cos(particles_[k].theta);
    sn += w * std::sin(particles_[k].theta);
  }
  e.pose = {x, y, std::atan2(sn, cs)};
  for (size_t k = 0; k < particles_.size(); ++k) {
    const Eigen::Vector3d d(particles_[k].x - x, particles_[k].y - y, AngleDifference(particles_[k].theta, e.pose.theta));
    e.covariance += weights_[k] * d * d.transpose();
  }
  return e;
}

}  // namespace sonomap::localization
