#pragma once
// The agent's frame pipeline: sensor chunks in, one sensor::Frame per audio
// scan time out (10 Hz with the default processing), with one audio scan per
// configured method (SRP and MUSIC by default), each from its own DoA
// pipeline over the same samples.
//
// Time alignment. A frame's time is its audio scans' (they share the STFT
// framing, so every method's scan covers the same samples): the centre of
// the scan's samples. Its pose is the particle filter's estimate at the last
// laser sweep at or before that time, carried forward to it by the odometry
// (interpolated linearly between its samples); the covariance is the
// filter's at that sweep. Its laser scans are, per laser, the sweep nearest
// in time, its ranges rounded to the laser's resolution
// (sensor::LaserMounting::RangeResolution). Sweeps are not de-skewed for
// the robot's motion during a sweep: the simulator's sweeps are
// instantaneous, and for a real 40 Hz scanner at 0.8 m/s the skew is at
// most 2 cm, under half a map cell. A frame is
// emitted once the filter has processed a sweep at or after its time.
//
// With no lasers the pose is dead reckoning from the start pose.
//
// Audio time. A sample's time is its count at the array's rate from the
// setup's start time, moved by the offset of the chunk it came in (its
// `start` against that count): zero for files and simulations, the device
// clock's drift for live capture. A scan whose samples straddle a gap (a
// chunk with gap_before) mixes audio from both sides and is dropped, so
// the frames' time line shows the gap (gap_scans() counts them).

#include <deque>
#include <memory>
#include <optional>
#include <vector>

#include "common/status.h"
#include "proto/sonomap/v1/agent.pb.h"
#include "robot_agent/doa/doa_pipeline.h"
#include "robot_agent/localization/particle_filter.h"
#include "robot_agent/seams/sensor_source.h"
#include "sensor/frame.h"

namespace sonomap::frames {

struct FrameBuilderOptions {
  // Methods and parameters; the array comes from the setup. Default: the
  // setup's processing (FrameBuilder::Create uses it when this is unset).
  std::optional<sensor::ProcessingOptions> processing;
  doa::PeakOptions peaks;
  localization::ParticleFilterOptions localization;
  // The particle filter's starting guess; default: the setup's start pose.
  std::optional<Pose2> initial_guess;
  // Frames before this time since the start are not scored against ground
  // truth (to score a recovery after the filter has converged).
  double score_after_s = 0;
};

// Localisation error against ground truth, accumulated per frame.
struct LocalisationStats {
  size_t frames = 0;
  double sum_sq_position = 0, sum_sq_heading = 0, max_position = 0, max_heading = 0;
  double sum_sq_odometry = 0, max_odometry = 0;  // dead reckoning from the start pose
  double rms_position() const { return frames ? std::sqrt(sum_sq_position / frames) : 0; }
  double rms_heading() const { return frames ? std::sqrt(sum_sq_heading / frames) : 0; }
  double rms_odometry() const { return frames ? std::sqrt(sum_sq_odometry / frames) : 0; }
};

class FrameBuilder {
 public:
  static Result<std::unique_ptr<FrameBuilder>> Create(const seams::SensorSetup& setup,
                                                      const FrameBuilderOptions& options);

  // The session's Hello (no robot id, token or site: the uplink adds them).
  v1::Hello MakeHello() const;
  const sensor::ProcessingOptions& processing() const { return processing_; }

  void Push(const seams::SensorChunk& chunk, std::vector<sensor::Frame>& frames);
  // Emits the frames still waiting at the end of the data.
  void Finish(std::vector<sensor::Frame>& frames);

  const LocalisationStats& stats() const { return stats_; }
  // CPU seconds spent in each method's DoA (in processing().methods order)
  // and in localisation.
  const std::vector<double>& doa_cpu_s() const { return doa_cpu_s_; }
  double localization_cpu_s() const { return localization_cpu_s_; }
  // Scans dropped because their samples straddle a gap in the audio.
  uint64_t gap_scans() const { return gap_scans_; }

 private:
  FrameBuilder(const seams::SensorSetup& setup, const FrameBuilderOptions& options,
               std::vector<std::unique_ptr<doa::DoaPipeline>> doa, std::optional<localization::ParticleFilter> filter);
  struct Estimate {
    Time time;
    localization::PoseEstimate estimate;
    Pose2 odometry;  // the odometry pose at `time`
  };
  static std::optional<Pose2> Interpolated(const std::deque<sensor::TimedPose>& poses, Time t);
  Time ScanTime(const doa::PipelineScan& scan) const;
  void ProcessSweeps(bool flush);
  void EmitReady(bool flush, std::vector<sensor::Frame>& frames);
  sensor::Frame MakeFrame(size_t scan_index);

  const seams::SensorSetup& setup_;
  const FrameBuilderOptions options_;
  const sensor::ProcessingOptions processing_;
  std::vector<std::unique_ptr<doa::DoaPipeline>> doa_;  // one per method
  std::optional<localization::ParticleFilter> filter_;

  // Sample index -> time: from `sample` on, times are the count's plus `offset`.
  struct ClockAnchor {
    uint64_t sample = 0;
    Duration offset{0};
    bool gap = false;  // samples were lost just before `sample`
  };
  Time SampleTime(double sample) const;
  bool StraddlesGap(const doa::PipelineScan& scan) const;
  uint64_t samples_pushed_ = 0;
  std::deque<ClockAnchor> anchors_;
  uint64_t gap_scans_ = 0;
  std::deque<sensor::TimedPose> odometry_, truth_;
  std::deque<seams::SensorChunk::Sweep> pending_sweeps_;              // not yet given to the filter
  std::vector<std::deque<seams::SensorChunk::Sweep>> recent_sweeps_;  // per laser, for frames
  std::deque<Estimate> estimates_;
  std::optional<Pose2> filter_odometry_;  // odometry pose the filter was last moved to
  std::optional<Pose2> odometry_first_;   // the session's first odometry pose (dead reckoning origin)
  std::optional<Time> last_sweep_;
  // Per method, the scans not yet in a frame (the same count for every
  // method: they are computed over the same samples).
  std::vector<std::deque<doa::PipelineScan>> pending_scans_;
  std::vector<doa::PipelineScan> scans_scratch_;
  uint64_t seq_ = 0;
  LocalisationStats stats_;
  std::vector<double> doa_cpu_s_;
  double localization_cpu_s_ = 0;
};

}  // namespace sonomap::frames
