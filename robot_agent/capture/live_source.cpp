#include "robot_agent/capture/live_source.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>

namespace sonomap::capture {

LiveSource::LiveSource(LiveOptions options, CaptureOpener open)
    : options_(std::move(options)), open_(std::move(open)), clock_(options_.array.sample_rate_hz) {
  chunk_samples_ = static_cast<size_t>(std::max(1.0, std::round(0.01 * options_.array.sample_rate_hz)));
  setup_.name = "live";
  char desc[160];
  std::snprintf(desc, sizeof desc, "live %s (%zu channels at %.0f Hz)", options_.device_label.c_str(),
                options_.array.channels(), options_.array.sample_rate_hz);
  setup_.description = desc;
  setup_.array = options_.array;
  setup_.map = options_.map;
  setup_.start_pose = options_.pose;
  setup_.processing = options_.processing;
  setup_.expected_duration_s = options_.duration_s;
  channel_map_ = options_.channel_map;
  if (channel_map_.empty())
    for (size_t i = 0; i < options_.array.channels(); ++i) channel_map_.push_back(static_cast<int>(i));
  device_channels_ = options_.device_channels > 0 ? static_cast<size_t>(options_.device_channels) : options_.array.channels();
}

Result<std::unique_ptr<LiveSource>> LiveSource::Open(LiveOptions options, CaptureOpener open) {
  if (const Status s = options.array.Validate("array"); !s.ok()) return s;
  if (!(options.full_scale_pa > 0 && std::isfinite(options.full_scale_pa)))
    return Status::Error("full_scale_pa: expected a sound pressure > 0 Pa");
  if (!options.channel_map.empty()) {
    if (options.channel_map.size() != options.array.channels())
      return Status::Error("channel_map: expected one channel per microphone");
    for (const int c : options.channel_map)
      if (c < 0 || c >= options.device_channels) return Status::Error("channel_map: channel out of device_channels");
  }
  std::unique_ptr<LiveSource> source(new LiveSource(std::move(options), std::move(open)));
  source->opened_ = std::chrono::steady_clock::now();
  // The first open's error is the user's to fix (a wrong name, channel count
  // or rate): it ends the run, where a device lost later is waited for.
  auto first = source->open_();
  if (!first.ok()) return first.status();
  source->device_ = std::move(first).value();
  auto read = source->ReadChunk();
  if (!read.ok()) return read.status();
  if (!*read) return Status::Error(source->options_.device_label + ": stopped before any audio came");
  source->setup_.start_time = source->pending_.start;
  return source;
}

void LiveSource::Log(const std::string& line) const {
  if (options_.log)
    options_.log(line);
  else
    std::fprintf(stderr, "%s\n", line.c_str());
}

bool LiveSource::Stopped() const {
  if (options_.stop && options_.stop->load()) return true;
  if (options_.duration_s <= 0) return false;
  const double fs = options_.array.sample_rate_hz;
  if (static_cast<double>(delivered_) >= std::round(options_.duration_s * fs)) return true;
  // While the device is gone no samples come: the run's length is then the wall clock's.
  return !device_ && std::chrono::duration<double>(std::chrono::steady_clock::now() - opened_).count() >= options_.duration_s;
}

Result<bool> LiveSource::ReadChunk() {
  const size_t q = options_.array.channels();
  const double fs = options_.array.sample_rate_hz;
  for (;;) {
    if (Stopped()) return false;
    if (!device_) {
      auto opened = open_();
      if (!opened.ok()) {
        // Wait in short steps, so that a stop is heard at once.
        const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(options_.reopen_interval_s);
        while (std::chrono::steady_clock::now() < until && !Stopped())
          std::this_thread::sleep_for(std::chrono::milliseconds(50));
        continue;
      }
      device_ = std::move(opened).value();
      Log(options_.device_label + ": back; capturing again");
    }
    size_t want = chunk_samples_;
    if (options_.duration_s > 0) {
      const auto total = static_cast<uint64_t>(std::round(options_.duration_s * fs));
      want = static_cast<size_t>(std::min<uint64_t>(want, total - delivered_));
    }
    pending_.Clear();
    device_audio_.resize(want * device_channels_);
    auto read = device_->Read(device_audio_.data(), want);
    if (!read.ok()) {
      ++stats_.disconnects;
      gap_ = true;
      device_.reset();
      Log(read.message() + "; waiting for the device to come back (every " +
          std::to_string(static_cast<int>(options_.reopen_interval_s * 1000)) + " ms)");
      continue;
    }
    if (read->overrun) {
      ++stats_.overruns;
      gap_ = true;
    }
    if (read->frames == 0) continue;
    const Time read_at = UnixClock::now();
    // The clock's count is the frame builder's: the samples before a gap
    // and the device's own count since it (re)started.
    if (gap_) stream_base_ = delivered_;
    const uint64_t captured = read->captured ? stream_base_ + *read->captured : delivered_ + read->frames;
    const Time captured_at = read->captured ? read->at : read_at;
    if (gap_ || !started_)
      clock_.Restart(captured, captured_at);
    else
      clock_.Observe(captured, captured_at);
    if (!clock_.real_time() && !logged_not_real_time_) {
      logged_not_real_time_ = true;
      Log(options_.device_label + ": samples come much faster than real time (a file, not a sound card?): timed by their count at " +
          std::to_string(static_cast<int>(fs)) + " Hz");
    }

    pending_.samples = read->frames;
    pending_.audio.resize(read->frames * q);
    const auto scale = static_cast<float>(options_.full_scale_pa);
    // Whole frames, channel by channel: a microphone never takes another's samples.
    for (size_t i = 0; i < read->frames; ++i)
      for (size_t m = 0; m < q; ++m)
        pending_.audio[i * q + m] = device_audio_[i * device_channels_ + static_cast<size_t>(channel_map_[m])] * scale;
    pending_.start = clock_.TimeOf(delivered_);
    pending_.gap_before = gap_ && started_;
    if (pending_.gap_before && previous_end_) {
      const double lost = std::max(0.0, ToSeconds(pending_.start - *previous_end_));
      ++stats_.gaps;
      stats_.lost_s += lost;
      char line[200];
      std::snprintf(line, sizeof line, "%s: %.3f s of audio lost at %.1f s (%s); the frames skip it",
                    options_.device_label.c_str(), lost, ToSeconds(*previous_end_ - *started_),
                    read->overrun ? "an overrun: the agent did not read in time" : "the device was gone");
      Log(line);
    }
    gap_ = false;
    if (!started_) started_ = pending_.start;
    delivered_ += read->frames;
    previous_end_ = clock_.TimeOf(delivered_);
    stats_.drift_ppm = clock_.drift_ppm();
    stats_.real_time = clock_.real_time();
    has_pending_ = true;
    return true;
  }
}

Result<bool> LiveSource::Next(seams::SensorChunk& chunk) {
  if (!has_pending_) {
    auto read = ReadChunk();
    if (!read.ok()) return read.status();
    if (!*read) return false;
  }
  chunk = std::move(pending_);
  has_pending_ = false;
  return true;
}

}  // namespace sonomap::capture
