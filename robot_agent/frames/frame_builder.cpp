#include "robot_agent/frames/frame_builder.h"

#include <chrono>
#include <cmath>

#include "common/proto_conversions.h"
#include "common/version.h"

namespace sonomap::frames {
namespace {

double Since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

v1::DoaMethod ToProto(doa::Method m) {
  switch (m) {
    case doa::Method::kSrp: return v1::DOA_METHOD_SRP;
    case doa::Method::kSrpPhat: return v1::DOA_METHOD_SRP_PHAT;
    case doa::Method::kMusic: return v1::DOA_METHOD_MUSIC;
  }
  return v1::DOA_METHOD_UNSPECIFIED;
}

}  // namespace

doa::DoaOptions DefaultDoaOptions(const sensors::SensorSetup& setup) {
  return DoaOptionsFrom(setup.processing, setup.fs, setup.microphones, setup.speed_of_sound);
}

doa::DoaOptions DoaOptionsFrom(const sim::Processing& p, double fs, const std::vector<Eigen::Vector3d>& microphones,
                               double speed_of_sound) {
  doa::DoaOptions o;
  o.fs = fs;
  o.mics = microphones;
  o.speed_of_sound = speed_of_sound;
  if (auto m = doa::ParseMethod(p.method); m.ok()) o.method = *m;
  o.window_s = p.window_s;
  o.hop_s = p.hop_s;
  o.frames_per_scan = p.frames_per_scan;
  o.band_min_hz = p.band_min_hz;
  o.band_max_hz = p.band_max_hz;
  o.azimuths = p.azimuths;
  o.music_sources = p.music_sources.value_or(0);
  return o;
}

Result<std::unique_ptr<FrameBuilder>> FrameBuilder::Create(const sensors::SensorSetup& setup,
                                                           const FrameBuilderOptions& options) {
  doa::DoaOptions doa_options = options.doa;
  doa_options.fs = setup.fs;
  doa_options.mics = setup.microphones;
  doa_options.speed_of_sound = setup.speed_of_sound;
  auto doa = doa::DoaPipeline::Create(doa_options, 1);
  if (!doa.ok()) return doa.status().WithContext("processing");
  std::optional<localization::ParticleFilter> filter;
  if (!setup.lasers.empty()) {
    auto pf = localization::ParticleFilter::Create(setup.map, options.localization);
    if (!pf.ok()) return pf.status().WithContext("localisation");
    filter = std::move(pf).value();
    filter->Initialise(options.initial_guess.value_or(setup.start_pose));
  }
  FrameBuilderOptions stored = options;
  stored.doa = doa_options;
  return std::unique_ptr<FrameBuilder>(new FrameBuilder(setup, stored, std::move(doa).value(), std::move(filter)));
}

FrameBuilder::FrameBuilder(const sensors::SensorSetup& setup, const FrameBuilderOptions& options,
                           std::unique_ptr<doa::DoaPipeline> doa, std::optional<localization::ParticleFilter> filter)
    : setup_(setup),
      options_(options),
      doa_(std::move(doa)),
      filter_(std::move(filter)),
      recent_sweeps_(setup.lasers.size()) {}

v1::Hello FrameBuilder::MakeHello() const {
  v1::Hello h;
  h.set_software_version(std::string("sonomap-agent ") + kVersion);
  *h.mutable_prior_map() = sonomap::ToProto(setup_.map);
  auto& array = *h.mutable_array();
  for (const auto& m : setup_.microphones) {
    auto& v = *array.add_microphones();
    v.set_x(m.x());
    v.set_y(m.y());
    v.set_z(m.z());
  }
  array.set_sample_rate_hz(setup_.fs);
  const auto& d = options_.doa;
  auto& p = *h.mutable_processing();
  p.set_method(ToProto(d.method));
  p.set_window_s(d.window_s);
  p.set_hop_s(d.hop_s);
  p.set_frames_per_scan(static_cast<uint32_t>(d.frames_per_scan));
  p.set_band_min_hz(d.band_min_hz);
  p.set_band_max_hz(d.band_max_hz);
  p.set_azimuths(static_cast<uint32_t>(d.azimuths));
  p.set_music_sources(static_cast<uint32_t>(d.music_sources));
  p.set_speed_of_sound(d.speed_of_sound);
  for (const auto& l : setup_.lasers) {
    auto& m = *h.add_lasers();
    m.set_name(l.name);
    *m.mutable_pose() = sonomap::ToProto(l.pose);
    m.set_height(l.height);
    m.set_angle_min(l.RayAngle(0));
    m.set_angle_increment(l.AngleIncrement());
    m.set_rays(static_cast<uint32_t>(l.rays));
    m.set_range_max(l.max_range);
    m.set_rate_hz(l.rate_hz);
  }
  h.set_started_at_unix_ns(ToUnixNanos(setup_.start_time));
  h.set_source_description(setup_.description);
  return h;
}

std::optional<Pose2> FrameBuilder::Interpolated(const std::deque<io::TimedPose>& poses, double t) {
  if (poses.empty()) return std::nullopt;
  if (t <= poses.front().t_s) return poses.front().pose;
  if (t >= poses.back().t_s) return poses.back().pose;
  // The last sample at or before t (from the back: t is recent).
  size_t i = poses.size() - 1;
  while (i > 0 && poses[i].t_s > t) --i;
  const auto& a = poses[i];
  const auto& b = poses[i + 1];
  return Interpolate(a.pose, b.pose, (t - a.t_s) / (b.t_s - a.t_s));
}

std::optional<Pose2> FrameBuilder::OdometryAt(double t) const { return Interpolated(odometry_, t); }

void FrameBuilder::Push(const sensors::SensorChunk& chunk, std::vector<v1::Frame>& frames) {
  for (const auto& p : chunk.odometry) odometry_.push_back(p);
  if (!odometry_first_ && !odometry_.empty()) odometry_first_ = odometry_.front().pose;
  for (const auto& p : chunk.ground_truth) truth_.push_back(p);
  const auto t0 = std::chrono::steady_clock::now();
  scans_scratch_.clear();
  doa_->Push(chunk.audio.data(), chunk.samples, scans_scratch_);
  doa_cpu_s_ += Since(t0);
  for (auto& s : scans_scratch_) pending_scans_.push_back(std::move(s));
  for (const auto& s : chunk.sweeps) {
    pending_sweeps_.push_back(s);
    auto& recent = recent_sweeps_[static_cast<size_t>(s.laser)];
    recent.push_back(s);
    if (recent.size() > 8) recent.pop_front();
  }
  ProcessSweeps(false);
  EmitReady(false, frames);
}

void FrameBuilder::Finish(std::vector<v1::Frame>& frames) {
  scans_scratch_.clear();
  doa_->Flush(scans_scratch_);
  for (auto& s : scans_scratch_) pending_scans_.push_back(std::move(s));
  ProcessSweeps(true);
  EmitReady(true, frames);
}

void FrameBuilder::ProcessSweeps(bool flush) {
  if (!filter_) {
    pending_sweeps_.clear();
    return;
  }
  const auto t0 = std::chrono::steady_clock::now();
  while (!pending_sweeps_.empty() && !odometry_.empty()) {
    const double t = pending_sweeps_.front().scan.t_s;
    // The odometry must reach the sweep's time (interpolation, not extrapolation).
    if (!flush && odometry_.back().t_s < t) break;
    // The sweeps taken at t are at the front; the views point into them
    // (a deque's elements stay put) until they are popped after Correct.
    std::vector<localization::LaserSweepView> views;
    size_t count = 0;
    for (; count < pending_sweeps_.size() && std::abs(pending_sweeps_[count].scan.t_s - t) < 1e-9; ++count) {
      const auto& s = pending_sweeps_[count];
      const sim::Laser& l = setup_.lasers[static_cast<size_t>(s.laser)];
      views.push_back({l.pose, l.RayAngle(0), l.AngleIncrement(), s.scan.ranges.data(),
                       static_cast<int>(s.scan.ranges.size()), l.max_range});
    }
    const Pose2 odom = *OdometryAt(t);
    if (!filter_odometry_) filter_odometry_ = odom;
    filter_->Predict(*filter_odometry_, odom);
    filter_odometry_ = odom;
    filter_->Correct(views);
    pending_sweeps_.erase(pending_sweeps_.begin(), pending_sweeps_.begin() + static_cast<std::ptrdiff_t>(count));
    estimates_.push_back({t, filter_->Estimate(), odom});
    last_sweep_t_ = t;
  }
  localization_cpu_s_ += Since(t0);
}

void FrameBuilder::EmitReady(bool flush, std::vector<v1::Frame>& frames) {
  while (!pending_scans_.empty()) {
    const double t = pending_scans_.front().centre_sample() / setup_.fs;
    if (!flush && filter_ && last_sweep_t_ < t) break;
    frames.push_back(MakeFrame(pending_scans_.front()));
    pending_scans_.pop_front();
  }
  // Forget what no waiting scan can need (they are in time order).
  const double horizon = (pending_scans_.empty() ? last_sweep_t_ : pending_scans_.front().centre_sample() / setup_.fs) - 1.0;
  while (odometry_.size() > 2 && odometry_[1].t_s < horizon) odometry_.pop_front();
  while (truth_.size() > 2 && truth_[1].t_s < horizon) truth_.pop_front();
  while (estimates_.size() > 2 && estimates_[1].t_s < horizon) estimates_.pop_front();
}

v1::Frame FrameBuilder::MakeFrame(const doa::AudioScan& scan) {
  const double t = scan.centre_sample() / setup_.fs;
  const Pose2 odom_t = OdometryAt(t).value_or(Pose2{});
  // Dead reckoning: the start pose moved by the odometry since its first sample.
  const Pose2 odom_start = odometry_first_ ? *odometry_first_ : (odometry_.empty() ? Pose2{} : odometry_.front().pose);
  const Pose2 dead_reckoning = setup_.start_pose * (odom_start.Inverse() * odom_t);
  Pose2 pose = dead_reckoning;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  bool have_covariance = false;
  for (auto it = estimates_.rbegin(); it != estimates_.rend(); ++it) {
    if (it->t_s > t + 1e-9) continue;
    pose = it->estimate.pose * (it->odometry.Inverse() * odom_t);
    covariance = it->estimate.covariance;
    have_covariance = true;
    break;
  }

  v1::Frame f;
  f.set_seq(++seq_);
  f.set_time_unix_ns(ToUnixNanos(setup_.start_time) + FromSeconds(t).count());
  *f.mutable_pose()->mutable_pose() = sonomap::ToProto(pose);
  if (have_covariance)
    for (int i = 0; i < 9; ++i) f.mutable_pose()->add_covariance(covariance(i / 3, i % 3));

  const auto& d = options_.doa;
  auto& a = *f.mutable_audio();
  a.set_method(ToProto(scan.method));
  a.set_unit(scan.calibrated ? v1::SCAN_POWER_UNIT_MEAN_SQUARE_PA2 : v1::SCAN_POWER_UNIT_DIMENSIONLESS);
  const double bin_hz = d.fs / d.window_samples();
  a.set_band_min_hz(d.bin_min() * bin_hz);
  a.set_band_max_hz(d.bin_max() * bin_hz);
  a.set_azimuth_start(0.0);
  a.mutable_powers()->Assign(scan.powers.begin(), scan.powers.end());
  for (const auto& p : scan.peaks) {
    auto& peak = *a.add_peaks();
    peak.set_azimuth(p.azimuth);
    peak.set_power(p.power);
    peak.set_width(p.width);
  }
  const int64_t start_ns = ToUnixNanos(setup_.start_time);
  a.set_window_start_unix_ns(start_ns + FromSeconds(static_cast<double>(scan.first_sample) / d.fs).count());
  a.set_window_end_unix_ns(start_ns + FromSeconds(static_cast<double>(scan.end_sample - 1) / d.fs).count());

  for (size_t l = 0; l < recent_sweeps_.size(); ++l) {
    const auto& recent = recent_sweeps_[l];
    const sensors::SensorChunk::Sweep* nearest = nullptr;
    for (const auto& s : recent)
      if (!nearest || std::abs(s.scan.t_s - t) < std::abs(nearest->scan.t_s - t)) nearest = &s;
    if (!nearest) continue;
    const sim::Laser& laser = setup_.lasers[l];
    auto& out = *f.add_lasers();
    out.set_name(laser.name);
    *out.mutable_mounting() = sonomap::ToProto(laser.pose);
    out.set_angle_min(laser.RayAngle(0));
    out.set_angle_increment(laser.AngleIncrement());
    out.mutable_ranges()->Assign(nearest->scan.ranges.begin(), nearest->scan.ranges.end());
    out.set_time_unix_ns(start_ns + FromSeconds(nearest->scan.t_s).count());
    out.set_range_max(laser.max_range);
  }

  if (const auto truth = Interpolated(truth_, t); truth && !truth_.empty() && t >= options_.score_after_s) {
    *f.mutable_true_pose() = sonomap::ToProto(*truth);
    const double e = (pose.translation() - truth->translation()).norm();
    const double h = std::abs(AngleDifference(pose.theta, truth->theta));
    const double o = (dead_reckoning.translation() - truth->translation()).norm();
    ++stats_.frames;
    stats_.sum_sq_position += e * e;
    stats_.sum_sq_heading += h * h;
    stats_.max_position = std::max(stats_.max_position, e);
    stats_.max_heading = std::max(stats_.max_heading, h);
    stats_.sum_sq_odometry += o * o;
    stats_.max_odometry = std::max(stats_.max_odometry, o);
  }
  return f;
}

}  // namespace sonomap::frames
