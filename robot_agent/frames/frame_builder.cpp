#include "robot_agent/frames/frame_builder.h"

#include <time.h>

#include <chrono>
#include <cmath>

#include "wire/map_conversions.h"
#include "common/version.h"
#include "wire/sensor_conversions.h"

namespace sonomap::frames {
namespace {

// This thread's CPU seconds (the DoA and the filter run on the caller's
// thread): what the summary's "CPU" says, also on a loaded machine, where
// the wall clock would count the time other processes had the core.
double ThreadCpuS() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}
double Since(double t0) { return ThreadCpuS() - t0; }

}  // namespace

Result<std::unique_ptr<FrameBuilder>> FrameBuilder::Create(const seams::SensorSetup& setup,
                                                           const FrameBuilderOptions& options) {
  const sensor::ProcessingOptions processing = options.processing.value_or(setup.processing);
  SONOMAP_RETURN_IF_ERROR(setup.array.Validate().WithContext("array"));
  SONOMAP_RETURN_IF_ERROR(processing.Validate(setup.array).WithContext("processing"));
  std::vector<std::unique_ptr<doa::DoaPipeline>> pipelines;
  for (sensor::DoaMethod method : processing.methods) {
    auto doa = doa::DoaPipeline::Create({method, processing, setup.array}, 1, options.peaks);
    if (!doa.ok()) return doa.status().WithContext("processing");
    pipelines.push_back(std::move(doa).value());
  }
  std::optional<localization::ParticleFilter> filter;
  if (!setup.lasers.empty()) {
    auto pf = localization::ParticleFilter::Create(setup.map, options.localization);
    if (!pf.ok()) return pf.status().WithContext("localisation");
    filter = std::move(pf).value();
    filter->Initialise(options.initial_guess.value_or(setup.start_pose));
  }
  FrameBuilderOptions stored = options;
  stored.processing = processing;
  return std::unique_ptr<FrameBuilder>(new FrameBuilder(setup, stored, std::move(pipelines), std::move(filter)));
}

FrameBuilder::FrameBuilder(const seams::SensorSetup& setup, const FrameBuilderOptions& options,
                           std::vector<std::unique_ptr<doa::DoaPipeline>> doa,
                           std::optional<localization::ParticleFilter> filter)
    : setup_(setup),
      options_(options),
      processing_(*options.processing),
      doa_(std::move(doa)),
      filter_(std::move(filter)),
      recent_sweeps_(setup.lasers.size()),
      pending_scans_(doa_.size()),
      doa_cpu_s_(doa_.size(), 0.0) {}

v1::Hello FrameBuilder::MakeHello() const {
  v1::Hello h;
  h.set_software_version(std::string("sonomap-agent ") + kVersion);
  *h.mutable_prior_map() = sonomap::ToProto(setup_.map);
  *h.mutable_array() = sensor::ToProto(setup_.array);
  *h.mutable_processing() = sensor::ToProto(processing_);
  for (const auto& l : setup_.lasers) *h.add_lasers() = sensor::ToProto(l);
  h.set_started_at_unix_ns(ToUnixNanos(setup_.start_time));
  h.set_source_description(setup_.description);
  return h;
}

std::optional<Pose2> FrameBuilder::Interpolated(const std::deque<sensor::TimedPose>& poses, Time t) {
  if (poses.empty()) return std::nullopt;
  if (t <= poses.front().time) return poses.front().pose;
  if (t >= poses.back().time) return poses.back().pose;
  // The last sample at or before t (from the back: t is recent).
  size_t i = poses.size() - 1;
  while (i > 0 && poses[i].time > t) --i;
  const auto& a = poses[i];
  const auto& b = poses[i + 1];
  return Interpolate(a.pose, b.pose,
                     static_cast<double>((t - a.time).count()) / static_cast<double>((b.time - a.time).count()));
}

Time FrameBuilder::SampleTime(double sample) const {
  Duration offset{0};
  for (auto it = anchors_.rbegin(); it != anchors_.rend(); ++it)
    if (static_cast<double>(it->sample) <= sample) {
      offset = it->offset;
      break;
    }
  return setup_.start_time + FromSeconds(sample / setup_.array.sample_rate_hz) + offset;
}

Time FrameBuilder::ScanTime(const doa::PipelineScan& scan) const { return SampleTime(scan.centre_sample()); }

bool FrameBuilder::StraddlesGap(const doa::PipelineScan& scan) const {
  for (const auto& a : anchors_)
    if (a.gap && static_cast<int64_t>(a.sample) > scan.first_sample && static_cast<int64_t>(a.sample) < scan.end_sample)
      return true;
  return false;
}

void FrameBuilder::Push(const seams::SensorChunk& chunk, std::vector<sensor::Frame>& frames) {
  // The chunk's clock against the sample count. Changes under a microsecond
  // are the rounding of a file's or a simulation's own times, not a clock.
  const Duration offset = chunk.start - (setup_.start_time + FromSeconds(static_cast<double>(samples_pushed_) /
                                                                          setup_.array.sample_rate_hz));
  const Duration current = anchors_.empty() ? Duration{0} : anchors_.back().offset;
  if (chunk.gap_before || std::chrono::abs(offset - current) >= std::chrono::microseconds(1))
    anchors_.push_back({samples_pushed_, offset, chunk.gap_before});
  samples_pushed_ += chunk.samples;
  for (const auto& p : chunk.odometry) odometry_.push_back(p);
  if (!odometry_first_ && !odometry_.empty()) odometry_first_ = odometry_.front().pose;
  for (const auto& p : chunk.ground_truth) truth_.push_back(p);
  for (size_t m = 0; m < doa_.size(); ++m) {
    const double t0 = ThreadCpuS();
    scans_scratch_.clear();
    doa_[m]->Push(chunk.audio.data(), chunk.samples, scans_scratch_);
    doa_cpu_s_[m] += Since(t0);
    for (auto& s : scans_scratch_) pending_scans_[m].push_back(std::move(s));
  }
  for (const auto& s : chunk.sweeps) {
    pending_sweeps_.push_back(s);
    auto& recent = recent_sweeps_[static_cast<size_t>(s.laser)];
    recent.push_back(s);
    if (recent.size() > 8) recent.pop_front();
  }
  ProcessSweeps(false);
  EmitReady(false, frames);
}

void FrameBuilder::Finish(std::vector<sensor::Frame>& frames) {
  for (size_t m = 0; m < doa_.size(); ++m) {
    scans_scratch_.clear();
    doa_[m]->Flush(scans_scratch_);
    for (auto& s : scans_scratch_) pending_scans_[m].push_back(std::move(s));
  }
  ProcessSweeps(true);
  EmitReady(true, frames);
}

void FrameBuilder::ProcessSweeps(bool flush) {
  if (!filter_) {
    pending_sweeps_.clear();
    return;
  }
  const double t0 = ThreadCpuS();
  while (!pending_sweeps_.empty() && !odometry_.empty()) {
    const Time t = pending_sweeps_.front().time;
    // The odometry must reach the sweep's time (interpolation, not extrapolation).
    if (!flush && odometry_.back().time < t) break;
    // The sweeps taken at t are at the front; the views point into them
    // (a deque's elements stay put) until they are popped after Correct.
    std::vector<localization::LaserSweepView> views;
    size_t count = 0;
    for (; count < pending_sweeps_.size() && pending_sweeps_[count].time == t; ++count) {
      const auto& s = pending_sweeps_[count];
      const sensor::LaserMounting& l = setup_.lasers[static_cast<size_t>(s.laser)];
      views.push_back({l.pose, l.RayAngle(0), l.AngleIncrement(), s.ranges.data(), static_cast<int>(s.ranges.size()),
                       l.max_range});
    }
    const Pose2 odom = *Interpolated(odometry_, t);
    if (!filter_odometry_) filter_odometry_ = odom;
    filter_->Predict(*filter_odometry_, odom);
    filter_odometry_ = odom;
    filter_->Correct(views);
    pending_sweeps_.erase(pending_sweeps_.begin(), pending_sweeps_.begin() + static_cast<std::ptrdiff_t>(count));
    estimates_.push_back({t, filter_->Estimate(), odom});
    last_sweep_ = t;
  }
  localization_cpu_s_ += Since(t0);
}

void FrameBuilder::EmitReady(bool flush, std::vector<sensor::Frame>& frames) {
  // Every method's scans cover the same samples, so they complete together.
  const auto ready = [&] {
    for (const auto& q : pending_scans_)
      if (q.empty()) return false;
    return !pending_scans_.empty();
  };
  while (ready()) {
    const Time t = ScanTime(pending_scans_.front().front());
    if (!flush && filter_ && (!last_sweep_ || *last_sweep_ < t)) break;
    if (StraddlesGap(pending_scans_.front().front()))
      ++gap_scans_;
    else
      frames.push_back(MakeFrame(0));
    for (auto& q : pending_scans_) q.pop_front();
  }
  // Forget what no waiting scan can need (they are in time order).
  const std::optional<Time> next =
      !pending_scans_.empty() && !pending_scans_.front().empty() ? ScanTime(pending_scans_.front().front()) : last_sweep_;
  if (!next) return;
  const Time horizon = *next - std::chrono::seconds(1);
  while (odometry_.size() > 2 && odometry_[1].time < horizon) odometry_.pop_front();
  while (truth_.size() > 2 && truth_[1].time < horizon) truth_.pop_front();
  while (estimates_.size() > 2 && estimates_[1].time < horizon) estimates_.pop_front();
  // The anchors a waiting scan can still need: the last at or before its first sample, and every later one.
  if (!pending_scans_.empty() && !pending_scans_.front().empty()) {
    const int64_t first = pending_scans_.front().front().first_sample;
    while (anchors_.size() > 1 && static_cast<int64_t>(anchors_[1].sample) <= first) anchors_.pop_front();
  }
}

sensor::Frame FrameBuilder::MakeFrame(size_t scan_index) {
  const doa::PipelineScan& first = pending_scans_.front()[scan_index];
  const Time t = ScanTime(first);
  const Pose2 odom_t = Interpolated(odometry_, t).value_or(Pose2{});
  // Dead reckoning: the start pose moved by the odometry since its first sample.
  const Pose2 odom_start = odometry_first_ ? *odometry_first_ : (odometry_.empty() ? Pose2{} : odometry_.front().pose);
  const Pose2 dead_reckoning = setup_.start_pose * (odom_start.Inverse() * odom_t);

  sensor::Frame f;
  f.seq = ++seq_;
  f.time = t;
  f.pose = dead_reckoning;
  for (auto it = estimates_.rbegin(); it != estimates_.rend(); ++it) {
    if (it->time > t) continue;
    f.pose = it->estimate.pose * (it->odometry.Inverse() * odom_t);
    f.covariance = it->estimate.covariance;
    break;
  }

  const double fs = setup_.array.sample_rate_hz;
  const double bin_hz = fs / processing_.WindowSamples(fs);
  for (size_t m = 0; m < doa_.size(); ++m) {
    const doa::PipelineScan& scan = pending_scans_[m][scan_index];
    sensor::AudioScan a;
    a.method = scan.method;
    a.calibrated = scan.calibrated;
    a.band_min_hz = processing_.BinMin(fs) * bin_hz;
    a.band_max_hz = processing_.BinMax(fs) * bin_hz;
    a.azimuth_start = 0.0;
    a.powers = scan.powers;
    a.peaks = scan.peaks;
    a.window_start = SampleTime(static_cast<double>(scan.first_sample));
    a.window_end = SampleTime(static_cast<double>(scan.end_sample - 1));
    f.audio_scans.push_back(std::move(a));
  }

  for (size_t l = 0; l < recent_sweeps_.size(); ++l) {
    const seams::SensorChunk::Sweep* nearest = nullptr;
    const auto distance = [&](const seams::SensorChunk::Sweep& s) { return s.time > t ? s.time - t : t - s.time; };
    for (const auto& s : recent_sweeps_[l])
      if (!nearest || distance(s) < distance(*nearest)) nearest = &s;
    if (!nearest) continue;
    const sensor::LaserMounting& laser = setup_.lasers[l];
    f.lasers.push_back({laser.name, laser.pose, laser.RayAngle(0), laser.AngleIncrement(), laser.max_range,
                        nearest->time, nearest->ranges});
    // To the laser's own resolution (sensor/laser.h): the localisation above
    // had every digit; the frame keeps what is more than noise.
    laser.RoundRanges(f.lasers.back().ranges);
  }

  if (const auto truth = Interpolated(truth_, t);
      truth && ToSeconds(t - setup_.start_time) >= options_.score_after_s) {
    f.true_pose = *truth;
    const double e = (f.pose.translation() - truth->translation()).norm();
    const double h = std::abs(AngleDifference(f.pose.theta, truth->theta));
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
