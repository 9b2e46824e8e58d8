#include "robot_agent/sensors/sensor_source.h"

#include <cmath>

namespace sonomap::sensors {
namespace {

class SimulatedSource : public SensorSource {
 public:
  explicit SimulatedSource(std::unique_ptr<sim::Simulator> sim) : sim_(std::move(sim)) {
    const auto& s = sim_->scenario();
    setup_.name = s.name;
    setup_.description = "simulate " + s.name + " (seed " + std::to_string(sim_->seed()) + ")";
    setup_.fs = sim_->fs();
    setup_.microphones = s.robot.array.positions;
    setup_.lasers = s.robot.lasers;
    setup_.map = sim_->world().prior_map();
    setup_.start_pose = s.robot.start;
    setup_.start_time = UnixClock::now();
    setup_.speed_of_sound = s.acoustics.speed_of_sound;
    setup_.processing = s.processing;
    setup_.expected_duration_s = sim_->ExpectedDuration();
    setup_.has_ground_truth = true;
  }
  const SensorSetup& setup() const override { return setup_; }
  bool Next(SensorChunk& chunk) override {
    chunk.Clear();
    if (!sim_->Next(block_)) return false;
    chunk.t_s = block_.t_s;
    chunk.samples = block_.samples;
    chunk.audio.swap(block_.audio);
    chunk.odometry.push_back({block_.odometry.t_s, block_.odometry.pose});
    chunk.ground_truth.push_back({block_.truth.t_s, block_.truth.pose});
    for (auto& s : block_.sweeps) chunk.sweeps.push_back({s.laser, {s.t_s, std::move(s.ranges)}});
    return true;
  }

 private:
  std::unique_ptr<sim::Simulator> sim_;
  SensorSetup setup_;
  sim::SimBlock block_;
};

class RecordingSource : public SensorSource {
 public:
  explicit RecordingSource(std::unique_ptr<io::RecordingReader> reader) : reader_(std::move(reader)) {
    const auto& m = reader_->meta();
    setup_.name = m.scenario;
    setup_.description = "replay " + m.scenario;
    setup_.fs = m.fs;
    setup_.microphones = m.microphones;
    setup_.lasers = m.lasers;
    setup_.map = reader_->map();
    setup_.start_pose = m.start_pose;
    setup_.start_time = m.start_time;
    setup_.speed_of_sound = m.speed_of_sound;
    setup_.processing = m.processing;
    setup_.expected_duration_s = reader_->duration_s();
    setup_.has_ground_truth = !reader_->ground_truth().empty();
    // Chunks of 10 ms, as the simulator makes them.
    chunk_samples_ = static_cast<size_t>(std::max(1.0, std::round(0.01 * m.fs)));
    pending_.resize(m.lasers.size());
    has_pending_.assign(m.lasers.size(), false);
  }
  const SensorSetup& setup() const override { return setup_; }
  bool Next(SensorChunk& chunk) override {
    chunk.Clear();
    const size_t q = setup_.microphones.size();
    chunk.audio.resize(chunk_samples_ * q);
    const size_t got = reader_->ReadAudio(chunk.audio.data(), chunk_samples_);
    if (got == 0) return false;
    chunk.audio.resize(got * q);
    chunk.samples = got;
    chunk.t_s = static_cast<double>(samples_) / setup_.fs;
    samples_ += static_cast<int64_t>(got);
    const double end = static_cast<double>(samples_) / setup_.fs;
    // Everything stamped before the chunk's end (the last chunk takes the rest).
    const bool last = samples_ >= reader_->audio_frames();
    const auto before_end = [&](double t) { return last || t < end - 1e-12; };
    const auto& odom = reader_->odometry();
    while (odom_next_ < odom.size() && before_end(odom[odom_next_].t_s)) chunk.odometry.push_back(odom[odom_next_++]);
    const auto& truth = reader_->ground_truth();
    while (truth_next_ < truth.size() && before_end(truth[truth_next_].t_s)) chunk.ground_truth.push_back(truth[truth_next_++]);
    for (size_t l = 0; l < pending_.size(); ++l) {
      while (true) {
        if (!has_pending_[l]) {
          if (!reader_->ReadLaser(l, pending_[l])) break;
          has_pending_[l] = true;
        }
        if (!before_end(pending_[l].t_s)) break;
        chunk.sweeps.push_back({static_cast<int>(l), std::move(pending_[l])});
        has_pending_[l] = false;
      }
    }
    return true;
  }

 private:
  std::unique_ptr<io::RecordingReader> reader_;
  SensorSetup setup_;
  size_t chunk_samples_ = 480;
  int64_t samples_ = 0;
  size_t odom_next_ = 0, truth_next_ = 0;
  std::vector<io::TimedRanges> pending_;
  std::vector<bool> has_pending_;
};

}  // namespace

Result<std::unique_ptr<SensorSource>> OpenSimulation(const std::string& scenario_path,
                                                     const sim::SimulatorOptions& options) {
  auto scenario = sim::LoadScenario(scenario_path);
  if (!scenario.ok()) return scenario.status();
  auto simulator = sim::Simulator::Create(std::move(scenario).value(), options);
  if (!simulator.ok()) return simulator.status();
  return std::unique_ptr<SensorSource>(new SimulatedSource(std::move(simulator).value()));
}

Result<std::unique_ptr<SensorSource>> OpenRecording(const std::string& dir) {
  auto reader = io::RecordingReader::Open(dir);
  if (!reader.ok()) return reader.status();
  return std::unique_ptr<SensorSource>(new RecordingSource(std::move(reader).value()));
}

}  // namespace sonomap::sensors
