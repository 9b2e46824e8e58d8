#include "robot_agent/io/recording_source.h"

#include <cmath>

#include "robot_agent/io/recording.h"

namespace sonomap::io {
namespace {

class RecordingSource : public seams::SensorSource {
 public:
  explicit RecordingSource(std::unique_ptr<RecordingReader> reader) : reader_(std::move(reader)) {
    const size_t lasers = reader_->setup().lasers.size();
    // Chunks of 10 ms, as the simulator makes them.
    chunk_samples_ = static_cast<size_t>(std::max(1.0, std::round(0.01 * reader_->setup().array.sample_rate_hz)));
    pending_.resize(lasers);
    has_pending_.assign(lasers, false);
  }
  const seams::SensorSetup& setup() const override { return reader_->setup(); }
  Result<bool> Next(seams::SensorChunk& chunk) override {
    chunk.Clear();
    const auto& setup = reader_->setup();
    const size_t q = setup.array.channels();
    const double fs = setup.array.sample_rate_hz;
    chunk.audio.resize(chunk_samples_ * q);
    auto read = reader_->ReadAudio(chunk.audio.data(), chunk_samples_);
    if (!read.ok()) return read.status();
    const size_t got = *read;
    if (got == 0) return false;
    chunk.audio.resize(got * q);
    chunk.samples = got;
    chunk.start = setup.start_time + FromSeconds(static_cast<double>(samples_) / fs);
    samples_ += static_cast<int64_t>(got);
    const Time end = setup.start_time + FromSeconds(static_cast<double>(samples_) / fs);
    // Everything stamped before the chunk's end (the last chunk takes the rest).
    const bool last = samples_ >= reader_->audio_frames();
    const auto before_end = [&](Time t) { return last || t < end; };
    const auto& odom = reader_->odometry();
    while (odom_next_ < odom.size() && before_end(odom[odom_next_].time)) chunk.odometry.push_back(odom[odom_next_++]);
    const auto& truth = reader_->ground_truth();
    while (truth_next_ < truth.size() && before_end(truth[truth_next_].time)) chunk.ground_truth.push_back(truth[truth_next_++]);
    for (size_t l = 0; l < pending_.size(); ++l) {
      while (true) {
        if (!has_pending_[l]) {
          auto more = reader_->ReadLaser(l, pending_[l].time, pending_[l].ranges);
          if (!more.ok()) return more.status();
          if (!*more) break;
          pending_[l].laser = static_cast<int>(l);
          has_pending_[l] = true;
        }
        if (!before_end(pending_[l].time)) break;
        chunk.sweeps.push_back(std::move(pending_[l]));
        has_pending_[l] = false;
      }
    }
    return true;
  }

 private:
  std::unique_ptr<RecordingReader> reader_;
  size_t chunk_samples_ = 480;
  int64_t samples_ = 0;
  size_t odom_next_ = 0, truth_next_ = 0;
  std::vector<seams::SensorChunk::Sweep> pending_;
  std::vector<bool> has_pending_;
};

}  // namespace

Result<std::unique_ptr<seams::SensorSource>> OpenRecording(const std::string& dir) {
  auto reader = RecordingReader::Open(dir);
  if (!reader.ok()) return reader.status();
  return std::unique_ptr<seams::SensorSource>(new RecordingSource(std::move(reader).value()));
}

}  // namespace sonomap::io
