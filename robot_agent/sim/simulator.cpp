#include "robot_agent/sim/simulator.h"

#include <algorithm>
#include <cmath>

namespace sonomap::sim {
namespace {
constexpr int kMotionStepsPerBlock = 10;
}

Simulator::Simulator(Scenario scenario, const SimulatorOptions& options)
    : scenario_(std::move(scenario)),
      seed_(options.seed.value_or(scenario_.seed)),
      duration_s_(options.duration_s ? options.duration_s : scenario_.duration_s),
      follower_(scenario_.robot),
      odometry_(scenario_.robot.start, scenario_.robot.odometry_noise, seed_ * 1000 + 900),
      laser_noise_(seed_ * 1000 + 901),
      block_samples_(static_cast<size_t>(std::max(1.0, std::round(options.block_s * scenario_.robot.array.sample_rate_hz)))),
      next_sweep_(scenario_.robot.lasers.size(), 0),
      render_audio_(options.render_audio) {}

Result<std::unique_ptr<Simulator>> Simulator::Create(Scenario scenario, const SimulatorOptions& options) {
  if (options.duration_s && !(*options.duration_s > 0))
    return Status::Error("duration: expected a positive number of seconds");
  std::unique_ptr<Simulator> sim(new Simulator(std::move(scenario), options));
  const double duration = sim->ExpectedDuration();
  const std::string from = options.duration_s ? "--duration" : sim->scenario_.duration_s ? "duration_s" : "the path";
  const double limit = options.force ? kMaxForcedDurationS : kMaxDurationS;
  if (!(duration <= limit))
    return Status::Error(from + ": " + NumberText(duration) + " s of simulated time is over the " + NumberText(limit) +
                         " s limit" + (options.force ? "" : "; pass --force to run it anyway"));
  sim->world_ = std::make_unique<World>(sim->scenario_);
  auto acoustics = AcousticSimulator::Create(sim->scenario_, *sim->world_, sim->seed_, sim->block_samples_);
  if (!acoustics.ok())
    return sim->scenario_.file_path.empty() ? acoustics.status() : acoustics.status().WithContext(sim->scenario_.file_path);
  sim->acoustics_ = std::move(acoustics).value();
  return sim;
}

double Simulator::ExpectedDuration() const {
  return duration_s_ ? *duration_s_ : follower_.EstimatedDuration();
}

bool Simulator::Next(SimBlock& block) {
  if (done_) return false;
  const double fs = scenario_.robot.array.sample_rate_hz;
  const int64_t n0 = render_audio_ ? acoustics_->samples_rendered() : silent_samples_;
  const double t0 = static_cast<double>(n0) / fs;
  const double block_dt = static_cast<double>(block_samples_) / fs;
  if (duration_s_ && t0 >= *duration_s_ - 1e-12) {
    done_ = true;
    return false;
  }

  block.first_sample = n0;
  block.t_s = t0;
  block.samples = block_samples_;
  block.truth = {t0, follower_.pose()};
  block.odometry = {t0, odometry_.pose()};
  block.sweeps.clear();

  const Pose2 start = follower_.pose();
  const double v_start = follower_.linear_velocity();
  // Motion in sub-steps, keeping the poses for the laser sweeps in between.
  std::vector<Pose2> poses = {start};
  for (int i = 0; i < kMotionStepsPerBlock; ++i) {
    const Pose2 before = follower_.pose();
    follower_.Step(block_dt / kMotionStepsPerBlock);
    odometry_.Update(before, follower_.pose());
    poses.push_back(follower_.pose());
  }
  block.audio.resize(block_samples_ * channels());
  if (render_audio_) {
    acoustics_->RenderBlock(start, follower_.pose(), v_start, follower_.linear_velocity(), block.audio.data());
  } else {
    std::fill(block.audio.begin(), block.audio.end(), 0.0f);
    silent_samples_ += static_cast<int64_t>(block_samples_);
  }

  for (size_t l = 0; l < scenario_.robot.lasers.size(); ++l) {
    const sensor::LaserMounting& laser = scenario_.robot.lasers[l];
    while (true) {
      const double t = static_cast<double>(next_sweep_[l]) / laser.rate_hz;
      if (t >= t0 + block_dt - 1e-12) break;
      ++next_sweep_[l];
      const double u = std::clamp((t - t0) / block_dt * kMotionStepsPerBlock, 0.0, double{kMotionStepsPerBlock});
      const size_t i = std::min(static_cast<size_t>(u), size_t{kMotionStepsPerBlock - 1});
      const Pose2 robot = Interpolate(poses[i], poses[i + 1], u - static_cast<double>(i));
      const Pose2 sensor = robot * laser.pose;
      LaserSweep sweep{static_cast<int>(l), t, std::vector<float>(static_cast<size_t>(laser.rays))};
      for (int r = 0; r < laser.rays; ++r) {
        double range = world_->CastLaser(sensor.translation(), sensor.theta + laser.RayAngle(r), laser.max_range, laser.height);
        if (std::isfinite(range)) {
          range = std::max(0.0, range + laser.range_noise_std * laser_noise_.Next());
          if (range > laser.max_range) range = std::numeric_limits<double>::infinity();
        }
        sweep.ranges[static_cast<size_t>(r)] = static_cast<float>(range);
      }
      block.sweeps.push_back(std::move(sweep));
    }
  }

  // Without a fixed duration the run ends once the robot has stopped at the
  // end of its path; a short tail keeps the last scans complete.
  if (!duration_s_ && follower_.finished()) {
    stopped_for_s_ += block_dt;
    if (stopped_for_s_ >= 0.5) done_ = true;
  }
  // A path the base cannot finish (it always can; this guards the loop).
  if (!duration_s_ && t0 > 10 * follower_.EstimatedDuration() + 60) done_ = true;
  return true;
}

}  // namespace sonomap::sim
